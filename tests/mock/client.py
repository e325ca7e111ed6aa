"""A small pymavlink test client for the mock: records everything it receives."""

from __future__ import annotations

import math
import threading
import time
from typing import Any

from pymavlink import mavutil


class Client:
    """pymavlink over ``udpout`` to the mock; a thread records every message with its arrival."""

    def __init__(self, address: tuple[str, int], sysid: int = 250) -> None:
        # the dialect said, not left to pymavlink's global (another test's dialect="common"
        # would leave ArduPilot's EKF_STATUS_REPORT undecodable here)
        self.conn = mavutil.mavlink_connection(
            f"udpout:{address[0]}:{address[1]}",
            source_system=sysid,
            source_component=190,
            dialect="ardupilotmega",
        )
        self.msgs: list[tuple[float, Any]] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._sp_thread: threading.Thread | None = None
        self._sp_stop = threading.Event()
        self.sp_thrust = 0.5
        self.sp_rates = (0.0, 0.0, 0.0)
        self.conn.mav.heartbeat_send(
            mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0
        )
        self._rx = threading.Thread(target=self._recv, daemon=True)
        self._rx.start()
        self.wait_for("HEARTBEAT", timeout=5)

    def _recv(self) -> None:
        while not self._stop.is_set():
            m = self.conn.recv_match(blocking=True, timeout=0.05)
            if m is not None and m.get_type() != "BAD_DATA":
                with self._lock:
                    self.msgs.append((time.monotonic(), m))

    def close(self) -> None:
        self.stop_setpoints()
        self._stop.set()
        self._rx.join(timeout=2)
        self.conn.close()

    # -- reading ---------------------------------------------------------------------------------
    def of_type(self, kind: str, since: float = 0.0) -> list[Any]:
        with self._lock:
            return [m for t, m in self.msgs if t >= since and m.get_type() == kind]

    def wait_for(
        self, kind: str, cond: Any = None, timeout: float = 5.0, since: float = 0.0
    ) -> Any:
        """The first ``kind`` message (received since ``since``) that meets ``cond``; raises
        TimeoutError after ``timeout`` s of the client's clock. The timeout guards a hang, it
        is not a check of speed: what a test claims about timing it checks in simulated time
        (the messages' stamps, the mock's clock)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for m in self.of_type(kind, since):
                if cond is None or cond(m):
                    return m
            time.sleep(0.01)
        raise TimeoutError(f"no {kind} matching within {timeout} s")

    def texts(self, since: float = 0.0) -> list[str]:
        return [m.text for m in self.of_type("STATUSTEXT", since)]

    def heartbeat(self, since: float = 0.0) -> Any:
        return self.wait_for("HEARTBEAT", lambda m: m.get_srcComponent() == 1, since=since)

    # -- commanding -----------------------------------------------------------------------------
    def command(self, cmd: int, *params: float, target: int = 1, timeout: float = 3.0) -> int:
        p = [*params, *([math.nan] * (7 - len(params)))]  # unused params NaN, as MAVSDK sends them
        t0 = time.monotonic()
        self.conn.mav.command_long_send(target, 1, cmd, 0, *p)
        ack = self.wait_for("COMMAND_ACK", lambda m: m.command == cmd, timeout=timeout, since=t0)
        return int(ack.result)

    def set_mode_px4(self, main: int, sub: int = 0) -> int:
        return self.command(mavutil.mavlink.MAV_CMD_DO_SET_MODE, 1, main, sub)

    def arm(self, arm: bool = True) -> int:
        return self.command(mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1 if arm else 0, 0)

    def setpoint(
        self, thrust: float, rates: tuple[float, float, float] = (0.0, 0.0, 0.0), target: int = 1
    ) -> None:
        self.conn.mav.set_attitude_target_send(0, target, 1, 128, [1, 0, 0, 0], *rates, thrust)

    def start_setpoints(self, rate_hz: float = 50.0) -> None:
        self._sp_stop.clear()

        def loop() -> None:
            while not self._sp_stop.is_set():
                self.setpoint(self.sp_thrust, self.sp_rates)
                time.sleep(1.0 / rate_hz)

        self._sp_thread = threading.Thread(target=loop, daemon=True)
        self._sp_thread.start()

    def stop_setpoints(self) -> None:
        self._sp_stop.set()
        if self._sp_thread:
            self._sp_thread.join(timeout=2)
            self._sp_thread = None
