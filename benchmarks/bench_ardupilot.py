"""Benchmark against the real ArduCopter 4.7-dev SITL: our law vs ArduCopter's own controller.

Prints its figures (not a test; nothing in it can fail on a number). Each route (hover, the
paper's) is flown ``--repeats`` times by each controller, every flight on a fresh ArduCopter
boot (parameters wiped to copter.parm's), interleaved: repeat 1 of every route (ours and
ArduCopter's side by side, on two instances at once), then repeat 2, and so on.

- ``ours``: ``vt-offboard fly --autopilot ardupilot --fix-guid-options`` (the ``flight`` preset;
  SET_ATTITUDE_TARGET with GUID_OPTIONS 8), as the tests fly it
  (:func:`tests.ardupilot.flights.fly`);
- ``ArduCopter``: its own position controller in GUIDED, SET_POSITION_TARGET_LOCAL_NED with the
  position, velocity and acceleration of the same reference, all defaults
  (:func:`tests.ardupilot.flights.fly_ardupilot_cascade`: its NAV_TAKEOFF replaces the
  transfer; ``--ardupilot-drag-ff K`` adds K·v_ref to the acceleration, default 0: this
  simulator's drag is not SIH's, and ArduCopter's defaults are its best known tuning).

Figures from ArduCopter's dataflash log only (:func:`tests.ardupilot.flights.route_figures`),
over the route's window (the PX4 benchmark's: hover 10–20 s, the paper's 15–25 s of route
clock): RMS error against EKF3's estimate (XKF1 core 0) and against the simulator's truth, the
vehicle's (SIM2, in EKF3's origin frame by the offset at rest after arming); the estimator's own
error (XKF1 vs SIM2, RMS over the window); the largest true tilt (SIM) from arming to the
window's end. Per route and controller: median and min–max. A failed flight is a row saying so
and why, never flown again (``--keep DIR`` keeps its logs). Each of ours' rows also notes its
hover-thrust estimate and, from our flight log, the share of late samples
(:func:`late_samples_pct`): how often this run's telemetry came late of the bridge's clock.

    .venv/bin/python benchmarks/bench_ardupilot.py [--speed 4] [--repeats 5] [--instance 6]
        [--routes hover,paper] [--keep DIR]

ArduCopter instances ``--instance`` and the next (6 and 7 by default: 3–5 are the tests').
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from _cli import parser  # noqa: E402  benchmarks/_cli.py: run as a script, its folder is on the path

from benchmarks.compare import HEADER, Result, failure_text, flight_row, print_summary  # noqa: E402
from tests.ardupilot.flights import (  # noqa: E402
    EXIT_OK,
    SPEED,
    Flown,
    armed_at,
    fly,
    fly_ardupilot_cascade,
    max_tilt_deg,
    route_figures,
)
from tests.ardupilot.records import read_dataflashes  # noqa: E402
from tests.ardupilot.sitl import ardupilot_missing_reason, start_arducopter  # noqa: E402
from tests.px4.flights import Route, routes  # noqa: E402

#: this process and all it starts (ArduCopter, our bridge) at nice −10 where permitted
NICE = -10
LABELS = {"ours": "ours", "ArduCopter": "ArduCopter's own"}


def late_samples_pct(columns: dict[str, Any]) -> float:
    """The share (%) of our cycles on the route (``t_traj_s`` ≥ 0, our flight log) computed
    for an earlier instant than the cycle before: a sample that arrived after the bridge's timer
    cycle had already passed its instant (telemetry late of the clock model). At ``-s 4`` it
    was 1–13 % of the cycles; before the law's filters kept their clock from running back (issue
    23), the flights with the most flew the paper route at ~7 cm instead of ~3 cm."""
    t = np.asarray(columns["t_s"], dtype=float)
    on_route = np.asarray(columns["t_traj_s"], dtype=float)[1:] >= 0.0
    back = np.diff(t)[on_route] < 0.0
    return 100.0 * float(back.mean()) if back.size else float("nan")


def _fly(
    who: str, route: Route, workdir: Path, instance: int, speed: float, repeat: int, drag_ff: float
) -> Result:
    """One flight on a fresh ArduCopter, measured from its dataflash log; any failure is the
    result (no re-fly)."""
    wd = workdir / f"{route.name}-{repeat}-{who}"
    wd.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    note = ""
    try:
        with start_arducopter(wd / "sitl", instance, speed) as sitl:
            flight: Flown
            if who == "ours":
                args = ("--fix-guid-options", *route.args, "--duration", f"{route.duration_s:g}")
                f = fly(sitl, route.name, args, wd / "log", route_s=route.duration_s + 10.0)
                r = f.report
                if f.returncode != EXIT_OK or f.problem:
                    raise RuntimeError(
                        f"fly exit {f.returncode}, outcome {r.get('outcome')!r} "
                        f"({r.get('reason', '')}) {f.problem}\n{f.output[-1500:]}"
                    )
                note = (
                    f"hover thrust {float(r.get('hover_thrust', float('nan'))):.4f}, "
                    f"late samples {late_samples_pct(f.log.columns):.1f} %"
                )
                flight = f
            else:
                flight = fly_ardupilot_cascade(
                    sitl,
                    route.name,
                    route.trajectory_settings(),
                    route.duration_s,
                    drag_ff_per_s=drag_ff,
                )
            sitl.stop()
            df = read_dataflashes(sitl.dataflash_logs())
        t_arm = armed_at(df, flight)
        fig = route_figures(flight, df, t_arm, route.window_s)
        if fig.samples == 0:
            raise RuntimeError("the dataflash log has no XKF1 in the route's window")
        figs = {
            "rms_estimate_m": fig.rms_estimate_m,
            "rms_truth_m": fig.rms_truth_m,
            "max_tilt_deg": max_tilt_deg(df, t_arm, fig.window_s[1]),
            "estimate_vs_truth_m": fig.rms_estimate_vs_truth_m,
        }
    except Exception as exc:  # every failure, the machine's or the law's, is a row of the table
        return Result(route.name, who, repeat, None, failure_text(exc), time.monotonic() - t0, wd)
    return Result(route.name, who, repeat, figs, "", time.monotonic() - t0, wd, note)


def main() -> int:
    """Fly every route ``--repeats`` times with each controller, interleaved; print the tables."""
    ap = parser(__doc__)
    ap.add_argument("--speed", type=float, default=SPEED, help="ArduCopter's -s (default 4)")
    ap.add_argument("--repeats", type=int, default=5, help="flights per controller and route")
    ap.add_argument("--routes", default="hover,paper")
    ap.add_argument("--instance", type=int, default=6, help="ArduCopter's -I: this and the next")
    ap.add_argument(
        "--ardupilot-drag-ff",
        type=float,
        default=0.0,
        metavar="K",
        help="add K (1/s) times v_ref to ArduCopter's acceleration target (default 0)",
    )
    ap.add_argument(
        "--jobs", type=int, default=2, choices=(1, 2), help="flights at once (2: ours and its own)"
    )
    ap.add_argument("--keep", metavar="DIR", help="keep the working directories and logs here")
    args = ap.parse_args()
    if args.repeats < 1:
        ap.error("--repeats must be at least 1")
    names = args.routes.split(",")
    unknown = [n for n in names if n not in ("hover", "paper")]
    if unknown:
        ap.error(f"unknown routes {unknown}: choose from hover, paper")
    reason = ardupilot_missing_reason()
    if reason:
        print(f"bench_ardupilot: skipped: {reason}")
        return 0
    try:
        os.nice(NICE)
    except PermissionError:
        print(f"(nice {NICE} not permitted: at the default priority)")
    results: list[Result] = []
    t_start = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="bench-ardupilot-") as tmp:
        workdir = Path(args.keep or tmp)
        table = routes(workdir)
        print(
            f"ArduCopter 4.7-dev SITL at -s {args.speed:g}, a fresh boot per flight, "
            f"{args.repeats} repeats, interleaved; ArduCopter's own controller: p, v, a"
            + (f" + {args.ardupilot_drag_ff:g} 1/s x v_ref" if args.ardupilot_drag_ff else "")
        )
        print(HEADER, flush=True)
        for rep in range(1, args.repeats + 1):
            # alternate the instances, so neither controller always has the same one
            first, second = args.instance, args.instance + 1
            inst = {"ours": first, "ArduCopter": second}
            if rep % 2 == 0:
                inst = {"ours": second, "ArduCopter": first}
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
                            args.ardupilot_drag_ff,
                        )
                        for who in LABELS
                    ]
                    for job in jobs:
                        r = job.result()
                        results.append(r)
                        print(flight_row(r), flush=True)
        print_summary(results, names, LABELS, time.monotonic() - t_start)
    return 0


if __name__ == "__main__":
    sys.exit(main())
