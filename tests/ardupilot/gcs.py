"""A pilot's ground station on ArduCopter SITL's SERIAL1 (TCP 5762+10N), for the tests' own view.

Written on pymavlink's generated codec and a plain TCP socket, not on ``vt_offboard``: system 255,
component 190, MAV_TYPE_GCS HEARTBEATs at 1 Hz, every wait with a deadline. It is what a pilot's
Mission Planner would be beside the bridge (which has SERIAL0): it reads and sets parameters, flips
the mode (DO_SET_MODE), lands. ArduCopter serves one client per serial port, so one
:class:`GroundStation` is kept for a whole ArduCopter run.

ArduCopter sends nothing but HEARTBEAT and STATUSTEXT until asked (README): :meth:`request` asks
for a message at a rate of ArduPilot's time (SET_MESSAGE_INTERVAL, per link). SYSTEM_TIME gives
the ground station ArduPilot's clock (``time_boot_ms``).
"""

from __future__ import annotations

import math
import select
import socket
import time
import types
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Self

from pymavlink.dialects.v20 import ardupilotmega as mavlink

#: ArduCopter's custom_mode numbers (HEARTBEAT, DO_SET_MODE param2, the dataflash MODE.ModeNum)
STABILIZE, GUIDED, LOITER, LAND, BRAKE = 0, 4, 5, 9, 17
MODE_NAMES = {
    STABILIZE: "STABILIZE",
    GUIDED: "GUIDED",
    LOITER: "LOITER",
    LAND: "LAND",
    BRAKE: "BRAKE",
}


def mode_name(custom_mode: int) -> str:
    """ArduCopter's name for a custom_mode (its number where not one of ours)."""
    return MODE_NAMES.get(custom_mode, str(custom_mode))


@dataclass
class Heard:
    """What the ground station heard from ArduCopter (system 1, component 1)."""

    custom_mode: int = -1
    base_mode: int = 0
    time_boot_ms: int = -1
    #: every HEARTBEAT: (ArduPilot s of the newest time_boot_ms heard before it, custom_mode,
    #: base_mode)
    heartbeats: list[tuple[float, int, int]] = field(default_factory=list)
    acks: list[tuple[float, int, int]] = field(default_factory=list)  # wall, command, result
    texts: list[tuple[float, str]] = field(default_factory=list)
    counts: dict[str, int] = field(default_factory=dict)

    @property
    def armed(self) -> bool:
        return bool(self.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    def said(self, text: str) -> bool:
        """Whether a STATUSTEXT contained ``text``."""
        return any(text in t for _, t in self.texts)


class GroundStation:
    """A GCS client of ArduCopter's TCP serial port ``port`` (127.0.0.1), connected within
    ``connect_s`` of wall time (the port opens ~0.4 s after the SITL starts)."""

    def __init__(
        self,
        port: int,
        connect_s: float = 20.0,
        system_id: int = 255,
        component_id: int = 190,
        target_system: int = 1,
    ) -> None:
        self.target_system = target_system
        self.sock = _connect(port, connect_s)
        self.mav = mavlink.MAVLink(self, srcSystem=system_id, srcComponent=component_id)
        self.mav.robust_parsing = True
        self.heard = Heard()
        self.on_message: Callable[[Any, float], None] | None = None
        self._next_hb = 0.0

    # pymavlink writes encoded frames to its "file": ours sends them
    def write(self, frame: bytes) -> None:
        self.sock.sendall(frame)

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
                self.mav.heartbeat_send(
                    mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0
                )
            r, _, _ = select.select([self.sock], [], [], max(0.0, min(end, self._next_hb) - now))
            if r:
                data = self.sock.recv(65536)
                if not data:
                    raise ConnectionError("ArduCopter closed the ground station's TCP link")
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
            h.heartbeats.append((self.ap_time_s(), m.custom_mode, m.base_mode))
        elif t == "COMMAND_ACK":
            h.acks.append((wall, m.command, m.result))
        elif t == "STATUSTEXT":
            h.texts.append((wall, m.text))
        if self.on_message is not None:
            self.on_message(m, wall)

    def wait(self, what: str, done: Callable[[Heard], bool], timeout_s: float) -> None:
        """Spin until ``done(heard)``; AssertionError naming ``what`` after ``timeout_s`` wall."""
        end = time.monotonic() + timeout_s
        while not done(self.heard):
            if time.monotonic() > end:
                raise AssertionError(
                    f"ground station: {what} not seen within {timeout_s:g} s (ArduCopter mode "
                    f"{mode_name(self.heard.custom_mode)}, armed {self.heard.armed}, last texts "
                    f"{[t for _, t in self.heard.texts[-5:]]})"
                )
            self.spin(0.02)

    def ap_time_s(self) -> float:
        """ArduPilot's time (s since boot) from the newest time_boot_ms heard (nan before any)."""
        t = self.heard.time_boot_ms
        return t / 1000.0 if t >= 0 else math.nan

    def wait_ap_s(self, dt_s: float, timeout_s: float) -> None:
        """Let ``dt_s`` of ArduPilot's time pass (``timeout_s`` wall at most)."""
        self.wait("ArduPilot's clock", lambda h: h.time_boot_ms >= 0, timeout_s)
        t_end = self.ap_time_s() + dt_s
        self.wait(
            f"{dt_s:g} s of ArduPilot's time", lambda h: h.time_boot_ms / 1000 >= t_end, timeout_s
        )

    def command(
        self, cmd: int, params: tuple[float, ...], timeout_s: float = 5.0, retry_s: float = 1.0
    ) -> int:
        """COMMAND_LONG (resent every ``retry_s`` with a rising confirmation) until ArduCopter
        ACKs it; the MAV_RESULT. AssertionError when no ACK comes within ``timeout_s``."""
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

    def request(self, msg_id: int, rate_hz: float) -> int:
        """SET_MESSAGE_INTERVAL on this link (``rate_hz`` of ArduPilot's time); the MAV_RESULT."""
        return self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (float(msg_id), 1e6 / rate_hz))

    def set_mode(self, custom_mode: int) -> int:
        """DO_SET_MODE 1, ``custom_mode`` (a pilot's mode switch)."""
        return self.command(
            mavlink.MAV_CMD_DO_SET_MODE,
            (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, float(custom_mode)),
        )

    def read_param(self, name: str, timeout_s: float = 5.0) -> tuple[float, int]:
        """PARAM_REQUEST_READ: (the value as ArduPilot sent it, a float; its param_type)."""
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
        return float(got[0].param_value), int(got[0].param_type)


def _connect(port: int, timeout_s: float) -> socket.socket:
    """A TCP connection to 127.0.0.1:``port``, retried until ``timeout_s`` (wall) has passed."""
    end = time.monotonic() + timeout_s
    while True:
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        try:
            sock.connect(("127.0.0.1", port))
            return sock
        except OSError as exc:
            sock.close()
            if time.monotonic() > end:
                raise ConnectionError(f"no TCP listener on 127.0.0.1:{port}: {exc}") from exc
            time.sleep(0.1)
