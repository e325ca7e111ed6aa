"""A flight on a busy machine (not a test): does the loop keep its time with every core busy?

Issue 19, item 7. A free-running flight (as against a real autopilot: the mock's clock runs at
real time, in its own process, and the bridge must keep up) of the paper route at 100 Hz, for
``minutes`` of wall time each, in four runs interleaved: quiet / one CPU hog per core (the load
tests' stressor, normal priority), each with the garbage collector paused while flying (what
``fly`` does, ``realtime.collector_paused``) and with it left on (the baseline, timed in the same
run). Printed per run: the outcome, the loop's latency (a sample's arrival to our setpoint sent:
p50 / p99 / p99.9 / max, ms), the passes that came later than the stale limit, fallbacks.

A fifth run flies busy with ``--realtime``'s SCHED_FIFO (the bridge and the mock it starts):
what a companion computer that runs other work should use. Each run is a process of its own.

Goal: no abort with every core busy, and p99 < 2 ms busy, < 1 ms quiet.

``python benchmarks/bench_busy.py [minutes]`` (default 10; ``1`` for a quick look).
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from tempfile import TemporaryDirectory

import numpy as np
from _cli import parser  # benchmarks/_cli.py: run as a script, its folder is on the path

from sitl_mock.process import MockProcess
from vt_offboard import bridge as bridge_mod
from vt_offboard.bridge import Bridge, FlyConfig
from vt_offboard.config import build_controller
from vt_offboard.realtime import raise_priority
from vt_offboard.trajectory import paper_trajectory

#: a hog at normal priority, whatever its parent raised itself to: one that inherited
#: ``--realtime``'s SCHED_FIFO would be a real-time hog, not the load tests' stressor (the first
#: busy realtime runs had such hogs, which starved the machine)
HOG = (
    "import os, time\n"
    "os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))\n"
    "os.nice(max(0, -os.nice(0)))\n"
    "end = time.monotonic() + {s}\n"
    "while time.monotonic() < end:\n"
    "    pass\n"
)


@contextlib.contextmanager
def hogs(on: bool, seconds: float) -> Iterator[None]:
    """One busy process per core (for at most ``seconds``) at normal priority, or nothing."""
    procs = (
        [
            subprocess.Popen([sys.executable, "-c", HOG.format(s=seconds)])
            for _ in range(os.cpu_count() or 2)
        ]
        if on
        else []
    )
    try:
        yield
    finally:
        for p in procs:
            p.kill()
            p.wait(10)


def fly(minutes: float, busy: bool, gc_paused: bool, realtime: bool = False) -> str:
    """One flight; its figures as one line. ``realtime``: SCHED_FIFO for this process (and the
    mock it starts, which inherits it), as ``fly --realtime`` and ``demo --realtime`` do."""
    if realtime:
        raised, what = raise_priority()
        if not raised:
            return f"--realtime not permitted here: {what}"
    real = bridge_mod.collector_paused
    if not gc_paused:
        bridge_mod.collector_paused = contextlib.nullcontext  # type: ignore[assignment]
    try:
        with (
            hogs(busy, 60 * minutes + 120),
            MockProcess(["--speedup", "1", "--yaw-deg", "30"]) as mock,
            TemporaryDirectory() as tmp,
        ):
            host, port = mock.address
            cfg = FlyConfig(
                connect=f"udpout:{host}:{port}",
                arm=True,
                log_dir=Path(tmp),
                duration_s=60 * minutes,
                rate_hz=100.0,
            )
            b = Bridge(cfg, build_controller(g=9.80665), paper_trajectory())
            try:
                rep = b.run()
                outcome = f"{rep.outcome}"
            except Exception as exc:
                rep, outcome = b.report, f"{type(exc).__name__}: {exc}"
            lat = np.asarray(b.recorder.latencies_s) * 1000
    finally:
        bridge_mod.collector_paused = real
    if not len(lat):
        return f"{outcome}: no cycles"
    p50, p99, p999 = np.percentile(lat, [50, 99, 99.9])
    return (
        f"{outcome:<10} cycles {rep.cycles:6d}  latency p50 {p50:5.2f}  p99 {p99:5.2f}  "
        f"p99.9 {p999:6.2f}  max {lat.max():7.2f} ms  late passes {rep.loop_stalls} "
        f"(max {rep.max_stall_s * 1000:.0f} ms)  fallbacks {rep.fallback_cycles}"
    )


RUNS = (  # (busy, gc paused, realtime)
    (False, True, False),
    (False, False, False),
    (True, True, False),
    (True, False, False),
    (True, True, True),
)


def main() -> None:
    if len(sys.argv) > 2 and sys.argv[1] == "--one":  # one run, in a process of its own
        minutes, busy, gc_paused, rt = float(sys.argv[2]), *(a == "1" for a in sys.argv[3:6])
        print(fly(minutes, busy, gc_paused, rt), flush=True)
        return
    cli = parser(__doc__)
    cli.add_argument("minutes", nargs="?", type=float, default=10.0, help="each run's length (min)")
    minutes = cli.parse_args().minutes
    print(f"{minutes:g} min each, the paper route at 100 Hz, the mock free-running at 1x")
    for busy, gc_paused, rt in RUNS:
        name = (
            f"{'busy' if busy else 'quiet'}, gc {'paused' if gc_paused else 'on'}"
            f"{', realtime' if rt else ''}"
        )
        flags = [str(int(x)) for x in (busy, gc_paused, rt)]
        out = subprocess.run(
            [sys.executable, __file__, "--one", f"{minutes:g}", *flags],
            capture_output=True,
            text=True,
            check=False,
        )
        line = out.stdout.strip().splitlines()[-1] if out.stdout.strip() else out.stderr[-300:]
        print(f"{name:<28} {line}", flush=True)


if __name__ == "__main__":
    main()
