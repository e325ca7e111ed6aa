"""What the mock does with each message it receives (COMMAND_LONG, SET_ATTITUDE_TARGET,
SET_MODE, TIMESYNC, PARAM_*): :class:`MessageHandlers`, the endpoint's receiving side. The
decisions are :mod:`sitl_mock.commands`' pure functions and the :class:`Autopilot`'s; this
module routes a message to them and sends the replies (ACK, PARAM_VALUE, STATUSTEXT).
"""

from __future__ import annotations

import collections
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from sitl_mock import commands
from sitl_mock.autopilot import Autopilot
from sitl_mock.config import MockConfig
from sitl_mock.streams import StreamTable


class MessageHandlers:
    """The receiving side of :class:`sitl_mock.endpoint.MockEndpoint` (a mixin: the endpoint
    holds the state below and the sending and lockstep methods)."""

    cfg: MockConfig
    ap: Autopilot
    streams: StreamTable
    counters: collections.Counter[str]
    _tx: Any
    _ticks: int
    _rebooting_until: float | None
    #: kind → the simulated time from which a STATUSTEXT of that kind may be sent again
    _statustext_budget: dict[str, float]
    _handlers: dict[str, Callable[[Any], None]]

    # -- what the endpoint provides -----------------------------------------------------------
    def _send(self, msg: Any) -> None:
        raise NotImplementedError

    def _emit(self, msg_id: int) -> None:
        raise NotImplementedError

    def _lockstep_takes(self, stamp_ms: int) -> bool:
        raise NotImplementedError

    # -- the handlers -------------------------------------------------------------------------
    def _message_handlers(self) -> dict[str, Callable[[Any], None]]:
        """Message type → its handler."""
        return {
            "COMMAND_LONG": self._on_command_long,
            "SET_ATTITUDE_TARGET": self._on_set_attitude_target,
            "SET_MODE": self._on_set_mode,
            "TIMESYNC": self._on_timesync,
            "PARAM_REQUEST_LIST": self._on_param_request_list,
            "PARAM_REQUEST_READ": self._on_param_request_read,
            "PARAM_SET": self._on_param_set,
        }

    def _for_us(self, target_system: int, target_component: int | None = None) -> bool:
        return commands.for_us(
            self.cfg.system_id, self.cfg.component_id, target_system, target_component
        )

    def _handle(self, msg: Any) -> None:
        if self._rebooting_until is not None:
            return
        handler = self._handlers.get(msg.get_type())
        if handler is not None:
            handler(msg)

    def _on_command_long(self, msg: Any) -> None:
        if self._for_us(msg.target_system, msg.target_component):
            self._command(msg)

    def _on_set_attitude_target(self, msg: Any) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            return
        if self.cfg.lockstep and not self._lockstep_takes(int(msg.time_boot_ms)):
            return
        why = self.ap.attitude_target(
            msg.type_mask,
            tuple(msg.q),
            (msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate),
            msg.thrust,
        )
        if why:
            self.counters["setpoints_rejected"] += 1
            self._say_limited("sp", f"Setpoint rejected: {why}")

    def _on_set_mode(self, msg: Any) -> None:
        if self._for_us(msg.target_system):
            self.ap.set_mode_raw(msg.custom_mode)

    def _on_timesync(self, msg: Any) -> None:
        if msg.tc1 == 0:
            self._send(self._tx.timesync_encode(int(self.ap.t_s * 1e9), msg.ts1))

    def _on_param_request_list(self, msg: Any) -> None:
        if self._for_us(msg.target_system):
            self._param_reply(commands.param_request_list(self.ap))

    def _on_param_request_read(self, msg: Any) -> None:
        if self._for_us(msg.target_system):
            self._param_reply(commands.param_request_read(self.ap, msg))

    def _on_param_set(self, msg: Any) -> None:
        if self._for_us(msg.target_system):
            self._param_reply(commands.param_set(self.ap, msg))

    def _param_reply(self, reply: commands.ParamReply) -> None:
        if reply.complaint:
            self._say_limited("param", reply.complaint)
        for idx in reply.indices:
            self._send(commands.param_value(self._tx, self.ap, idx))

    def _say_limited(self, key: str, text: str) -> None:
        """A STATUSTEXT at most once a second per kind, so a flood of bad input cannot flood us."""
        now = self.ap.t_s
        if now >= self._statustext_budget.get(key, -1.0):
            self._statustext_budget[key] = now + 1.0
            self.ap.say(mavlink.MAV_SEVERITY_WARNING, text)

    def _ack(self, command: int, result: int, msg: Any) -> None:
        while self.ap.outbox:  # the reason first, as PX4's commander logs before it acks
            sev, text = self.ap.outbox.pop(0)
            self._send(self._tx.statustext_encode(sev, text.encode()))
        self._send(
            self._tx.command_ack_encode(
                command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
            )
        )

    def _command(self, msg: Any) -> None:
        reply = commands.command_long(self.ap, msg, self.streams.period.keys())
        result = reply.result
        if reply.interval is not None:
            result = self._set_interval(*reply.interval)
        self._ack(msg.command, result, msg)
        if reply.emit is not None:
            self._emit(reply.emit)
        if reply.reboot:
            self.ap.say(mavlink.MAV_SEVERITY_INFO, "Rebooting")
            self._rebooting_until = self.ap.t_s + 1.0

    def _set_interval(self, msg_id_f: float, interval_us: float) -> int:
        result, complaint = self.streams.set_interval(msg_id_f, interval_us, self._ticks)
        if complaint:
            self._say_limited("interval", complaint)
        return result
