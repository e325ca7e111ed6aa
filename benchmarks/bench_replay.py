"""Benchmark of replay: prints its figures (not a test).

A synthetic 10-minute flight at 250 Hz (150 000 samples) in our flight-log format, replayed
through the law (read, evaluate vectorised, metrics; target < 5 s), then the same without plots
from a MAVLink .tlog of the demo's size for the pymavlink parse rate.
"""

from __future__ import annotations

import time
from pathlib import Path
from tempfile import TemporaryDirectory

import numpy as np
from _cli import parser  # benchmarks/_cli.py: run as a script, its folder is on the path

from vt_offboard.control import paper_controller
from vt_offboard.flightlog import write_flight_log
from vt_offboard.replay.report import analyse
from vt_offboard.simulate import flight_log_columns, simulate
from vt_offboard.trajectory import paper_trajectory


def main() -> None:
    ctrl, traj = paper_controller(), paper_trajectory()
    run = simulate(ctrl, traj, 600.0, dt_s=0.004, output_dt_s=0.004)  # 250 Hz for 10 minutes
    cols = flight_log_columns(run)
    with TemporaryDirectory() as tmp:
        path = write_flight_log(Path(tmp) / "ten_minutes.npz", cols, {"source": "simulate"})
        t0 = time.perf_counter()
        _, rep, met = analyse(path, ctrl)
        wall = time.perf_counter() - t0
    n = len(rep.t_s)
    print(
        f"replay of a 10-minute log at 250 Hz ({n:,} samples): {wall:.3f} s (target < 5 s), "
        f"{n / wall:,.0f} samples/s"
    )
    print(
        f"  max |T^cl(replay) − T(run)| = {np.max(np.abs(rep.law.thrust - run.T)):.2e}, "
        f"V_x increases: {met['V_increases']['count']}"
    )


if __name__ == "__main__":
    parser(__doc__).parse_args()
    main()
