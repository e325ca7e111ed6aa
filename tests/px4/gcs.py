"""A pilot's ground station on PX4's GCS link, for tests that take the vehicle away from us.

PX4 SITL instance N serves its GCS link on UDP 18570+N (and sends to 14550 until someone talks
to it, then to whoever did). :class:`GroundStation` is a second MAVLink client there, written on
pymavlink's generated codec and a plain socket, not on ``vt_offboard``: system 255, component
190, MAV_TYPE_GCS HEARTBEATs at 1 Hz, every wait with a deadline. It is what a pilot's QGC
would be: it flips the mode (DO_SET_MODE), kills the motors (a forced disarm), lands.
"""

from __future__ import annotations

import math
import select
import socket
import struct
import time
import types
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Self

from pymavlink.dialects.v20 import common as mavlink

#: PX4 main modes in HEARTBEAT.custom_mode (bits 16–23) and AUTO sub modes (bits 24–31)
PX4_MAIN_AUTO, PX4_MAIN_OFFBOARD = 4, 6
PX4_SUB_LOITER, PX4_SUB_LAND = 3, 6
#: MAV_CMD_COMPONENT_ARM_DISARM param2: disarm even in flight (a kill switch)
FORCE_DISARM = 21196.0


def px4_mode(custom_mode: int) -> tuple[int, int]:
    """(main mode, sub mode) of a PX4 HEARTBEAT's custom_mode."""
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


