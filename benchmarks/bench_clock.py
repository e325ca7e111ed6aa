"""Benchmark of time under load: prints figures (not a test; nothing here can fail).

The mock runs in its own process (``sitl_mock.process.MockProcess``), the bridge in this one,
as in ``vt-offboard demo``. Each row is one flight of the paper route, quiet or with a CPU hog per
core at normal priority, free-running (2× real time) or in lockstep, with or without
``--realtime`` for the bridge and the mock (SCHED_FIFO, else nice; only where permitted).
Figures: the mock's achieved real-time factor and how often it fell behind, the bridge's own
receive-to-send latency p50 / p99, the round trip the lockstep mock saw, fallback cycles and
the tracking RMS. Quiet and loaded rows of one mode are measured in the same run.

    python benchmarks/bench_clock.py [--duration 10]
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import time
from collections.abc import Iterator
from tempfile import TemporaryDirectory

from _cli import parser

from sitl_mock.process import MockProcess
from vt_offboard.bridge import Bridge
from vt_offboard.config import FlightSettings, FlyCommand, LawSettings, LinkSettings
from vt_offboard.realtime import raise_priority

HOG = "import time\nend = time.monotonic() + 600\nwhile time.monotonic() < end:\n    pass\n"


@contextlib.contextmanager
def cpu_hog(on: bool) -> Iterator[None]:
    """A busy process per core while the block runs (none when ``on`` is false)."""
    n = (os.cpu_count() or 2) if on else 0
    procs = [subprocess.Popen([sys.executable, "-c", HOG]) for _ in range(n)]
    try:
        yield
    finally:
        for p in procs:
            p.kill()
            p.wait()


def fly_once(duration_s: float, lockstep: bool) -> dict[str, float]:
    """One flight against a mock in its own process; the figures of both sides."""
    args = ["--ideal", "--speedup", "2"] + (["--lockstep"] if lockstep else [])
    mock = MockProcess(args)  # started after the caller's priority change: it inherits it
    mock.start()
    try:
        host, port = mock.address
        with TemporaryDirectory() as tmp:
            cmd = FlyCommand(
                link=LinkSettings(connect=f"udpout:{host}:{port}"),
                flight=FlightSettings(
                    arm=True, duration=duration_s, log_dir=tmp, lockstep=lockstep
                ),
                law=LawSettings(preset="paper", gravity=9.80665),
            )
            rep = Bridge(cmd.fly_config(), cmd.law.build(), cmd.trajectory.build()).run()
    finally:
        mock.stop()
    st = mock.stats
    return {
        "rtf": st.get("real_time_factor", float("nan")),
        "behind": st.get("behind_events", float("nan")),
        "p50": rep.latency_p50_ms,
        "p99": rep.latency_p99_ms,
        "rt_p99": st.get("answer_latency_p99_ms", float("nan")),
        "fallback": float(rep.fallback_cycles),
        "rms_cm": rep.rms_error_m * 100,
    }


def main() -> None:
    ap = parser(__doc__)
    ap.add_argument("--duration", type=float, default=10.0, help="time on the route (s)")
    a = ap.parse_args()
    raised, what = raise_priority()  # probe whether SCHED_FIFO is permitted here
    can_rt = raised and what.startswith("SCHED_FIFO")
    if can_rt:  # back to normal priority for the baseline rows
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    print(f"realtime here: {'permitted' if can_rt else 'not permitted'} ({what})")
    print(
        f"{'mode':<10} {'load':<7} {'realtime':<9} {'mock x':>7} {'behind':>7} "
        f"{'p50 ms':>7} {'p99 ms':>7} {'rtt99':>7} {'fallbk':>7} {'RMS cm':>7}"
    )
    rows = [
        (lock, load, rt)
        for lock in (False, True)
        for load in (False, True)
        for rt in ((False, True) if can_rt and load else (False,))
    ]
    for lock, load, rt in rows:
        with cpu_hog(load):
            time.sleep(0.5)
            if rt:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
            try:
                f = fly_once(a.duration, lock)
            finally:
                if rt:
                    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        print(
            f"{'lockstep' if lock else 'free 2x':<10} {'loaded' if load else 'quiet':<7} "
            f"{'yes' if rt else 'no':<9} {f['rtf']:>7.2f} {f['behind']:>7.0f} {f['p50']:>7.2f} "
            f"{f['p99']:>7.2f} {f['rt_p99']:>7.2f} {f['fallback']:>7.0f} {f['rms_cm']:>7.2f}",
            flush=True,
        )


if __name__ == "__main__":
    main()
