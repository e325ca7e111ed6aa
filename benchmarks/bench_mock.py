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
  per wall second over the flight's rows);
- the mock's share of the lockstep cycle, measured in the same flights: its turnaround per
  sample (wall time from the answer it takes to the next sample it sends: parse the setpoint,
  the physics steps in between, their telemetry; :meth:`MockEndpoint.stats`), and in its own
  process its CPU milliseconds per simulated second (``/proc``).

The mock's kernels (:mod:`sitl_mock._jit`) run compiled when numba is installed (the ``fast``
extra) and ``VT_PURE=1`` is not set: the first line says which path runs and how long loading the
kernels took (compiling them on the very first run, reading numba's on-disk cache after); every
figure is timed after a warm-up. The pure path's in-process figures are measured too, in a
``VT_PURE=1`` subprocess.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import threading
import time
from pathlib import Path
from tempfile import TemporaryDirectory

from _cli import parser  # benchmarks/_cli.py: run as a script, its folder is on the path

from sitl_mock import _jit
from sitl_mock.autopilot import Autopilot
from sitl_mock.endpoint import MockConfig, MockEndpoint
from sitl_mock.mock import SitlMock
from sitl_mock.vehicle import VehicleParams
from vt_offboard.bridge import Bridge
from vt_offboard.config import FlightSettings, FlyCommand, LawSettings, LinkSettings


def autopilot_only(sim_s: float = 10.0) -> tuple[float, float]:
    """The bare autopilot (modes, rate loop, RK4): × real time, and simulated seconds per CPU
    second of this process (the same figure without the other processes' load)."""
    ap = Autopilot(VehicleParams())
    dt = 1 / 400
    for _ in range(int(1.2 / dt)):
        ap.step(dt)
    ap.arm(True)
    ap.takeoff(3.0)
    for _ in range(int(0.25 / dt)):  # warm-up: every kernel called (loaded) before the timing
        ap.step(dt)
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(int(sim_s / dt)):
        ap.step(dt)
    return sim_s / (time.perf_counter() - t0), sim_s / (time.process_time() - c0)


def in_process(config: MockConfig, sim_s: float = 10.0) -> tuple[float, float, float]:
    """:meth:`MockEndpoint._step` with its streams (no peer: encoded and framed, not sent), in
    take-off and hover (timed from 0.25 s after the take-off command): × real time over the
    whole run, simulated seconds per CPU second, and × real time over its fastest simulated
    second (the machine's speed with the least interference from the other processes, as
    ``timeit`` takes the best of its repeats)."""
    ep = MockEndpoint(config)
    try:
        ep.clock.start(time.monotonic())
        for _ in range(int(1.2 * ep.grid.hz)):
            ep._step(ep.grid.dt)
        ep.ap.arm(True)
        ep.ap.takeoff(3.0)
        step, dt, n = ep._step, ep.grid.dt, int(sim_s * ep.grid.hz)
        for _ in range(int(0.25 * ep.grid.hz)):  # warm-up: every kernel called before timing
            step(dt)
        per_s = ep.grid.hz
        best = 0.0
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(n // per_s):
            t1 = time.perf_counter()
            for _ in range(per_s):
                step(dt)
            best = max(best, 1.0 / (time.perf_counter() - t1))
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        return sim_s / wall, sim_s / cpu, best
    finally:
        ep.link.close()


def lockstep_with_bridge(duration_s: float = 10.0) -> tuple[float, float, int, dict[str, float]]:
    """A bridge flight in lockstep (the e2e tests' ``fly``): simulated seconds per wall second
    and per CPU second of this process (mock and bridge) while lockstep is engaged, the
    lockstep misses and the mock's :meth:`MockEndpoint.stats` (the bridge's answer latency and
    the mock's turnaround, answer to next sample: its critical path)."""
    cfg = MockConfig.ideal(
        bind=("127.0.0.1", 0), target=None, speedup=4.0, lockstep=True, initial_yaw_deg=30.0
    )
    samples: list[tuple[float, float, float]] = []
    done = threading.Event()
    with SitlMock(cfg) as mock, TemporaryDirectory() as tmp:
        ep = mock.endpoint

        def watch() -> None:
            while not done.wait(0.05):
                if ep._ls.engaged:
                    samples.append((time.monotonic(), time.process_time(), ep.clock.sim_s))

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
        stats = mock.endpoint.stats()
    if len(samples) < 2:
        return float("nan"), float("nan"), misses, stats
    (w0, c0, s0), (w1, c1, s1) = samples[0], samples[-1]
    return (s1 - s0) / (w1 - w0), (s1 - s0) / (c1 - c0), misses, stats


def _cpu_s(pid: int) -> float:
    """CPU seconds (user + system) process ``pid`` has used (Linux ``/proc``)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def lockstep_mock_process(duration_s: float = 10.0) -> tuple[float, float, float, float]:
    """A bridge flight in lockstep against ``sitl-mock`` in its own process (as the demo runs
    it): autopilot seconds per wall second over the rows of the bridge's flight log; the mock
    process's CPU milliseconds per simulated second of the flight (its CPU over the whole
    bridge run, the free-running prologue included, over the flight's simulated span: its share
    of the cycle, whatever the bridge takes); and the mock's turnaround p50 and p99 (ms, answer
    in to next sample out: its critical path, without a GIL shared with the bridge)."""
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
        assert mock.proc is not None
        cpu0 = _cpu_s(mock.proc.pid)
        rep = Bridge(cmd.fly_config(), cmd.law.build(), cmd.trajectory.build()).run()
        cpu1 = _cpu_s(mock.proc.pid)
        log = read_flight_log(Path(rep.log_path))
        t, wall = log.columns["t_s"], log.columns["wall_s"]
        sim_s = float(t[-1] - t[0])
        factor, cpu_ms = sim_s / float(wall[-1] - wall[0]), (cpu1 - cpu0) * 1e3 / sim_s
    finally:
        mock.stop()
        tmp.cleanup()
    st = mock.stats  # absent before the mock recorded its turnaround: NaN
    return (
        factor,
        cpu_ms,
        st.get("turnaround_p50_ms", math.nan),
        st.get("turnaround_p99_ms", math.nan),
    )


def _python(code: str, pure: bool) -> str:
    """The last line ``code`` prints, run in a fresh interpreter (``VT_PURE=1`` if ``pure``)."""
    root = Path(__file__).resolve().parents[1]
    env = {**os.environ, "PYTHONPATH": str(root)}
    env.pop("VT_PURE", None)
    if pure:
        env["VT_PURE"] = "1"
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, cwd=root, capture_output=True, text=True,
        check=True, timeout=600,
    )  # fmt: skip
    return out.stdout.strip().splitlines()[-1]


def kernels_load_s() -> float:
    """In a fresh interpreter: importing the mock plus the first call of every kernel (one step
    of the default mock, armed: physics, rate loop, position cascade, estimator)."""
    code = (
        "import time; t = time.perf_counter(); "
        "from sitl_mock.endpoint import MockConfig, MockEndpoint; "
        "ep = MockEndpoint(MockConfig(bind=('127.0.0.1', 0), target=None)); "
        "ep.ap.arm(True); ep._step(ep.grid.dt); ep.link.close(); "
        "print(time.perf_counter() - t)"
    )
    return float(_python(code, pure=False))


def pure_in_process() -> tuple[tuple[float, ...], ...]:
    """The three in-process figures on the pure path, in a ``VT_PURE=1`` subprocess."""
    code = (
        "import json, sys; sys.path.insert(0, 'benchmarks'); import bench_mock as b; "
        "from sitl_mock.endpoint import MockConfig as C; "
        "print(json.dumps([b.autopilot_only(), "
        "b.in_process(C(bind=('127.0.0.1', 0), target=None)), "
        "b.in_process(C.ideal(bind=('127.0.0.1', 0), target=None))]))"
    )
    a, d, i = json.loads(_python(code, pure=True))
    return tuple(a), tuple(d), tuple(i)


def main() -> None:
    path = "compiled (numba)" if _jit.COMPILED else "pure (numba absent or VT_PURE=1)"
    print(f"kernels: {path}; imports + first call of every kernel {kernels_load_s():.2f} s")
    (w_ap, c_ap) = autopilot_only()
    (w_def, c_def, b_def) = in_process(MockConfig(bind=("127.0.0.1", 0), target=None))
    (w_id, c_id, b_id) = in_process(MockConfig.ideal(bind=("127.0.0.1", 0), target=None))
    print(
        "(× real time over 10 simulated s; in brackets: simulated s per CPU s of the process, "
        "and × real time over the fastest simulated second)"
    )
    print(f"in-process, bare Autopilot.step (400 Hz):          {w_ap:6.1f}× ({c_ap:.1f}×)")
    print(
        f"in-process, MockEndpoint._step, default config:    {w_def:6.1f}× ({c_def:.1f}×, "
        f"best {b_def:.1f}×; target ≥ 50×)"
    )
    print(
        f"in-process, MockEndpoint._step, MockConfig.ideal(): {w_id:6.1f}× ({c_id:.1f}×, "
        f"best {b_id:.1f}×; target ≥ 50×)"
    )
    if _jit.COMPILED:
        (pw_ap, _), (pw_def, _, _), (pw_id, _, _) = pure_in_process()
        print(
            f"  the same on the pure path (VT_PURE=1): {pw_ap:.1f}× bare, {pw_def:.1f}× "
            f"default, {pw_id:.1f}× ideal"
        )
    f_ls, c_ls, misses, st = lockstep_with_bridge()
    print(
        f"UDP, lockstep, the bridge answering every sample:  {f_ls:6.1f}× ({c_ls:.1f}×) while "
        f"engaged (target ≥ 10×; {misses} misses), the mock a thread of this process"
    )
    turn_p50 = st.get("turnaround_p50_ms", math.nan)  # absent before the mock recorded it
    turn_p99 = st.get("turnaround_p99_ms", math.nan)
    print(
        f"  per sample: the mock's turnaround (answer in -> next sample out) p50 {turn_p50:.3f}"
        f" ms / p99 {turn_p99:.3f} ms; the bridge's answer p50 "
        f"{st['answer_latency_p50_ms']:.3f} ms"
    )
    f_proc, cpu_ms, p_p50, p_p99 = lockstep_mock_process()
    print(
        f"UDP, lockstep, the mock in its own process:        {f_proc:6.1f}× real time over "
        "the flight (target ≥ 10×; from the bridge's log)"
    )
    print(
        f"  the mock's CPU {cpu_ms:.1f} ms per simulated s; its turnaround p50 {p_p50:.3f} ms / "
        f"p99 {p_p99:.3f} ms"
    )


if __name__ == "__main__":
    parser(__doc__).parse_args()
    main()
