"""A pilot's ground station on PX4's GCS link, for tests that take the vehicle away from us.

PX4 SITL instance N serves its GCS link on UDP 18570+N (and sends to 14550 until someone talks
to it, then to whoever did). :class:`GroundStation` is a second MAVLink client there
(:class:`tests.peers.gcs.GroundStation` over UDP): what a pilot's QGC would be: it flips the mode
(DO_SET_MODE), kills the motors (a forced disarm), lands.
"""

from __future__ import annotations

import math
import socket
import struct

from pymavlink.dialects.v20 import common as mavlink

from tests.peers import gcs

#: PX4 main modes in HEARTBEAT.custom_mode (bits 16–23) and AUTO sub modes (bits 24–31)
PX4_MAIN_AUTO, PX4_MAIN_OFFBOARD = 4, 6
PX4_SUB_LOITER, PX4_SUB_LAND = 3, 6
#: MAV_CMD_COMPONENT_ARM_DISARM param2: disarm even in flight (a kill switch)
FORCE_DISARM = 21196.0


def px4_mode(custom_mode: int) -> tuple[int, int]:
    """(main mode, sub mode) of a PX4 HEARTBEAT's custom_mode."""
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


class Heard(gcs.Heard):
    """What the ground station heard from PX4 (its autopilot component)."""

    @property
    def mode(self) -> tuple[int, int]:
        return px4_mode(self.custom_mode)


class GroundStation(gcs.GroundStation[Heard]):
    """A GCS client of PX4 SITL instance ``instance`` (udpout to 127.0.0.1:18570+N).

    ``port`` / ``bind_port`` / ``mav_type`` make it another kind of client: e.g. an onboard
    computer on the offboard link (``port`` 14580+N, ``bind_port`` 14540+N, where PX4 sends,
    MAV_TYPE_ONBOARD_CONTROLLER)."""

    autopilot = "PX4"
    command_retry_s = 0.5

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
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1", bind_port))
        # PX4 SITL: MAV_SYS_ID = instance + 1
        super().__init__(sock, mavlink, Heard(), instance + 1, system_id, component_id, mav_type)

    def write(self, frame: bytes) -> None:
        self.sock.sendto(frame, self.addr)

    def _recv(self) -> bytes:
        return self.sock.recv(65535)

    def state(self) -> str:
        return f"PX4 mode {self.heard.mode}, armed {self.heard.armed}"

    def px4_time_s(self) -> float:
        """PX4's time (s since boot) from the newest time_boot_ms heard (nan before any)."""
        return self.autopilot_s()

    def wait_px4_s(self, dt_s: float, timeout_s: float) -> None:
        """Let ``dt_s`` of PX4's time pass (``timeout_s`` wall at most)."""
        self.wait_autopilot_s(dt_s, timeout_s)

    # -- a pilot's switches ---------------------------------------------------------------------
    def set_mode(self, main: int, sub: int = 0) -> int:
        """DO_SET_MODE (custom mode ``main``/``sub``), as a mode switch."""
        return self.set_custom_mode(main, sub)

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
        m = self.param_value(name, timeout_s)
        v = m.param_value
        return float(v), int(m.param_type), struct.pack("<f", v)

    def set_param_px4(self, name: str, value: float, timeout_s: float = 5.0) -> float:
        """PARAM_SET of a PX4 float (REAL32) parameter; the value PX4 then holds."""
        m = self.param_set(name, value, mavlink.MAV_PARAM_TYPE_REAL32, timeout_s)
        return float(m.param_value)

    def read_param_px4(self, name: str, timeout_s: float = 5.0) -> float | int:
        """A PX4 parameter's value: PX4 packs integers bytewise into PARAM_VALUE's float."""
        value, ptype, raw = self.read_param(name, timeout_s)
        if ptype == mavlink.MAV_PARAM_TYPE_REAL32:
            return value
        return int(struct.unpack("<i", raw)[0])
