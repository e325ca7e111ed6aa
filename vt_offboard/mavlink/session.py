"""A MAVLink session with one autopilot: discovery, the receive loop, commands with ACKs,
parameters and stream rates. The receive loop calls a hook on every pass, so whatever the caller
streams (setpoints) keeps flowing while a command waits for its ACK.
"""

from __future__ import annotations

import collections
import logging
import math
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from vt_offboard.errors import (
    CommandRejected,
    FlightRefused,
    ForcedExit,
    LinkTimeout,
    StopRequested,
    required,
)
from vt_offboard.mavlink.health import Health
from vt_offboard.mavlink.link import Link
from vt_offboard.mavlink.signing import LinkSecurity, timestamp_now
from vt_offboard.mavlink.telemetry import Telemetry
from vt_offboard.stop import StopRequest

log = logging.getLogger("vt_offboard.session")

RESULT_NAMES = {v.name: k for k, v in mavlink.enums["MAV_RESULT"].items()}
_RESULT_BY_VALUE = {k: v.name for k, v in mavlink.enums["MAV_RESULT"].items()}
#: Replies that a caller of :meth:`Session.command` / :meth:`Session.read_param` waits for.
_ANSWERS = frozenset({"COMMAND_ACK", "PARAM_VALUE"})
#: Setpoint messages a controller sends: seen from a system other than ours and aimed at our
#: autopilot (a shared bus, a router), they are another controller's.
SETPOINT_MESSAGES = frozenset(
    {
        "SET_ATTITUDE_TARGET",
        "SET_POSITION_TARGET_LOCAL_NED",
        "SET_POSITION_TARGET_GLOBAL_INT",
        "SET_ACTUATOR_CONTROL_TARGET",
    }
)
#: The most messages one pass of :meth:`Session.spin` dispatches before the pass ends (its
#: hook, the control cycle, runs at the end of every pass). A datagram flood would otherwise
#: keep the pass draining forever; what is left is dispatched first on the next pass, in
#: order, so no sample is dropped and the newest attitude and position still arrive. Normal
#: traffic is a few messages a pass: the budget is for floods only.
MAX_PASS_MESSAGES = 512
#: How many STATUSTEXTs a session keeps (a long flight must not grow without bound).
MAX_TEXTS = 256
#: A command's ACK is waited for this long before the command is sent again (s, local clock).
#: Short, so that a lost datagram costs a fraction of a second, not a second and a half (over a
#: link losing 35 % each way one try in 2.4 gets through); resending is harmless: every command
#: the bridge sends means the same when repeated (a mode, arming, a stream rate, land).
COMMAND_RETRY_S = 0.25
#: ... and given up on after this long without an answer (s): 12 tries.
COMMAND_DEADLINE_S = 3.0
_NOT_AUTOPILOTS = (
    mavlink.MAV_TYPE_GCS,
    mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
    mavlink.MAV_TYPE_GIMBAL,
    mavlink.MAV_TYPE_CAMERA,
    mavlink.MAV_TYPE_ADSB,
)


#: struct formats of MAVLink's integer parameter types, packed bytewise into the float field.
_INT_FORMATS = {
    mavlink.MAV_PARAM_TYPE_UINT8: "<B",
    mavlink.MAV_PARAM_TYPE_INT8: "<b",
    mavlink.MAV_PARAM_TYPE_UINT16: "<H",
    mavlink.MAV_PARAM_TYPE_INT16: "<h",
    mavlink.MAV_PARAM_TYPE_UINT32: "<I",
    mavlink.MAV_PARAM_TYPE_INT32: "<i",
}


def decode_param(raw: float, param_type: int, bytewise: bool) -> float:
    """A PARAM_VALUE's value. Integers: ``bytewise`` (PX4) they are the bytes of the float field,
    little-endian from its first byte (MAVLink's PARAM_ENCODE_BYTEWISE); otherwise (ArduPilot,
    ``AP_Param::cast_to_float``) the float is the value (PARAM_ENCODE_C_CAST: 8 is 8.0)."""
    fmt = _INT_FORMATS.get(param_type)
    if fmt is None or not bytewise:
        return float(raw)
    data = struct.pack("<f", raw)
    return float(struct.unpack(fmt, data[: struct.calcsize(fmt)])[0])


