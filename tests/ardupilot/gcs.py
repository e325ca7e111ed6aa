"""A pilot's ground station on ArduCopter SITL's SERIAL1 (TCP 5762+10N), for the tests' own view.

:class:`tests.peers.gcs.GroundStation` over TCP: what a pilot's Mission Planner would be beside
the bridge (which has SERIAL0): it reads and sets parameters, flips the mode (DO_SET_MODE),
lands. ArduCopter serves one client per serial port, so one :class:`GroundStation` is kept for
a whole ArduCopter run.

ArduCopter sends nothing but HEARTBEAT and STATUSTEXT until asked (README): :meth:`request` asks
for a message at a rate of ArduPilot's time (SET_MESSAGE_INTERVAL, per link). SYSTEM_TIME gives
the ground station ArduPilot's clock (``time_boot_ms``).
"""

from __future__ import annotations

import socket
import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.peers import gcs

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


class GroundStation(gcs.GroundStation[gcs.Heard]):
    """A GCS client of ArduCopter's TCP serial port ``port`` (127.0.0.1), connected within
    ``connect_s`` of wall time (the port opens ~0.4 s after the SITL starts)."""

    autopilot = "ArduPilot"
    command_retry_s = 1.0

    def __init__(
        self,
        port: int,
        connect_s: float = 20.0,
        system_id: int = 255,
        component_id: int = 190,
        target_system: int = 1,
    ) -> None:
        sock = _connect(port, connect_s)
        super().__init__(
            sock, mavlink, gcs.Heard(), target_system, system_id, component_id, robust=True
        )

    def write(self, frame: bytes) -> None:
        self.sock.sendall(frame)

    def _recv(self) -> bytes:
        data = self.sock.recv(65536)
        if not data:
            raise ConnectionError("ArduCopter closed the ground station's TCP link")
        return data

    def state(self) -> str:
        h = self.heard
        return (
            f"ArduCopter mode {mode_name(h.custom_mode)}, armed {h.armed}, last texts "
            f"{[t for _, t in h.texts[-5:]]}"
        )

    def ap_time_s(self) -> float:
        """ArduPilot's time (s since boot) from the newest time_boot_ms heard (nan before any)."""
        return self.autopilot_s()

    def wait_ap_s(self, dt_s: float, timeout_s: float) -> None:
        """Let ``dt_s`` of ArduPilot's time pass (``timeout_s`` wall at most)."""
        self.wait_autopilot_s(dt_s, timeout_s)

    def set_mode(self, custom_mode: int) -> int:
        """DO_SET_MODE 1, ``custom_mode`` (a pilot's mode switch)."""
        return self.set_custom_mode(custom_mode)

    def read_param(self, name: str, timeout_s: float = 5.0) -> tuple[float, int]:
        """PARAM_REQUEST_READ: (the value as ArduPilot sent it, a float; its param_type)."""
        m = self.param_value(name, timeout_s)
        return float(m.param_value), int(m.param_type)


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
