"""Benchmark of sitl_mock: prints its figures (not a test).

- in-process physics (autopilot + rate loop + RK4 at 400 Hz), × real time (target ≥ 50×),
- with a pymavlink client in the loop over UDP in speedup mode, × real time achieved (target ≥ 10×).
"""

from __future__ import annotations

import time

from pymavlink import mavutil

from sitl_mock.autopilot import Autopilot
from sitl_mock.endpoint import MockConfig
from sitl_mock.mock import SitlMock
from sitl_mock.vehicle import VehicleParams


def in_process(sim_s: float = 20.0) -> float:
    ap = Autopilot(VehicleParams())
    dt = 1 / 400
    for _ in range(int(1.2 / dt)):
        ap.step(dt)
    ap.arm(True)
    ap.takeoff(3.0)
    t0 = time.perf_counter()
    for _ in range(int(sim_s / dt)):
        ap.step(dt)
    return sim_s / (time.perf_counter() - t0)


def with_client(speedup: float, wall_s: float = 4.0) -> float:
    with SitlMock(MockConfig(bind=("127.0.0.1", 0), target=None, speedup=speedup)) as mock:
        host, port = mock.address
        conn = mavutil.mavlink_connection(f"udpout:{host}:{port}", source_system=255)
        conn.mav.heartbeat_send(6, 8, 0, 0, 0)
        conn.wait_heartbeat(timeout=5)
        t0, s0 = time.monotonic(), mock.sim_time_s
        n = 0
        while time.monotonic() - t0 < wall_s:
            msg = conn.recv_match(type="ATTITUDE", blocking=True, timeout=1)
            if msg is not None:  # answer each attitude sample, as the bridge does
                conn.mav.set_attitude_target_send(0, 1, 1, 128, [1, 0, 0, 0], 0, 0, 0, 0.0)
                n += 1
        factor = (mock.sim_time_s - s0) / (time.monotonic() - t0)
        conn.close()
        return factor


def main() -> None:
    f = in_process()
    print(f"in-process physics (400 Hz RK4, rate loop, modes): {f:6.1f}× real time (target ≥ 50×)")
    for speedup in (10.0, 20.0):
        f = with_client(speedup)
        print(
            f"UDP + pymavlink client answering every ATTITUDE, --speedup {speedup:g}: "
            f"{f:6.1f}× real time (target ≥ 10×)"
        )


if __name__ == "__main__":
    main()
