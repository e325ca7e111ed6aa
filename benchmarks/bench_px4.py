"""Benchmark against the real PX4 v1.16 SIH: our law vs PX4's own position controller, repeated.

Prints its figures (not a test; nothing in it can fail on a number). Each route is flown
``--repeats`` times by each controller, every flight on a fresh PX4 SIH instance, interleaved:
repeat 1 of every route (ours and PX4's side by side, on two instances at once), then repeat 2,
and so on, so a change of the machine's load falls on both controllers alike.

- ``ours``: ``vt-offboard fly`` (the ``flight`` preset; SET_ATTITUDE_TARGET with normalised
  thrust and body rates), through its Bridge in a subprocess, with its flight log on, as a user
  flies (``--log`` into the flight's working directory; ``--no-flight-log``: ``--no-log``);
- ``PX4``: PX4's own cascade, SET_POSITION_TARGET_LOCAL_NED with the position, velocity and
  acceleration of the same reference (same anchor, transfer and ramp), yaw held; by default also
  the drag feed-forward (``--px4-drag-ff``): SIH_KDV / SIH_MASS (1 1/s, SIH's drag, which the
  ``flight`` preset also starts from) times the reference velocity, added to the acceleration
  (SIH's drag force is −SIH_KDV·v: :mod:`tests.peers.cascade`). ``--no-px4-drag-ff``: the
  reference's acceleration alone.

Figures from PX4's ULog only (:func:`tests.px4.flights.ulog_figures`): RMS position error
against PX4's estimate (``vehicle_local_position``) and against the simulator's truth, the
vehicle's (``vehicle_local_position_groundtruth``, aligned by the mean offset at rest before
arming), over the route's window; the largest true tilt from arming to the window's end; and the
estimator's own error (estimate vs truth, RMS over the same window), which bounds what any
controller flying on the estimate can reach against the truth. Per route and controller: the
median and the spread (min–max) over the flights that flew. A flight that fails is a row saying
so and why; it is never flown again (its ULog stays in ``--keep DIR``).

What the flight log costs (measured 2026-12-25, SIH at 2x, ours with the log and ours with
``--no-log`` flown in pairs at once on instances 0 and 3, alternated, RMS against the estimate,
median (min–max)): the paper's route 8.5 (5.8–12.8) cm with the log, 7.6 (5.7–11.4) cm without
(22 pairs; with the log 1.05 ± 0.38 cm more, mean ± standard error, higher in 15 of 22: within
the spread of repeats, yet paired it shows); hover 6.9 (5.6–8.2) vs 6.8 (5.6–8.3) cm (8 pairs,
+0.07 ± 0.36 cm). Against the truth no difference shows (EKF2's own error, 13–63 cm, dominates).
No stall: no loop stall, no fallback cycle, no row dropped, the same latency and setpoint gaps
(:mod:`tests.px4.fly_bridge`). These figures include that cost, as a user's flights do.

    .venv/bin/python benchmarks/bench_px4.py [--speed 2] [--repeats 5] [--no-px4-drag-ff]
        [--routes hover,paper,waypoints,lissajous] [--keep DIR] [--no-flight-log]

PX4 instances from 0 and from 3 (two at a time, or one with ``--jobs 1``); each in its own
working directory, stopped by its pid. PX4, our bridge and this process at nice −10 where
permitted.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from _cli import parser  # noqa: E402  benchmarks/_cli.py: run as a script, its folder is on the path

from benchmarks.compare import HEADER, Result, failure_text, flight_row, print_summary  # noqa: E402
from tests.px4.flights import (  # noqa: E402
    Route,
    fly_ours,
    fly_px4_cascade,
    routes,
    ulog_figures,
)
from tests.px4.sitl import px4_missing_reason, realtime_prefix, start_px4  # noqa: E402

G = 9.80665
#: SIH's vehicle as started (its defaults, or the PX4_PARAM_* overrides px4-sih passes on)
SIH_MASS_KG = float(os.environ.get("PX4_PARAM_SIH_MASS", "1.0"))
SIH_KDV = float(os.environ.get("PX4_PARAM_SIH_KDV", "1.0"))  # N per m/s
SIH_T_MAX_N = float(os.environ.get("PX4_PARAM_SIH_T_MAX", "5.0"))
PHYSICAL_HOVER = SIH_MASS_KG * G / (4 * SIH_T_MAX_N)
#: PX4, our bridge and the PX4 cascade's client (this process) at nice −10 where permitted: both
#: laws get the same treatment, and other jobs on a shared machine do not stall them
NICE = -10
LABELS = {"ours": "ours", "PX4": "PX4's own"}


def _fly(
    who: str,
    route: Route,
    workdir: Path,
    instance: int,
    speed: float,
    repeat: int,
    drag_ff: float,
    flight_log: bool,
) -> Result:
    """One flight on a fresh PX4, measured from its ULog; any failure is the result (no re-fly)."""
    wd = workdir / f"{route.name}-{repeat}-{who}"
    wd.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    note = ""
    try:
        px4 = start_px4(wd, instance=instance, speed=speed, tries=3, nice=NICE)
        try:
            if who == "ours":
                flight = fly_ours(px4, route, wd, nice=NICE, flight_log=flight_log)
                h = float(flight.report.get("hover_thrust", float("nan")))
                note = f"hover thrust {h:.4f} ({(h / PHYSICAL_HOVER - 1) * 100:+.1f} %)"
            else:
                flight = fly_px4_cascade(px4, route, drag_ff_per_s=drag_ff)
        finally:
            px4.stop()
        figs = ulog_figures(flight)
        if figs.samples == 0:
            raise RuntimeError("the ULog has no estimate in the route's window")
    except Exception as exc:  # every failure, the machine's or the law's, is a row of the table
        return Result(route.name, who, repeat, None, failure_text(exc), time.monotonic() - t0, wd)
    return Result(route.name, who, repeat, asdict(figs), "", time.monotonic() - t0, wd, note)


def main() -> int:
    """Fly every route ``--repeats`` times with each controller, interleaved; print the tables."""
    ap = parser(__doc__)
    ap.add_argument("--speed", type=float, default=2.0, help="PX4_SIM_SPEED_FACTOR")
    ap.add_argument("--routes", default="hover,paper,waypoints,lissajous")
    ap.add_argument("--repeats", type=int, default=5, help="flights per controller and route")
    ap.add_argument(
        "--px4-drag-ff",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="feed SIH's drag forward to PX4's controller (SIH_KDV/SIH_MASS times v_ref)",
    )
    ap.add_argument(
        "--jobs", type=int, default=2, choices=(1, 2), help="flights at once (2: ours and PX4's)"
    )
    ap.add_argument(
        "--flight-log",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="our bridge writes its flight log, as a user's flight does (into the flight's "
        "working directory); --no-flight-log: --no-log",
    )
    ap.add_argument("--keep", metavar="DIR", help="keep the PX4 working directories and ULogs here")
    args = ap.parse_args()
    if args.repeats < 1:
        ap.error("--repeats must be at least 1")
    table_all = routes(Path(tempfile.gettempdir()) / "bench-px4-routes")
    names = args.routes.split(",")
    unknown = [n for n in names if n not in table_all]
    if unknown:
        ap.error(f"unknown routes {unknown}: choose from {sorted(table_all)}")
    reason = px4_missing_reason()
    if reason:
        print(f"bench_px4: skipped: {reason}")
        return 0
    if realtime_prefix(NICE):
        os.nice(NICE)
    drag_ff = SIH_KDV / SIH_MASS_KG if args.px4_drag_ff else 0.0
    results: list[Result] = []
    t_start = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="bench-px4-") as tmp:
        workdir = Path(args.keep or tmp)
        table = routes(workdir)
        print(
            f"PX4 v1.16 SIH at {args.speed:g}x, a fresh instance per flight, {args.repeats} "
            f"repeats, interleaved; PX4's own controller: p, v, a"
            + (f" + drag feed-forward {drag_ff:g} 1/s x v_ref" if drag_ff else " (no drag ff)")
            + ("; ours with its flight log" if args.flight_log else "; ours with --no-log")
        )
        print(HEADER, flush=True)
        for rep in range(1, args.repeats + 1):
            # alternate the instances, so neither controller always has the same one
            inst = {"ours": 0, "PX4": 3} if rep % 2 else {"ours": 3, "PX4": 0}
            for name in names:
                route = table[name]
                with ThreadPoolExecutor(max_workers=args.jobs) as pool:
                    jobs = [
                        pool.submit(
                            _fly,
                            who,
                            route,
                            workdir,
                            inst[who],
                            args.speed,
                            rep,
                            drag_ff,
                            args.flight_log,
                        )
                        for who in LABELS
                    ]
                    for job in jobs:
                        r = job.result()
                        results.append(r)
                        print(flight_row(r), flush=True)
        print_summary(results, names, LABELS, time.monotonic() - t_start)
        print(f"\nphysical hover thrust of SIH: {PHYSICAL_HOVER:.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