@dataclass
class Heard:
    """What the ground station heard from PX4 (its autopilot component)."""

    custom_mode: int = -1
    base_mode: int = 0
    time_boot_ms: int = -1
    heartbeats: int = 0
    acks: list[tuple[float, int, int]] = field(default_factory=list)  # wall, command, result
    texts: list[tuple[float, str]] = field(default_factory=list)
    counts: dict[str, int] = field(default_factory=dict)

    @property
    def armed(self) -> bool:
        return bool(self.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def mode(self) -> tuple[int, int]:
        return px4_mode(self.custom_mode)


class GroundStation:
    """A GCS client of PX4 SITL instance ``instance`` (udpout to 127.0.0.1:18570+N).

    ``port`` / ``bind_port`` / ``mav_type`` make it another kind of client: e.g. an onboard
    computer on the offboard link (``port`` 14580+N, ``bind_port`` 14540+N, where PX4 sends,
    MAV_TYPE_ONBOARD_CONTROLLER)."""

    def __init__(
        self,
        instance: int,
        system_id: int = 255,
        component_id: int = 190,
        port: int | None = None,
        bind_port: int = 0,
        mav_type: int = mavlink.MAV_TYPE_GCS,
    ) -> None:
        self.addr = ("127.0.0.1", 18570 + instance if port is None else port)
        self.target_system = instance + 1  # PX4 SITL: MAV_SYS_ID = instance + 1
        self.mav_type = mav_type
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", bind_port))
        self.mav = mavlink.MAVLink(self, srcSystem=system_id, srcComponent=component_id)
        self.heard = Heard()
        self.on_message: Callable[[Any, float], None] | None = None
        self._next_hb = 0.0

    # pymavlink writes encoded frames to its "file": ours sends them
    def write(self, frame: bytes) -> None:
        self.sock.sendto(frame, self.addr)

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
                data = self.sock.recv(65535)
                wall = time.monotonic()
                for m in self.mav.parse_buffer(data) or []:
                    self._note(m, wall)
            if time.monotonic() >= end:
                return

    def _note(self, m: Any, wall: float) -> None:
        h = self.heard
        t = m.get_type()
        h.counts[t] = h.counts.get(t, 0) + 1
        if m.get_srcSystem() != self.target_system:
            return
        tbm = getattr(m, "time_boot_ms", None)
        if isinstance(tbm, int) and tbm > h.time_boot_ms:
            h.time_boot_ms = tbm
        if t == "HEARTBEAT" and m.get_srcComponent() == 1:
            h.custom_mode, h.base_mode = m.custom_mode, m.base_mode
            h.heartbeats += 1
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
                    f"ground station: {what} not seen within {timeout_s:g} s "
                    f"(PX4 mode {self.heard.mode}, armed {self.heard.armed})"
                )
            self.spin(0.02)

    def px4_time_s(self) -> float:
        """PX4's time (s since boot) from the newest time_boot_ms heard (nan before any)."""
        t = self.heard.time_boot_ms
        return t / 1000.0 if t >= 0 else math.nan

    def wait_px4_s(self, dt_s: float, timeout_s: float) -> None:
        """Let ``dt_s`` of PX4's time pass (``timeout_s`` wall at most)."""
        self.wait("PX4's clock", lambda h: h.time_boot_ms >= 0, timeout_s)
        t_end = self.px4_time_s() + dt_s
        self.wait(f"{dt_s:g} s of PX4's time", lambda h: h.time_boot_ms / 1000 >= t_end, timeout_s)

    def command(
        self, cmd: int, params: tuple[float, ...], timeout_s: float = 5.0, retry_s: float = 0.5
    ) -> int:
        """COMMAND_LONG (resent every ``retry_s`` with a rising confirmation) until PX4 ACKs it;
        the MAV_RESULT. AssertionError when no ACK comes within ``timeout_s``."""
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

    # -- a pilot's switches ---------------------------------------------------------------------
    def set_mode(self, main: int, sub: int = 0) -> int:
        """DO_SET_MODE (custom mode ``main``/``sub``), as a mode switch."""
        return self.command(
            mavlink.MAV_CMD_DO_SET_MODE,
            (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, float(main), float(sub)),
        )

    def hold(self) -> int:
        """AUTO.LOITER (HOLD): DO_SET_MODE 1, 4, 3."""
        return self.set_mode(PX4_MAIN_AUTO, PX4_SUB_LOITER)

    def kill(self) -> int:
        """Disarm now, in flight too (MAV_CMD_COMPONENT_ARM_DISARM 0, 21196)."""
        return self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (0.0, FORCE_DISARM))

    def land(self) -> int:
        """MAV_CMD_NAV_LAND here (AUTO.LAND)."""
        nan = math.nan
        return self.command(mavlink.MAV_CMD_NAV_LAND, (0.0, 0.0, 0.0, nan, nan, nan, nan))

    def read_param(self, name: str, timeout_s: float = 5.0) -> tuple[float, int, bytes]:
        """PARAM_REQUEST_READ: (the float as sent, param_type, its 4 bytes little-endian)."""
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
        v = got[0].param_value
        return float(v), int(got[0].param_type), struct.pack("<f", v)

    def set_param_px4(self, name: str, value: float, timeout_s: float = 5.0) -> float:
        """PARAM_SET of a PX4 float (REAL32) parameter, resent every 0.3 s until PX4 answers
        with its PARAM_VALUE; the value PX4 then holds. AssertionError when none comes."""
        got: list[Any] = []

        def grab(m: Any, _wall: float) -> None:
            if m.get_type() == "PARAM_VALUE" and m.param_id == name:
                got.append(m)

        prev, self.on_message = self.on_message, grab
        try:
            end = time.monotonic() + timeout_s
            while not got and time.monotonic() < end:
                self.mav.param_set_send(
                    self.target_system, 1, name.encode(), value, mavlink.MAV_PARAM_TYPE_REAL32
                )
                self.spin(0.3)
        finally:
            self.on_message = prev
        if not got:
            raise AssertionError(f"ground station: no PARAM_VALUE for {name} after PARAM_SET")
        return float(got[-1].param_value)

    def read_param_px4(self, name: str, timeout_s: float = 5.0) -> float | int:
        """A PX4 parameter's value: PX4 packs integers bytewise into PARAM_VALUE's float."""
        value, ptype, raw = self.read_param(name, timeout_s)
        if ptype == mavlink.MAV_PARAM_TYPE_REAL32:
            return value
        return int(struct.unpack("<i", raw)[0])
