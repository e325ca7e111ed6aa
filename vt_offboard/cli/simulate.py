"""``vt-offboard simulate``: system (1) under the law in-process (no MAVLink); ``run.csv``,
``run.npz`` (a log ``replay`` reads), ``summary.json`` and the paper's Fig. 2 panels."""

from __future__ import annotations

import argparse
import csv
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from vt_offboard.cli.common import EXIT_OK, _add_talk_options, _output_dir, _settings, _warn_ignored
from vt_offboard.config import MAX_SIMULATE_S, SimulateCommand, add_options, controller_from_kwargs
from vt_offboard.errors import ConfigError
from vt_offboard.simulate import InitialState, SimResult, simulate

RUN_COLUMNS = [
    "t",
    "p_x",
    "p_y",
    "p_z",
    "v_x",
    "v_y",
    "v_z",
    "n_x",
    "n_y",
    "n_z",
    "omega_x",
    "omega_y",
    "omega_z",
    "T",
    "tau_x",
    "tau_y",
    "tau_z",
    "V",
    "W",
    "xi",
]


def add_parser(sub: Any) -> None:
    """``simulate``'s subcommand, its options generated from the settings."""
    sim = sub.add_parser(
        "simulate",
        help="simulate system (1) under the law in-process (no MAVLink)",
        description="Integrate the paper's system (1) under T^cl (19) and τ^cl (31) by RK4; write "
        "run.csv (paper variables, z-up) and the paper's Fig. 2 panels as PNG.",
    )
    add_options(sim, SimulateCommand)
    _add_talk_options(sim)


def _check_simulation(duration_s: float, ctrl: Any, traj: Any) -> None:
    """What a simulation cannot run with, refused before it starts (exit 2): a duration that is
    not finite or too long, and a route that leaves assumption (2)'s box B(g e3, r)
    horizontally (|p̈_d,x|, |p̈_d,y| ≤ r_xy of --g-box) or asks vertically for more than (9)
    leaves (|p̈_d,z| < g − u∞_z: the thrust never has to vanish)."""
    d = duration_s
    if not (math.isfinite(d) and 0 < d <= MAX_SIMULATE_S):
        raise ConfigError(f"--duration must be in (0, {MAX_SIMULATE_S:g}] s, got {d:g}")
    t = np.linspace(0.0, d, max(2, int(d / 0.01) + 1))
    acc = traj.sample(t).acceleration
    r_xy, _ = ctrl.g_box
    room_z = ctrl.g - ctrl.law.u_inf[1]
    if not np.isfinite(acc).all():
        raise ConfigError("the route is not finite along the simulation")
    a_xy, a_z = float(np.abs(acc[:, :2]).max()), float(np.abs(acc[:, 2]).max())
    if a_xy > r_xy * (1 + 1e-9) + 1e-12:
        raise ConfigError(
            f"the route breaks assumption (2): it accelerates at up to {a_xy:.3g} m/s² "
            f"horizontally, beyond r_xy = {r_xy:g} m/s² (--g-box); slow it down (--period, "
            "--radius, --speed)"
        )
    if not a_z < room_z:
        raise ConfigError(
            f"the route accelerates at up to {a_z:.3g} m/s² vertically: assumption (9) leaves "
            f"g − u∞_z = {room_z:.3g} m/s²; slow it down (--period, --speed)"
        )


def write_run_csv(run: SimResult, path: Path) -> None:
    """``run.csv``: one row per sample, the columns of :data:`RUN_COLUMNS` (paper frame, SI)."""
    data = np.column_stack(
        [run.t, run.p, run.v, run.n, run.omega, run.T, run.tau, run.V, run.W, run.xi]
    )
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(RUN_COLUMNS)
        w.writerows([repr(float(x)) for x in row] for row in data)


def _cmd_simulate(args: argparse.Namespace) -> int:
    cmd = _settings(args, SimulateCommand)
    run_s = cmd.run
    law = cmd.law.controller_kwargs()
    ctrl = controller_from_kwargs(law)
    tsettings = cmd.trajectory.trajectory_kwargs()
    traj = cmd.trajectory.build()
    _check_simulation(run_s.duration, ctrl, traj)
    _warn_ignored(cmd.trajectory, run_s.scenario)
    tilt, az = (math.radians(x) for x in run_s.initial_tilt)
    n0 = (math.sin(tilt) * math.cos(az), math.sin(tilt) * math.sin(az), math.cos(tilt))
    init = InitialState(
        position=run_s.initial_position,
        velocity=run_s.initial_velocity,
        n=n0,
        omega=run_s.initial_omega,
    )
    out = _output_dir(run_s.out)
    t0 = time.perf_counter()
    run = simulate(
        ctrl, traj, run_s.duration, dt_s=run_s.dt, output_dt_s=run_s.output_dt, initial=init
    )
    wall = time.perf_counter() - t0
    write_run_csv(run, out / "run.csv")
    write_sim_log(run, out / "run.npz", {"controller": law, "trajectory": tsettings})
    err = np.linalg.norm(run.p, axis=1)
    last = run.t >= run.t[-1] - min(5.0, run.t[-1] / 2)
    summary = {
        "duration_s": float(run.t[-1]),
        "wall_time_s": wall,
        "final_position_error_m": float(err[-1]),
        "rms_position_error_last_5s_m": float(np.sqrt(np.mean(err[last] ** 2))),
        "max_tilt_deg": float(np.degrees(np.arccos(np.clip(run.n[:, 2], -1, 1))).max()),
        "alpha_star_deg": math.degrees(ctrl.alpha_star),
        "V_initial": float(run.V[0]),
        "V_final": float(run.V[-1]),
        "V_non_increasing": bool(np.all(np.diff(run.V) <= 1e-9 * max(1.0, float(run.V[0])))),
        "thrust_range_m_s2": [float(run.T.min()), float(run.T.max())],
        "max_xi": float(run.xi.max()),
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    print(f"simulated {summary['duration_s']:.1f} s in {wall:.2f} s wall time -> {out / 'run.csv'}")
    print(
        f"  final |p| = {err[-1]:.4f} m, V_x: {run.V[0]:.3g} -> {run.V[-1]:.3g}, "
        f"max tilt {summary['max_tilt_deg']:.1f}° (α⋆ = {summary['alpha_star_deg']:.1f}°)"
    )
    if not run_s.no_plots:
        from vt_offboard.plots import plot_fig2, plot_lyapunov  # noqa: PLC0415 (matplotlib is slow to import)

        name = " ".join(cmd.trajectory.trajectory or (run_s.scenario,))
        f1 = plot_fig2(run, out / "fig2.png", title=f"vt-offboard simulate: {name}")
        f2 = plot_lyapunov(run, out / "lyapunov.png")
        print(f"  plots: {f1}, {f2}")
    return EXIT_OK


def write_sim_log(run: SimResult, path: Path, meta: dict[str, Any]) -> Path:
    """``run.npz``: the run as a flight log that ``replay`` reads."""
    from vt_offboard.flightlog import write_flight_log  # noqa: PLC0415
    from vt_offboard.simulate import flight_log_columns  # noqa: PLC0415

    return write_flight_log(path, flight_log_columns(run), {"source": "simulate", **meta})