def encode_param(value: float, param_type: int, bytewise: bool) -> float:
    """The float field of a PARAM_SET for ``value``: the inverse of :func:`decode_param`
    (ArduPilot's ``AP_Param::set_float`` reads the float as the value)."""
    fmt = _INT_FORMATS.get(param_type)
    if fmt is None or not bytewise:
        return float(value)
    data = struct.pack(fmt, int(value)).ljust(4, b"\0")
    return float(struct.unpack("<f", data)[0])


def _is_autopilot(m: Any) -> bool:
    """A HEARTBEAT from an autopilot (not a GCS, camera, companion or gimbal)."""
    return bool(m.type not in _NOT_AUTOPILOTS and m.autopilot != mavlink.MAV_AUTOPILOT_INVALID)


@dataclass(frozen=True, slots=True)
class Ack:
    """A COMMAND_ACK the autopilot sent, to us or to anyone (the report of a take-over)."""

    wall_s: float
    command: int
    result: int
    target_system: int


@dataclass(frozen=True, slots=True)
class AutopilotInfo:
    """Who answered: system/component ids and the MAV_AUTOPILOT kind."""

    system_id: int
    component_id: int
    autopilot: int
    vehicle_type: int

    @property
    def kind(self) -> str:
        """``px4``, ``ardupilot`` or ``other``."""
        if self.autopilot == mavlink.MAV_AUTOPILOT_PX4:
            return "px4"
        if self.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA:
            return "ardupilot"
        return "other"

    @property
    def params_bytewise(self) -> bool:
        """Whether integer parameters travel bytewise (PX4) or cast to float (ArduPilot)."""
        return self.kind == "px4"


