"""Benchmark of sitl_mock: prints its figures (not a test). Each figure is a ratio measured in
this run (simulated seconds per wall second), so that a loaded machine shows as a lower ratio,
not a different machine.

- in-process: :class:`MockEndpoint` stepping its 400 Hz physics with everything a step does
  (PX4's rate loop and allocator, the autopilot's own loops on the estimate, the estimator, the
  streams encoded and framed), with the default (PX4 SIH-like) config and ``MockConfig.ideal()``,
  hovering after a take-off (target ≥ 50×); the bare :class:`Autopilot` for scale;
- over UDP in lockstep with the bridge answering every attitude sample (``MockConfig(lockstep=
  True)``, ``FlyConfig(lockstep=True)``, as the e2e tests fly), while engaged (target ≥ 10×):
  with the mock as a thread of this process (the e2e tests' way: mock and bridge share one
  GIL, and every call that releases it, a socket call or a numpy ``dot``, may hand the
  interpreter to the other thread for up to ``sys.getswitchinterval()``), and with the mock in
  its own process (the demo's way), measured from the bridge's flight log (autopilot seconds
  per wall second over the flight's rows).
"""

from __future__ import annotations

import threading
import time
from pathlib import Path
from tempfile import TemporaryDirectory

from sitl_mock.autopilot import Autopilot
from sitl_mock.endpoint import MockConfig, MockEndpoint
from sitl_mock.mock import SitlMock
from sitl_mock.vehicle import VehicleParams
from vt_offboard.bridge import Bridge
from vt_offboard.config import FlightSettings, FlyCommand, LawSettings, LinkSettings


def autopilot_only(sim_s: float = 10.0) -> float:
    """The bare autopilot (modes, rate loop, RK4), × real time."""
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


def in_process(config: MockConfig, sim_s: float = 10.0) -> float:
    """:meth:`MockEndpoint._step` with its streams (no peer: encoded and framed, not sent), in
    take-off and hover, × real time."""
    ep = MockEndpoint(config)
    try:
        ep.clock.start(time.monotonic())
        for _ in range(int(1.2 * ep.grid.hz)):
            ep._step(ep.grid.dt)
        ep.ap.arm(True)
        ep.ap.takeoff(3.0)
        step, dt, n = ep._step, ep.grid.dt, int(sim_s * ep.grid.hz)
        t0 = time.perf_counter()
        for _ in range(n):
            step(dt)
        return sim_s / (time.perf_counter() - t0)
    finally:
        ep.link.close()


def lockstep_with_bridge(duration_s: float = 10.0) -> tuple[float, int]:
    """A bridge flight in lockstep (the e2e tests' ``fly``): simulated seconds per wall second
    while lockstep is engaged, and the lockstep misses."""
    cfg = MockConfig.ideal(
        bind=("127.0.0.1", 0), target=None, speedup=4.0, lockstep=True, initial_yaw_deg=30.0
    )
    samples: list[tuple[float, float]] = []
    done = threading.Event()
    with SitlMock(cfg) as mock, TemporaryDirectory() as tmp:
        ep = mock.endpoint

        def watch() -> None:
            while not done.wait(0.05):
                if ep._ls.engaged:
                    samples.append((time.monotonic(), ep.clock.sim_s))

        watcher = threading.Thread(target=watch, daemon=True)
        watcher.start()
        host, port = mock.address
        cmd = FlyCommand(
            link=LinkSettings(connect=f"udpout:{host}:{port}"),
            flight=FlightSettings(arm=True, log_dir=tmp, duration=duration_s, lockstep=True),
            law=LawSettings(preset="paper", gravity=9.80665),
        )
        Bridge(cmd.fly_config(), cmd.law.build(), cmd.trajectory.build()).run()
        done.set()
        watcher.join()
        misses = mock.endpoint.counters["lockstep_misses"]
    if len(samples) < 2:
        return float("nan"), misses
    (w0, s0), (w1, s1) = samples[0], samples[-1]
    return (s1 - s0) / (w1 - w0), misses


def lockstep_mock_process(duration_s: float = 10.0) -> float:
    """A bridge flight in lockstep against ``sitl-mock`` in its own process (as the demo runs
    it): autopilot seconds per wall second over the rows of the bridge's flight log."""
    from sitl_mock.process import MockProcess
    from vt_offboard.flightlog import read_flight_log

    mock = MockProcess(["--ideal", "--lockstep", "--speedup", "4", "--yaw-deg", "30"])
    mock.start()
    tmp = TemporaryDirectory()
    try:
        host, port = mock.address
        cmd = FlyCommand(
            link=LinkSettings(connect=f"udpout:{host}:{port}"),
            flight=FlightSettings(arm=True, log_dir=tmp.name, duration=duration_s, lockstep=True),
            law=LawSettings(preset="paper", gravity=9.80665),
        )
        rep = Bridge(cmd.fly_config(), cmd.law.build(), cmd.trajectory.build()).run()
        log = read_flight_log(Path(rep.log_path))
        t, wall = log.columns["t_s"], log.columns["wall_s"]
        return float((t[-1] - t[0]) / (wall[-1] - wall[0]))
    finally:
        mock.stop()
        tmp.cleanup()


def main() -> None:
    f_ap = autopilot_only()
    f_default = in_process(MockConfig(bind=("127.0.0.1", 0), target=None))
    f_ideal = in_process(MockConfig.ideal(bind=("127.0.0.1", 0), target=None))
    print(f"in-process, bare Autopilot.step (400 Hz):          {f_ap:6.1f}× real time")
    print(f"in-process, MockEndpoint._step, default config:    {f_default:6.1f}× (target ≥ 50×)")
    print(f"in-process, MockEndpoint._step, MockConfig.ideal(): {f_ideal:6.1f}× (target ≥ 50×)")
    f_ls, misses = lockstep_with_bridge()
    print(
        f"UDP, lockstep, the bridge answering every sample:  {f_ls:6.1f}× real time while "
        f"engaged (target ≥ 10×; {misses} misses), the mock a thread of this process"
    )
    f_proc = lockstep_mock_process()
    print(
        f"UDP, lockstep, the mock in its own process:        {f_proc:6.1f}× real time over "
        "the flight (target ≥ 10×; from the bridge's log)"
    )


if __name__ == "__main__":
    main()
