"""``vt-offboard``: a thin command line over the library. Parses, calls, maps errors to exit codes.

Exit codes: 0 success, 1 unexpected error, 2 bad usage or configuration (argparse's and
:class:`~vt_offboard.errors.ConfigError`), 3 the state left the admissible set during a run.
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from vt_offboard.config import TRAJECTORIES, build_controller, build_trajectory, parse_floats
from vt_offboard.errors import ConfigError, InvalidStateError
from vt_offboard.simulate import InitialState, SimResult, simulate

EXIT_OK, EXIT_ERROR, EXIT_CONFIG, EXIT_INADMISSIBLE = 0, 1, 2, 3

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

log = logging.getLogger("vt_offboard")


def _add_law_options(ap: argparse.ArgumentParser) -> None:
    g = ap.add_argument_group("control law (defaults: the paper's Section V)")
    g.add_argument(
        "--gains-xy",
        default="0.5,0.5,0.5,0.5",
        metavar="KP,KV,SP,SV",
        help="saturated PD gains on x and y: k_p (1/s²), k_v (1/s), σ_p (m), σ_v (m/s)",
    )
    g.add_argument(
        "--gains-z",
        default="0.5,0.5,0.5,0.5",
        metavar="KP,KV,SP,SV",
        help="saturated PD gains on z; u∞_z = k_p σ_p + k_v σ_v must stay below g − r_z (9)",
    )
    g.add_argument(
        "--lyapunov",
        choices=("A", "B"),
        default="A",
        help="Lyapunov pair of the double-integrator law (equations.md versions A/B)",
    )
    g.add_argument(
        "--vtheta",
        choices=("linear", "barrier"),
        default="linear",
        help="V_θ family (21): linear k·s (ε > 2) or barrier k s (ε^α − s^α)^(−1/α) (ε ≤ 2)",
    )
    g.add_argument(
        "--vtheta-k", type=float, default=5.0, help="V_θ gain k (default 5, the paper's)"
    )
    g.add_argument(
        "--eps",
        type=float,
        default=None,
        help="ε of (21): admissible set ξ < ε (linear: default ∞; barrier: default 1)",
    )
    g.add_argument("--alpha", type=float, default=1.0, help="barrier exponent α ≥ 1")
    g.add_argument("--k-theta", type=float, default=2.0, help="k_θ of (25)")
    g.add_argument("--v-omega", type=float, default=10.0, help="v_ω of (31)-(32)")
    g.add_argument("--k-omega", type=float, default=2.0, help="k_ω of (31)")
    g.add_argument(
        "--g-box",
        default="2.5,0",
        metavar="R_XY,R_Z",
        help="radii of the box B(g e3, r) that g(t) stays in, assumption (2) (m/s²)",
    )


def _add_trajectory_options(ap: argparse.ArgumentParser) -> None:
    g = ap.add_argument_group("reference trajectory (z-up, metres)")
    g.add_argument(
        "--trajectory",
        choices=TRAJECTORIES,
        default=None,
        help="reference: the paper's p_d, hover, circle, lissajous (figure-eight) or "
        "waypoints (needs --waypoints FILE); default: the scenario's",
    )
    g.add_argument(
        "--waypoints", metavar="FILE", help="waypoint file: one 'x y z' per line (m, z-up)"
    )
    g.add_argument(
        "--altitude", type=float, default=1.0, help="altitude of hover/circle/lissajous (m)"
    )
    g.add_argument(
        "--radius", type=float, default=1.0, help="circle radius / figure-eight size (m)"
    )
    g.add_argument("--period", type=float, default=10.0, help="circle / figure-eight period (s)")
    g.add_argument("--speed", type=float, default=0.5, help="waypoint route cruise speed (m/s)")


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="vt-offboard",
        description="Vector-thrust nonlinear position control (the paper's law) over MAVLink.",
    )
    ap.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = ap.add_subparsers(dest="command", required=True)

    sim = sub.add_parser(
        "simulate",
        help="simulate system (1) under the law in-process (no MAVLink)",
        description="Integrate the paper's system (1) under T^cl (19) and τ^cl (31) by RK4; write "
        "run.csv (paper variables, z-up) and the paper's Fig. 2 panels as PNG.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    sim.add_argument(
        "--scenario",
        choices=("paper",),
        default="paper",
        help="preset: 'paper' is Section V (paper p_d, gains, start at rest at the origin)",
    )
    sim.add_argument("--duration", type=float, default=20.0, help="simulated time (s)")
    sim.add_argument("--dt", type=float, default=0.005, help="RK4 step (s)")
    sim.add_argument(
        "--output-dt", type=float, default=0.01, help="time between rows of run.csv (s)"
    )
    sim.add_argument("--out", default="out/simulate", help="output directory")
    sim.add_argument(
        "--initial-position", default="0,0,0", metavar="X,Y,Z", help="p_Q(0) (m, z-up)"
    )
    sim.add_argument(
        "--initial-velocity", default="0,0,0", metavar="X,Y,Z", help="v_Q(0) (m/s, z-up)"
    )
    sim.add_argument(
        "--initial-tilt",
        default="0,0",
        metavar="DEG,AZIMUTH_DEG",
        help="initial thrust axis n(0): tilt from e3 and its azimuth from x (degrees)",
    )
    sim.add_argument(
        "--initial-omega",
        default="0,0,0",
        metavar="X,Y,Z",
        help="ω(0) (rad/s, z-up); projected onto nᵀω = 0",
    )
    sim.add_argument("--no-plots", action="store_true", help="write run.csv only")
    _add_law_options(sim)
    _add_trajectory_options(sim)
    return ap


def _controller_from(args: argparse.Namespace):  # type: ignore[no-untyped-def]
    g_box = parse_floats(args.g_box, 2, "--g-box")
    return build_controller(
        gains_xy=parse_floats(args.gains_xy, 4, "--gains-xy"),
        gains_z=parse_floats(args.gains_z, 4, "--gains-z"),
        lyapunov=args.lyapunov,
        v_theta=args.vtheta,
        v_theta_k=args.vtheta_k,
        eps=args.eps,
        alpha=args.alpha,
        k_theta=args.k_theta,
        v_omega=args.v_omega,
        k_omega=args.k_omega,
        g_box=(g_box[0], g_box[1]),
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
    ctrl = _controller_from(args)
    traj = build_trajectory(
        args.trajectory or "paper",
        waypoints_file=args.waypoints,
        altitude_m=args.altitude,
        radius_m=args.radius,
        period_s=args.period,
        speed_m_s=args.speed,
    )
    tilt, az = (math.radians(x) for x in parse_floats(args.initial_tilt, 2, "--initial-tilt"))
    n0 = (math.sin(tilt) * math.cos(az), math.sin(tilt) * math.sin(az), math.cos(tilt))
    init = InitialState(
        position=parse_floats(args.initial_position, 3, "--initial-position"),  # type: ignore[arg-type]
        velocity=parse_floats(args.initial_velocity, 3, "--initial-velocity"),  # type: ignore[arg-type]
        n=n0,
        omega=parse_floats(args.initial_omega, 3, "--initial-omega"),  # type: ignore[arg-type]
    )
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    run = simulate(
        ctrl, traj, args.duration, dt_s=args.dt, output_dt_s=args.output_dt, initial=init
    )
    wall = time.perf_counter() - t0
    write_run_csv(run, out / "run.csv")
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
    if not args.no_plots:
        from vt_offboard.plots import plot_fig2, plot_lyapunov  # noqa: PLC0415 (matplotlib is slow to import)

        f1 = plot_fig2(
            run, out / "fig2.png", title=f"vt-offboard simulate: {args.trajectory or args.scenario}"
        )
        f2 = plot_lyapunov(run, out / "lyapunov.png")
        print(f"  plots: {f1}, {f2}")
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``vt-offboard`` console script."""
    args = _parser().parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(levelname)s %(name)s: %(message)s",
    )
    try:
        if args.command == "simulate":
            return _cmd_simulate(args)
    except ConfigError as exc:
        print(f"vt-offboard: configuration error: {exc}", file=sys.stderr)
        return EXIT_CONFIG
    except InvalidStateError as exc:
        print(f"vt-offboard: {exc}", file=sys.stderr)
        return EXIT_INADMISSIBLE
    except OSError as exc:
        print(f"vt-offboard: {exc}", file=sys.stderr)
        return EXIT_ERROR
    return EXIT_ERROR


if __name__ == "__main__":
    sys.exit(main())