class Session:
    """The link plus the state of the conversation with one autopilot."""

    def __init__(
        self,
        link: Link,
        lockstep: bool = False,
        security: LinkSecurity | None = None,
        stop: StopRequest | None = None,
    ) -> None:
        self.link = link
        #: stop requests (signals): a forced exit ends every wait; any request ends the waits
        #: that are :attr:`interruptible` (set-up, before anything was commanded)
        self.stop = stop or StopRequest()
        self.interruptible = True
        self.lockstep = lockstep
        self.security = security or LinkSecurity()
        self._other_autopilots: set[tuple[int, int]] = set()
        self._held: list[Any] = []  # received, not yet dispatched (see spin)
        self.info: AutopilotInfo | None = None
        self.telem: Telemetry | None = None
        self.on_pass: Callable[[bool, float, float], None] | None = None
        self.acks: dict[int, tuple[int, float]] = {}
        #: every COMMAND_ACK of the autopilot, to whomever (bounded: the last 64)
        self.all_acks: collections.deque[Ack] = collections.deque(maxlen=64)
        self.params: dict[str, float] = {}
        self.texts: collections.deque[tuple[float, int, str]] = collections.deque(maxlen=MAX_TEXTS)
        #: (wall s, system id, message type) of the last setpoint another system sent our
        #: autopilot (:data:`SETPOINT_MESSAGES`), None if none
        self.other_setpoint: tuple[float, int, str] | None = None
        #: the autopilot's health: battery, estimator, GPS, sensors (the gates of ``fly``)
        self.health = Health()
        #: the autopilot's last ATTITUDE_TARGET: (wall s, type_mask, body rates FRD, thrust)
        self.attitude_target: tuple[float, int, tuple[float, float, float], float] | None = None
        self.landed_state = 0
        #: the message ids our autopilot has sent (the link budget stops the streams it did
        #: not plan: :func:`~vt_offboard.mavlink.budget.unasked_streams`)
        self.seen_msg_ids: set[int] = set()
        self._last_hb_sent = -math.inf

    # -- the loop -------------------------------------------------------------------------------
    def check_stop(self) -> None:
        """Raise ForcedExit on a forced exit; StopRequested on any stop request while the
        session is :attr:`interruptible`. Every wait calls it on every pass."""
        if self.stop.requested:
            if self.stop.forced:
                raise ForcedExit(self.stop.reason)
            if self.interruptible:
                raise StopRequested(self.stop.reason)

    def spin(self, timeout_s: float) -> bool:
        """Receive for at most ``timeout_s``, dispatch (at most :data:`MAX_PASS_MESSAGES`),
        send our heartbeat; True on new attitude. A stop request is looked at first
        (:meth:`check_stop`)."""
        self.check_stop()
        msgs, self._held = self._held or self.link.recv(timeout_s), []
        wall = time.monotonic()
        recv_wall = wall
        new_att = False
        budget = MAX_PASS_MESSAGES
        while msgs:
            for i, m in enumerate(msgs):
                new_att |= self._dispatch(m, wall)
                budget -= 1
                if m.get_type() in _ANSWERS or budget <= 0:
                    # A reply someone waits for ends the pass: what the caller does next is then
                    # sent before we answer the samples that came after the reply, whatever the
                    # packets' grouping, so a lockstep run does the same thing on any machine.
                    # So does a spent budget (a flood): the rest waits for the next pass.
                    self._held = msgs[i + 1 :]
                    if budget <= 0:
                        self.link.counters["rx_pass_budget"] += 1  # passes a flood cut short
                    msgs = []
                    break
            else:
                msgs = self.link.recv(0.0)  # drain: a backlog would turn fresh data stale
        if wall - self._last_hb_sent >= 1.0:
            self._last_hb_sent = wall
            self.link.send(
                self.link.mav.heartbeat_encode(
                    mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
                    mavlink.MAV_AUTOPILOT_INVALID,
                    0,
                    0,
                    mavlink.MAV_STATE_ACTIVE,
                )
            )
        if self.on_pass is not None:
            self.on_pass(new_att, recv_wall, time.monotonic())
        return new_att

    def _dispatch(self, m: Any, wall: float) -> bool:
        kind = m.get_type()
        if self.telem is None:
            return False
        ids = (m.get_srcSystem(), m.get_srcComponent())
        mine = ids == (self.telem.target_system, self.telem.target_component)
        if kind == "HEARTBEAT" and not mine and _is_autopilot(m):
            self._another_autopilot(ids)
        if kind in SETPOINT_MESSAGES and not mine:
            if getattr(m, "target_system", 0) in (0, self.telem.target_system):
                self.other_setpoint = (wall, ids[0], kind)
                self.link.counters["rx_other_setpoints"] += 1
            return False
        if kind == "COMMAND_ACK" and mine:
            target = getattr(m, "target_system", 0)
            self.all_acks.append(Ack(wall, m.command, m.result, target))
            if target in (0, self.link.mav.srcSystem):  # an ACK to a ground station is not ours
                self.acks[m.command] = (m.result, wall)
        elif kind == "ATTITUDE_TARGET" and mine:
            rates = (float(m.body_roll_rate), float(m.body_pitch_rate), float(m.body_yaw_rate))
            self.attitude_target = (wall, m.type_mask, rates, float(m.thrust))
        elif kind == "STATUSTEXT" and mine:
            text = m.text if isinstance(m.text, str) else m.text.decode(errors="replace")
            self.texts.append((wall, m.severity, text))
            log.info("autopilot: %s", text)
        elif kind == "PARAM_VALUE" and mine and self.info is not None:
            value = decode_param(m.param_value, m.param_type, self.info.params_bytewise)
            self.params[str(m.param_id).rstrip("\x00")] = value
        elif kind == "EXTENDED_SYS_STATE" and mine:
            self.landed_state = m.landed_state
        new_att = self.telem.update(m, wall) is not None
        if mine:
            self.seen_msg_ids.add(m.get_msgId())
            # in the autopilot's time, as every other rule of the flight (a lockstep or sped-up
            # simulator's estimate-loss time is its own, not the wall clock's)
            self.health.update(m, self.telem.clock.now(wall))
        return new_att

    def _another_autopilot(self, ids: tuple[int, int]) -> None:
        """A HEARTBEAT of an autopilot that is not ours: reported once, counted, not followed."""
        self.link.counters["rx_other_autopilot"] += 1
        if ids not in self._other_autopilots:
            self._other_autopilots.add(ids)
            info = self.autopilot()
            log.warning(
                "another autopilot (system %d, component %d) on the link: ignored; flying "
                "system %d, component %d",
                *ids,
                info.system_id,
                info.component_id,
            )

    # -- what discovery sets up --------------------------------------------------------------------
    def autopilot(self) -> AutopilotInfo:
        """The autopilot :meth:`discover` found (SequenceError before it)."""
        return required(self.info, "the autopilot's address (discover)")

    def telemetry(self) -> Telemetry:
        """The telemetry :meth:`discover` started (SequenceError before it)."""
        return required(self.telem, "the autopilot's telemetry (discover)")

    # -- discovery ------------------------------------------------------------------------------
    def discover(self, timeout_s: float) -> AutopilotInfo:
        """Wait for the first autopilot HEARTBEAT (not a GCS, camera or companion; of system
        ``--target-system`` if given), pin the link to it and, with ``--setup-signing``, hand
        it the signing key (:meth:`setup_signing`)."""
        sec = self.security
        if sec.setup_signing:
            self.link.verify = False  # the autopilot does not sign until it has the key
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            self.check_stop()
            for m in self.link.recv(min(0.05, max(0.0, end - time.monotonic()))):
                if m.get_type() != "HEARTBEAT" or not _is_autopilot(m):
                    continue
                if sec.target_system is not None and m.get_srcSystem() != sec.target_system:
                    self.link.counters["rx_other_autopilot"] += 1
                    continue
                info = AutopilotInfo(m.get_srcSystem(), m.get_srcComponent(), m.autopilot, m.type)
                self.info = info
                self.telem = Telemetry(info.system_id, info.component_id, self.lockstep)
                self.telem.update(m, time.monotonic())
                self.link.pin(info.system_id, info.component_id)  # udpin: answer only it
                if sec.setup_signing:
                    self.setup_signing(max(1.0, end - time.monotonic()))
                return info
            if time.monotonic() - self._last_hb_sent >= 1.0:  # udpout peers hear us first
                self._last_hb_sent = time.monotonic()
                self.link.send(
                    self.link.mav.heartbeat_encode(
                        mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0
                    )
                )
        extra = f" (last link error: {self.link.last_error})" if self.link.last_error else ""
        c = self.link.counters
        dropped = c["rx_unsigned"] + c["rx_bad_signature"] + c["rx_replayed"]
        if dropped:
            extra += (
                f"; signing: dropped {c['rx_unsigned']} unsigned, {c['rx_bad_signature']} "
                f"badly signed, {c['rx_replayed']} replayed messages (does the autopilot sign "
                "with this key? PX4 v1.16 does not sign; ArduPilot: --setup-signing)"
            )
        raise LinkTimeout(f"no autopilot HEARTBEAT within {timeout_s:g} s{extra}")

    def setup_signing(self, timeout_s: float) -> None:
        """Send the key to the autopilot (SETUP_SIGNING, ArduPilot) and wait for its first
        HEARTBEAT signed with it. SETUP_SIGNING has no ACK: the signed HEARTBEAT is the answer.
        The key travels in clear: do this over a link you trust (USB, a wire), once."""
        info = self.autopilot()
        key = self.link.verifier and self.security.signing_key
        if not key:
            raise FlightRefused("--setup-signing needs --signing-key FILE")
        if info.kind != "ardupilot":
            why = (
                "PX4 v1.16 does not implement MAVLink 2 signing (no SETUP_SIGNING); fly it "
                "without --signing-key"
                if info.kind == "px4"
                else f"autopilot type {info.autopilot} does not take SETUP_SIGNING"
            )
            raise FlightRefused(f"--setup-signing: {why}")
        msg = self.link.mav.setup_signing_encode(
            info.system_id, info.component_id, list(key), timestamp_now()
        )
        self.link.verify = True
        end = time.monotonic() + timeout_s
        next_send = -math.inf
        while time.monotonic() < end:
            if time.monotonic() >= next_send:  # no ACK: resent until the signed HEARTBEAT
                self.link.send(msg)
                next_send = time.monotonic() + 0.5
            for m in self.link.recv(0.05):
                mine = (m.get_srcSystem(), m.get_srcComponent()) == (
                    info.system_id,
                    info.component_id,
                )
                if mine and m.get_type() == "HEARTBEAT":
                    log.info("signing: the autopilot signs with our key")
                    return
        raise LinkTimeout(
            f"--setup-signing: no HEARTBEAT signed with our key within {timeout_s:.1f} s "
            "(does the autopilot accept SETUP_SIGNING on this link?)"
        )

    # -- commands -------------------------------------------------------------------------------
    def command(
        self,
        name: str,
        cmd: int,
        params: tuple[float, ...],
        retry_s: float = COMMAND_RETRY_S,
        deadline_s: float = COMMAND_DEADLINE_S,
        done: Callable[[], bool] | None = None,
    ) -> int:
        """COMMAND_LONG and its ACK: sent again every ``retry_s`` without an answer, given up
        after ``deadline_s`` (LinkTimeout); raises CommandRejected unless ACCEPTED.

        ``done``, looked at on every pass of the wait, ends it early as if accepted (a HEARTBEAT
        that already shows the mode asked for confirms a mode change whose ACK was lost; a
        take-over ends the wait for good). Every pass of the wait is a pass of :meth:`spin`, so
        whatever the caller streams (setpoints) keeps flowing while it waits."""
        info = self.autopilot()
        if self.lockstep:
            # a lockstep simulator is local (nothing is lost) and what it does must depend on
            # the messages alone: a resend on the wall clock of a busy machine would be one more
            # command to it (a stream re-phased), so one send and the whole deadline
            retry_s = deadline_s
        p = list(params) + [math.nan] * (7 - len(params))
        sent_at = time.monotonic()
        give_up = sent_at + deadline_s
        attempt = 0
        while True:
            self.check_stop()  # a forced exit sends nothing more, not even this command
            self.acks.pop(cmd, None)
            self.link.send(
                self.link.mav.command_long_encode(
                    info.system_id, info.component_id, cmd, attempt & 0xFF, *p
                )
            )
            attempt += 1
            resend = min(time.monotonic() + retry_s, give_up)
            while time.monotonic() < resend:
                self.spin(0.01)
                if done is not None and done():
                    return int(mavlink.MAV_RESULT_ACCEPTED)
                if cmd in self.acks:
                    result = self.acks[cmd][0]
                    if result == mavlink.MAV_RESULT_IN_PROGRESS:
                        resend = give_up  # it is being done: wait for the final answer
                        continue
                    if result != mavlink.MAV_RESULT_ACCEPTED:
                        why = self._reason_since(sent_at)
                        raise CommandRejected(name, result, _RESULT_BY_VALUE.get(result, "?"), why)
                    return int(result)
            if time.monotonic() >= give_up:
                raise LinkTimeout(f"{name}: no COMMAND_ACK in {deadline_s:g} s ({attempt} tries)")

    def _reason_since(self, t0: float, wait_s: float = 0.3) -> str:
        """The autopilot's STATUSTEXT explaining a refusal: sent before or just after the ACK."""
        end = time.monotonic() + wait_s
        while True:
            texts = [
                txt
                for wall, sev, txt in self.texts
                if wall >= t0 and sev <= mavlink.MAV_SEVERITY_WARNING
            ]
            if texts or time.monotonic() >= end:
                return texts[-1] if texts else ""
            self.spin(0.01)

    def set_interval(self, msg_id: int, rate_hz: float, quiet: bool = False) -> bool:
        """SET_MESSAGE_INTERVAL (``rate_hz`` ≤ 0: stop the stream, interval −1); False (and a
        log line, at debug level when ``quiet``) when the autopilot refuses it."""
        interval_us = 1e6 / rate_hz if rate_hz > 0 else -1.0
        try:
            self.command(
                f"SET_MESSAGE_INTERVAL({msg_id})",
                mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                (msg_id, interval_us, 0.0, 0.0, 0.0, 0.0, 0.0),
                deadline_s=1.5,
            )
        except (CommandRejected, LinkTimeout) as exc:
            (log.debug if quiet else log.warning)("stream rate not set: %s", exc)
            return False
        return True

    def read_param(self, name: str, timeout_s: float = 0.3, tries: int = 7) -> float | None:
        """PARAM_REQUEST_READ, asked again every ``timeout_s``; None when it does not come."""
        info = self.autopilot()
        if self.lockstep:  # one request, the whole wait (see command)
            timeout_s, tries = timeout_s * tries, 1
        self.params.pop(name, None)
        for _ in range(tries):
            self.link.send(
                self.link.mav.param_request_read_encode(
                    info.system_id, info.component_id, name.encode(), -1
                )
            )
            end = time.monotonic() + timeout_s
            while time.monotonic() < end:
                self.spin(0.01)
                if name in self.params:
                    return self.params[name]
        return None

    def set_param(
        self, name: str, value: float, is_int: bool, timeout_s: float = 0.3, tries: int = 7
    ) -> bool:
        """PARAM_SET, encoded the autopilot's way, confirmed by the echoed PARAM_VALUE (sent
        again every ``timeout_s`` without an echo: setting a value twice is setting it)."""
        info = self.autopilot()
        ptype = mavlink.MAV_PARAM_TYPE_INT32 if is_int else mavlink.MAV_PARAM_TYPE_REAL32
        raw = encode_param(value, ptype, info.params_bytewise)
        if self.lockstep:  # one request, the whole wait (see command)
            timeout_s, tries = timeout_s * tries, 1
        self.params.pop(name, None)
        for _ in range(tries):
            self.link.send(
                self.link.mav.param_set_encode(
                    info.system_id, info.component_id, name.encode(), raw, ptype
                )
            )
            end = time.monotonic() + timeout_s
            while time.monotonic() < end:
                self.spin(0.01)
                if name in self.params:
                    return abs(self.params[name] - value) < 1e-6
        return False
