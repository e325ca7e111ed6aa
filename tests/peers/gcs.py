"""A pilot's ground station: a MAVLink client of a real autopilot beside the bridge.

Written on pymavlink's generated codec and a plain socket, not on ``vt_offboard``: system 255,
component 190, HEARTBEATs at 1 Hz (MAV_TYPE_GCS unless told otherwise), every wait with a
deadline. :class:`GroundStation` is the part every autopilot shares (receiving, what it heard,
waits, COMMAND_LONG with its ACK, PARAM_REQUEST_READ, SET_MESSAGE_INTERVAL); a subclass gives the
socket (:meth:`GroundStation.write`, :meth:`GroundStation._recv`) and the autopilot's own words
(its modes, its switches).
"""

from __future__ import annotations

import math
import select
import socket
import subprocess
import time
import types
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar, Generic, Self, TypeVar

from pymavlink.dialects.v20 import common as mavlink


@dataclass
class Heard:
    """What the ground station heard from the autopilot (its target system; HEARTBEATs of
    component 1)."""

    custom_mode: int = -1
    base_mode: int = 0
    time_boot_ms: int = -1
    heartbeats: int = 0
    #: every HEARTBEAT: (the autopilot's s of the newest time_boot_ms heard before it,
    #: custom_mode, base_mode)
    heartbeat_log: list[tuple[float, int, int]] = field(default_factory=list)
    acks: list[tuple[float, int, int]] = field(default_factory=list)  # wall, command, result
    texts: list[tuple[float, str]] = field(default_factory=list)
    counts: dict[str, int] = field(default_factory=dict)

    @property
    def armed(self) -> bool:
        return bool(self.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    def said(self, text: str) -> bool:
        """Whether a STATUSTEXT contained ``text``."""
        return any(text in t for _, t in self.texts)


H = TypeVar("H", bound=Heard)


class GroundStation(Generic[H]):
    """A ground-station client of system ``target_system`` over ``sock``, encoding with the
    pymavlink dialect module ``dialect`` (``robust``: undecodable bytes become BAD_DATA, counted
    and ignored, rather than an exception); what it hears goes to ``heard``."""

    #: the autopilot's name in the waits' messages ("PX4", "ArduPilot")
    autopilot: ClassVar[str] = "the autopilot"
    #: how often :meth:`command` resends a COMMAND_LONG that has no ACK yet (wall s)
    command_retry_s: ClassVar[float] = 0.5

    def __init__(
        self,
        sock: socket.socket,
        dialect: Any,
        heard: H,
        target_system: int,
        system_id: int = 255,
        component_id: int = 190,
        mav_type: int = mavlink.MAV_TYPE_GCS,
        robust: bool = False,
    ) -> None:
        self.sock = sock
        self.target_system = target_system
        self.mav_type = mav_type
        self.mav = dialect.MAVLink(self, srcSystem=system_id, srcComponent=component_id)
        if robust:
            self.mav.robust_parsing = True
        self.heard = heard
        self.on_message: Callable[[Any, float], None] | None = None
        self._next_hb = 0.0

    # pymavlink writes encoded frames to its "file": ours sends them
    def write(self, frame: bytes) -> None:
        """Send one encoded frame (the subclass's socket)."""
        raise NotImplementedError

    def _recv(self) -> bytes:
        """What the socket has (it is readable)."""
        raise NotImplementedError

    def close(self) -> None:
        self.sock.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: types.TracebackType | None,
    ) -> None:
        self.close()

    def spin(self, timeout_s: float) -> None:
        """Receive for at most ``timeout_s``; send our HEARTBEAT when due (1 Hz)."""
        end = time.monotonic() + timeout_s
        while True:
            now = time.monotonic()
            if now >= self._next_hb:
                self._next_hb = now + 1.0
                self.mav.heartbeat_send(self.mav_type, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            r, _, _ = select.select([self.sock], [], [], max(0.0, min(end, self._next_hb) - now))
            if r:
                data = self._recv()
                wall = time.monotonic()
                for m in self.mav.parse_buffer(data) or []:
                    self._note(m, wall)
            if time.monotonic() >= end:
                return

    def _note(self, m: Any, wall: float) -> None:
        h = self.heard
        t = m.get_type()
        h.counts[t] = h.counts.get(t, 0) + 1
        if m.get_srcSystem() != self.target_system or t == "BAD_DATA":
            return
        tbm = getattr(m, "time_boot_ms", None)
        if isinstance(tbm, int) and tbm > h.time_boot_ms:
            h.time_boot_ms = tbm
        if t == "HEARTBEAT" and m.get_srcComponent() == 1:
            h.custom_mode, h.base_mode = m.custom_mode, m.base_mode
            h.heartbeats += 1
            h.heartbeat_log.append((self.autopilot_s(), m.custom_mode, m.base_mode))
        elif t == "COMMAND_ACK":
            h.acks.append((wall, m.command, m.result))
        elif t == "STATUSTEXT":
            h.texts.append((wall, m.text))
        if self.on_message is not None:
            self.on_message(m, wall)

    def state(self) -> str:
        """What the autopilot was last heard to be doing (for a wait's failure message)."""
        return f"{self.autopilot} mode {self.heard.custom_mode}, armed {self.heard.armed}"

    def wait(self, what: str, done: Callable[[H], bool], timeout_s: float) -> None:
        """Spin until ``done(heard)``; AssertionError naming ``what`` after ``timeout_s`` wall."""
        end = time.monotonic() + timeout_s
        while not done(self.heard):
            if time.monotonic() > end:
                raise AssertionError(
                    f"ground station: {what} not seen within {timeout_s:g} s ({self.state()})"
                )
            self.spin(0.02)

    def wait_flying(
        self,
        proc: subprocess.Popen[bytes],
        what: str,
        done: Callable[[H], bool],
        timeout_s: float,
        before: str,
    ) -> float:
        """:meth:`wait` for ``done`` while ``proc`` (fly) runs: AssertionError "fly exited
        before ``before``" when it exits first. The autopilot's time (s) then."""

        def running_and_done(h: H) -> bool:
            if proc.poll() is not None:
                raise AssertionError(f"fly exited ({proc.returncode}) before {before}")
            return done(h)

        self.wait(what, running_and_done, timeout_s)
        return self.autopilot_s()

    def wait_exit(self, proc: subprocess.Popen[bytes], timeout_s: float) -> None:
        """Keep the ground station talking until ``proc`` exits (``timeout_s`` wall at most)."""
        end = time.monotonic() + timeout_s
        while proc.poll() is None and time.monotonic() < end:
            self.spin(0.05)

    def autopilot_s(self) -> float:
        """The autopilot's time (s since boot) from the newest time_boot_ms heard (nan before
        any)."""
        t = self.heard.time_boot_ms
        return t / 1000.0 if t >= 0 else math.nan

    def wait_autopilot_s(self, dt_s: float, timeout_s: float) -> None:
        """Let ``dt_s`` of the autopilot's time pass (``timeout_s`` wall at most)."""
        self.wait(f"{self.autopilot}'s clock", lambda h: h.time_boot_ms >= 0, timeout_s)
        t_end = self.autopilot_s() + dt_s
        self.wait(
            f"{dt_s:g} s of {self.autopilot}'s time",
            lambda h: h.time_boot_ms / 1000 >= t_end,
            timeout_s,
        )

    def command(
        self,
        cmd: int,
        params: tuple[float, ...],
        timeout_s: float = 5.0,
        retry_s: float | None = None,
    ) -> int:
        """COMMAND_LONG (resent every ``retry_s``, by default :attr:`command_retry_s`, with a
        rising confirmation) until the autopilot ACKs it; the MAV_RESULT. AssertionError when no
        ACK comes within ``timeout_s``."""
        if retry_s is None:
            retry_s = self.command_retry_s
        p = [*params, *([0.0] * (7 - len(params)))]
        n_acks = len(self.heard.acks)
        end = time.monotonic() + timeout_s
        confirmation = 0
        while time.monotonic() < end:
            self.mav.command_long_send(self.target_system, 1, cmd, confirmation, *p)
            confirmation = min(confirmation + 1, 255)
            retry_end = min(end, time.monotonic() + retry_s)
            while time.monotonic() < retry_end:
                self.spin(0.01)
                for _, c, result in self.heard.acks[n_acks:]:
                    if c == cmd and result != mavlink.MAV_RESULT_IN_PROGRESS:
                        return int(result)
        raise AssertionError(f"ground station: no COMMAND_ACK for command {cmd} in {timeout_s} s")

    def set_custom_mode(self, *custom: int) -> int:
        """DO_SET_MODE with the custom mode ``custom`` (params 2, 3, …), as a mode switch."""
        return self.command(
            mavlink.MAV_CMD_DO_SET_MODE,
            (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, *map(float, custom)),
        )

    def request(self, msg_id: int, rate_hz: float) -> int:
        """SET_MESSAGE_INTERVAL on this link (``rate_hz`` of the autopilot's time); the
        MAV_RESULT."""
        return self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (float(msg_id), 1e6 / rate_hz))

    def param_value(self, name: str, timeout_s: float = 5.0) -> Any:
        """PARAM_REQUEST_READ (resent every 0.3 s) until the autopilot's PARAM_VALUE of ``name``
        comes: that message. AssertionError when none comes within ``timeout_s``."""
        got: list[Any] = []

        def grab(m: Any, _wall: float) -> None:
            if m.get_type() == "PARAM_VALUE" and m.param_id == name:
                got.append(m)

        prev, self.on_message = self.on_message, grab
        try:
            end = time.monotonic() + timeout_s
            while not got and time.monotonic() < end:
                self.mav.param_request_read_send(self.target_system, 1, name.encode(), -1)
                self.spin(0.3)
        finally:
            self.on_message = prev
        if not got:
            raise AssertionError(f"ground station: PARAM_VALUE {name} not received")
        return got[0]

    def param_set(self, name: str, value: float, param_type: int, timeout_s: float = 5.0) -> Any:
        """PARAM_SET (resent every 0.3 s) until the autopilot answers with the PARAM_VALUE of
        ``name``: that message (what it now holds). AssertionError when none comes."""
        got: list[Any] = []

        def grab(m: Any, _wall: float) -> None:
            if m.get_type() == "PARAM_VALUE" and m.param_id == name:
                got.append(m)

        prev, self.on_message = self.on_message, grab
        try:
            end = time.monotonic() + timeout_s
            while not got and time.monotonic() < end:
                self.mav.param_set_send(self.target_system, 1, name.encode(), value, param_type)
                self.spin(0.3)
        finally:
            self.on_message = prev
        if not got:
            raise AssertionError(f"ground station: no PARAM_VALUE for {name} after PARAM_SET")
        return got[-1]
