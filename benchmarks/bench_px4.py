"""Benchmark against the real PX4 v1.16 SIH: our law vs PX4's own position controller.

Prints its figures (not a test; nothing in it can fail on a number). For each route it starts two
fresh PX4 SIH instances at once and flies the route on both in the same run:

- ``ours``: ``vt-offboard fly`` (the paper's law, ``flight`` preset; SET_ATTITUDE_TARGET with
  normalised thrust and body rates), through its Bridge in a subprocess;
- ``PX4``: PX4's own cascade, SET_POSITION_TARGET_LOCAL_NED with the position, velocity and
  acceleration of the same reference (same anchor, transfer and ramp), yaw held.

Figures from PX4's ULog only: RMS position error against PX4's estimate
(``vehicle_local_position``) and against the simulator's truth
(``vehicle_local_position_groundtruth``, aligned by the mean offset at rest before arming), over
the route's window (hover: 10–20 s of hold time; the paper's route: 15–25 s), the largest true
tilt from arming to the window's end, and ours' hover-thrust estimate.

    .venv/bin/python benchmarks/bench_px4.py [--speed 2] [--routes hover,paper,waypoints,lissajous]

PX4 instances 0–5 (two at a time, or one with ``--jobs 1``); each in its own working directory,
stopped by its pid.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from tests.px4.flights import (  # noqa: E402
    Figures,
    Flight,
    Route,
    fly_ours,
    fly_px4_cascade,
    routes,
    ulog_figures,
)
from tests.px4.sitl import px4_missing_reason, realtime_prefix, start_px4  # noqa: E402

PHYSICAL_HOVER = 1.0 * 9.80665 / (4 * 5.0)  # SIH_MASS g / (4 SIH_T_MAX)
#: PX4, our bridge and the PX4 cascade's client (this process) at nice −10 where permitted: both
#: laws get the same treatment, and other jobs on a shared machine do not stall them
NICE = -10


#: the machine failed the flight, not the law (the test's rule: tests/px4/test_px4_flights.py)
MACHINE_FAULTS = ("the control loop stalled", "link lost", "PX4 left the flight")


def _fly(who: str, route: Route, workdir: Path, instance: int, speed: float) -> Flight:
    """One flight on a fresh PX4; once more only after a machine fault (said on stdout)."""
    for attempt in (1, 2):
        wd = workdir / f"{route.name}-{who}-{attempt}"
        wd.mkdir(parents=True, exist_ok=True)
        px4 = start_px4(wd, instance=instance, speed=speed, tries=3, nice=NICE)
        try:
            if who == "ours":
                return fly_ours(px4, route, wd, nice=NICE)
            return fly_px4_cascade(px4, route)
        except RuntimeError as exc:
            if attempt == 2 or not any(m in str(exc) for m in MACHINE_FAULTS):
                raise
            last = str(exc).splitlines()[-1]
            print(f"  ({route.name}, {who}: machine fault, flown again: {last})")
        finally:
            px4.stop()
    raise AssertionError("unreachable")


def _row(route: str, who: str, f: Figures | str, hover: str = "") -> str:
    if isinstance(f, str):
        return f"{route:<10} {who:<5} {f}"
    return (
        f"{route:<10} {who:<5} {f.rms_estimate_m * 100:9.1f} {f.rms_truth_m * 100:9.1f} "
        f"{f.max_tilt_deg:8.1f} {f.estimate_vs_truth_m * 100:10.1f} {hover}"
    )


def main() -> int:
    """Fly every route twice (ours, PX4's) and print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speed", type=float, default=2.0, help="PX4_SIM_SPEED_FACTOR")
    ap.add_argument("--routes", default="hover,paper,waypoints,lissajous")
    ap.add_argument(
        "--jobs", type=int, default=2, choices=(1, 2), help="flights at once (2: ours and PX4's)"
    )
    ap.add_argument("--keep", metavar="DIR", help="keep the PX4 working directories and ULogs here")
    args = ap.parse_args()
    reason = px4_missing_reason()
    if reason:
        print(f"bench_px4: skipped: {reason}")
        return 0
    if realtime_prefix(NICE):
        os.nice(NICE)
    with tempfile.TemporaryDirectory(prefix="bench-px4-") as tmp:
        workdir = Path(args.keep or tmp)
        table = routes(workdir)
        print(f"PX4 v1.16 SIH at {args.speed:g}x, fresh instances; RMS over each route's window")
        print(
            f"{'route':<10} {'law':<5} {'est (cm)':>9} {'truth(cm)':>9} {'tilt(°)':>8} "
            f"{'est-truth':>10} hover thrust"
        )
        for name in args.routes.split(","):
            route = table[name]
            t0 = time.monotonic()
            with ThreadPoolExecutor(max_workers=args.jobs) as pool:
                jobs = {
                    who: pool.submit(_fly, who, route, workdir, inst, args.speed)
                    for who, inst in (("ours", 0), ("PX4", 3))
                }
                figs: dict[str, tuple[Figures | str, str]] = {}
                for who, job in jobs.items():
                    try:
                        flight = job.result()
                        hover = ""
                        if who == "ours":
                            h = float(flight.report.get("hover_thrust", float("nan")))
                            hover = f"{h:.4f} ({(h / PHYSICAL_HOVER - 1) * 100:+.1f} %)"
                        figs[who] = (ulog_figures(flight), hover)
                    except (RuntimeError, OSError, ValueError) as exc:
                        lines = [x for x in str(exc).splitlines() if x.strip()]
                        figs[who] = (f"failed: {lines[0]} ... {lines[-1]}", "")
            for who in ("ours", "PX4"):
                print(_row(name, who, *figs[who]), flush=True)
            ours, px4 = figs["ours"][0], figs["PX4"][0]
            if isinstance(ours, Figures) and isinstance(px4, Figures):
                r_est = px4.rms_estimate_m / ours.rms_estimate_m
                r_tru = px4.rms_truth_m / ours.rms_truth_m
                print(
                    f"{'':<10} ratio PX4/ours: estimate {r_est:.1f}x, truth {r_tru:.1f}x "
                    f"({time.monotonic() - t0:.0f} s wall)",
                    flush=True,
                )
        print(f"physical hover thrust of SIH: {PHYSICAL_HOVER:.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
