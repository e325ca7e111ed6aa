"""``vt-offboard``: a thin command line over the library. Parses, calls, maps errors to exit codes.

Commands: ``simulate`` (system (1) in-process), ``fly`` (the bridge, against any MAVLink
autopilot), ``demo`` (the built-in mock autopilot + ``fly`` over UDP, with plots), ``replay``.

Exit codes:
  0  success (a flight that completed, or was stopped with Ctrl-C and handed to the land mode)
  1  unexpected error
  2  bad usage or configuration (argparse's and ConfigError)
  3  the state left the admissible set during a simulation
  4  link: no autopilot HEARTBEAT, a command unanswered, the link lost or the autopilot rebooted
  5  refused: mode change or arming refused, not armed, no position estimate, GUID_OPTIONS
  6  aborted by the safety supervisor (tilt cone, geofence, stale telemetry); land commanded
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import json
import logging
import math
import signal
import sys
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from vt_offboard.config import TRAJECTORIES, build_controller, build_trajectory, parse_floats
from vt_offboard.control.presets import EXTENSIONS, PRESETS
from vt_offboard.errors import (
    CommandRejected,
    ConfigError,
    FlightAborted,
    FlightRefused,
    InvalidStateError,
    LinkError,
    LinkTimeout,
    UnknownLogFormat,
)
from vt_offboard.simulate import InitialState, SimResult, simulate

EXIT_OK, EXIT_ERROR, EXIT_CONFIG, EXIT_INADMISSIBLE = 0, 1, 2, 3
EXIT_LINK, EXIT_REFUSED, EXIT_ABORTED = 4, 5, 6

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


def _add_law_options(
    ap: argparse.ArgumentParser, gravity: float = 9.81, preset: str = "paper"
) -> None:
    g = ap.add_argument_group(
        f"control law (defaults: the '{preset}' preset; see vt_offboard/control/presets.py)"
    )
    g.add_argument(
        "--preset",
        choices=tuple(PRESETS),
        default=preset,
        help="gain set: 'paper' (Section V, for its simulation) or 'flight' (a real quadrotor: "
        "stiffer PD, V_θ(s) = 40 s, k_θ = 5); the options below override single values",
    )
    g.add_argument(
        "--gains",
        default=None,
        metavar="KP,KV,SP,SV",
        help="saturated PD gains on every axis (shorthand for the same --gains-xy and --gains-z)",
    )
    g.add_argument(
        "--gains-xy",
        default=None,
        metavar="KP,KV,SP,SV",
        help="saturated PD gains on x and y: k_p (1/s²), k_v (1/s), σ_p (m), σ_v (m/s)",
    )
    g.add_argument(
        "--gains-z",
        default=None,
        metavar="KP,KV,SP,SV",
        help="saturated PD gains on z; u∞_z = k_p σ_p + k_v σ_v must stay below g − r_z (9)",
    )
    g.add_argument(
        "--lyapunov",
        choices=("A", "B"),
        default=None,
        help="Lyapunov pair of the double-integrator law (equations.md versions A/B)",
    )
    g.add_argument(
        "--vtheta",
        choices=("linear", "barrier"),
        default=None,
        help="V_θ family (21): linear k·s (ε > 2) or barrier k s (ε^α − s^α)^(−1/α) (ε ≤ 2)",
    )
    g.add_argument("--vtheta-k", type=float, default=None, help="V_θ gain k (paper: 5)")
    g.add_argument(
        "--eps",
        type=float,
        default=None,
        help="ε of (21): admissible set ξ < ε (linear: default ∞; barrier: default 1)",
    )
    g.add_argument("--alpha", type=float, default=None, help="barrier exponent α ≥ 1")
    g.add_argument("--k-theta", type=float, default=None, help="k_θ of (25) (paper: 2)")
    g.add_argument("--v-omega", type=float, default=None, help="v_ω of (31)-(32) (paper: 10)")
    g.add_argument("--k-omega", type=float, default=None, help="k_ω of (31) (paper: 2)")
    g.add_argument(
        "--gravity",
        type=float,
        default=gravity,
        help="g of the law (m/s²): the paper's 9.81 in simulate; standard gravity "
        "9.80665 (PX4's) in flight, so hover needs no feedback offset",
    )
    g.add_argument(
        "--g-box",
        default=None,
        metavar="R_XY,R_Z",
        help="radii of the box B(g e3, r) that g(t) stays in, assumption (2) (m/s²; paper: 2.5,0)",
    )


def _add_trajectory_options(ap: argparse.ArgumentParser) -> None:
    g = ap.add_argument_group("reference trajectory (z-up, metres)")
    g.add_argument(
        "--trajectory",
        nargs="+",
        metavar=("NAME", "FILE"),
        default=None,
        help=f"reference ({', '.join(TRAJECTORIES)}): the paper's p_d, hover, circle, "
        "lissajous (figure-eight) or 'waypoints FILE'; "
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

    fmt = argparse.ArgumentDefaultsHelpFormatter
    fly = sub.add_parser(
        "fly",
        help="fly the law through a MAVLink autopilot (PX4 OFFBOARD / ArduPilot GUIDED)",
        description="Connect to an autopilot, stream SET_ATTITUDE_TARGET (normalised thrust + FRD "
        "body rates, type_mask 128) computed by the paper's law from its telemetry, and hand the "
        "vehicle back to its land or hold mode at the end. Ctrl-C lands and exits 0. "
        "Exit codes: 0 ok, 2 configuration, 4 link, 5 refused, 6 aborted by the supervisor.",
        formatter_class=fmt,
    )
    _add_fly_options(fly)
    _add_law_options(fly, gravity=9.80665, preset="flight")
    _add_trajectory_options(fly)

    demo = sub.add_parser(
        "demo",
        help="start the built-in mock autopilot, fly the paper trajectory against it, plot it",
        description="Start sitl_mock in-process (PX4 flavour by default), fly the route over real "
        "UDP sockets exactly as 'fly' would against PX4 SITL, then plot the flight.",
        formatter_class=fmt,
    )
    demo.add_argument(
        "--speedup", type=float, default=2.0, help="mock simulated seconds per wall second"
    )
    demo.add_argument(
        "--yaw-deg", type=float, default=30.0, help="mock's initial heading (deg from north)"
    )
    demo.add_argument(
        "--mock-vehicle",
        choices=("sih", "ideal"),
        default="sih",
        help="the mock's vehicle: PX4 SIH's quadrotor with its drag, estimator errors and rate "
        "loop, or the ideal one (no drag, the truth as the estimate)",
    )
    _add_fly_options(demo, demo=True)
    _add_law_options(demo, gravity=9.80665, preset="flight")
    _add_trajectory_options(demo)

    rep = sub.add_parser(
        "replay",
        help="replay a recorded flight (our .npz, .tlog, .ulg, ArduPilot .bin) through the law",
        description="Rebuild the paper's state along a recorded flight, evaluate the law at every "
        "sample and report metrics (JSON and a table), plots and an HTML report.",
        formatter_class=fmt,
    )
    rep.add_argument("log", help="the log file (format detected from its content)")
    rep.add_argument("--out", default="out/replay", help="output directory")
    rep.add_argument("--rate-hz", type=float, default=50.0, help="common clock for resampling (Hz)")
    rep.add_argument("--no-plots", action="store_true", help="metrics only")
    _add_law_options(rep)
    _add_trajectory_options(rep)
    # --- campaign (issue 12): its options live in vt_offboard/campaign/cli.py ---
    from vt_offboard.campaign import cli as campaign_cli  # noqa: PLC0415 (a separate block)

    campaign_cli.add_parser(sub)
    return ap


def _law_settings(args: argparse.Namespace) -> dict[str, Any]:
    """The keyword arguments of :func:`build_controller` (also stored in every log's metadata):
    the preset's values, overridden by every option given."""
    base = PRESETS[getattr(args, "preset", None) or "paper"]

    def pick(name: str, key: str) -> Any:
        value = getattr(args, name, None)
        return base[key] if value is None else value

    g_box = parse_floats(args.g_box, 2, "--g-box") if args.g_box else tuple(base["g_box"])
    xy = args.gains or args.gains_xy
    z = args.gains or args.gains_z
    return {
        "gains_xy": list(parse_floats(xy, 4, "--gains-xy")) if xy else list(base["gains_xy"]),
        "gains_z": list(parse_floats(z, 4, "--gains-z")) if z else list(base["gains_z"]),
        "lyapunov": pick("lyapunov", "lyapunov"),
        "v_theta": pick("vtheta", "v_theta"),
        "v_theta_k": pick("vtheta_k", "v_theta_k"),
        "eps": pick("eps", "eps"),
        "alpha": pick("alpha", "alpha"),
        "k_theta": pick("k_theta", "k_theta"),
        "v_omega": pick("v_omega", "v_omega"),
        "k_omega": pick("k_omega", "k_omega"),
        "g_box": [g_box[0], g_box[1]],
        "g": args.gravity,
    }


def law_options_given(args: argparse.Namespace) -> bool:
    """Whether any law option differs from its default (replay then overrides the log's law)."""
    defaults = _parser().parse_args(["replay", "x"])
    return bool(_law_settings(args) != _law_settings(defaults))


def _trajectory_settings(args: argparse.Namespace, default: str = "paper") -> dict[str, Any]:
    """The keyword arguments of :func:`build_trajectory` (stored in the logs too)."""
    name = args.trajectory or default
    waypoints = args.waypoints
    if isinstance(name, list):  # --trajectory waypoints FILE
        if len(name) > 2 or (len(name) == 2 and name[0] != "waypoints"):
            raise ConfigError("--trajectory takes a name, or 'waypoints FILE'")
        if len(name) == 2:
            waypoints = name[1]
        name = name[0]
    if name not in TRAJECTORIES:
        raise ConfigError(f"unknown trajectory {name!r}; choose one of {', '.join(TRAJECTORIES)}")
    if name == "waypoints" and waypoints:
        _check_text_file(waypoints, "waypoint file")
    return {
        "name": name,
        "waypoints_file": waypoints,
        "altitude_m": args.altitude,
        "radius_m": args.radius,
        "period_s": args.period,
        "speed_m_s": args.speed,
    }


def _check_text_file(path: str, what: str) -> None:
    """A file the user named must exist and be text: ConfigError (exit 2) with the reason."""
    try:
        Path(path).read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{what} {path}: not a text file (byte {exc.start}: not UTF-8)") from exc
    except OSError as exc:
        raise ConfigError(f"{what} {path}: cannot read it ({exc.strerror or exc})") from exc


#: the longest simulation (s of simulated time): 720 000 RK4 steps at the default 5 ms
MAX_SIMULATE_S = 3600.0
#: the longest flight (s): far beyond any battery; the log's space check bounds it further
MAX_FLY_S = 86400.0


def _check_simulation(args: argparse.Namespace, ctrl: Any, traj: Any) -> None:
    """What a simulation cannot run with, refused before it starts (exit 2): a duration that is
    not finite or too long, and a route that leaves assumption (2)'s box B(g e3, r)
    horizontally (|p̈_d,x|, |p̈_d,y| ≤ r_xy of --g-box) or asks vertically for more than (9)
    leaves (|p̈_d,z| < g − u∞_z: the thrust never has to vanish)."""
    d = args.duration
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


def _controller_from(args: argparse.Namespace):  # type: ignore[no-untyped-def]
    settings = _law_settings(args)
    return build_controller(**{**settings, "g_box": tuple(settings["g_box"])})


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
    tsettings = _trajectory_settings(args)
    traj = build_trajectory(**tsettings)
    _check_simulation(args, ctrl, traj)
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
    write_sim_log(
        run, out / "run.npz", {"controller": _law_settings(args), "trajectory": tsettings}
    )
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


def write_sim_log(run: SimResult, path: Path, meta: dict[str, Any]) -> Path:
    """``run.npz``: the run as a flight log that ``replay`` reads."""
    from vt_offboard.flightlog import write_flight_log  # noqa: PLC0415
    from vt_offboard.simulate import flight_log_columns  # noqa: PLC0415

    return write_flight_log(path, flight_log_columns(run), {"source": "simulate", **meta})


def _add_fly_options(ap: argparse.ArgumentParser, demo: bool = False) -> None:
    g = ap.add_argument_group("flight")
    if not demo:
        g.add_argument(
            "--connect",
            default="udpin:0.0.0.0:14540",
            help="pymavlink-style connection: udpin:HOST:PORT, udpout:HOST:PORT, "
            "tcp:HOST:PORT or /dev/ttyACM0,921600",
        )
        g.add_argument(
            "--arm", action="store_true", help="arm the vehicle (otherwise it must be armed)"
        )
        g.add_argument(
            "--heartbeat-wait-s",
            type=float,
            default=10.0,
            help="how long to wait for the autopilot's first HEARTBEAT (s)",
        )
    g.add_argument(
        "--autopilot",
        choices=("auto", "px4", "ardupilot"),
        default="auto" if not demo else "px4",
        help="autopilot flavour (auto: from the HEARTBEAT)" if not demo else "mock's flavour",
    )
    g.add_argument(
        "--duration",
        type=float,
        default=20.0,
        help="time on the route, after the --takeoff-s transfer (s, autopilot clock)",
    )
    g.add_argument(
        "--rate-hz",
        type=float,
        default=100.0,
        help="minimum setpoint rate (Hz, 20..500); setpoints also follow each attitude sample",
    )
    g.add_argument(
        "--log",
        "--out",
        dest="log_dir",
        default=None if not demo else "out/demo",
        help="directory for flight.npz (columnar log) and flight.tlog (all MAVLink traffic); "
        "never overwritten: when it already holds a flight, DIR-2, DIR-3, … is used; checked "
        "writable and with room for the flight before anything is sent (exit 2)",
    )
    g.add_argument(
        "--on-exit",
        choices=("land", "hold"),
        default="land",
        help="what the autopilot does when the flight ends",
    )
    g.add_argument(
        "--realtime",
        action="store_true",
        help="raise the bridge's scheduling priority (SCHED_FIFO, else nice -10) where the OS "
        "permits it; a warning otherwise"
        + (" (the demo's mock process inherits it)" if demo else ""),
    )
    g.add_argument(
        "--wait-landed",
        action="store_true",
        default=demo,
        help="after --on-exit land, wait until the autopilot disarms",
    )
    g.add_argument(
        "--hover-thrust",
        type=float,
        default=None,
        help="normalised hover thrust (default: MPC_THR_HOVER / MOT_THST_HOVER, else 0.5)",
    )
    g.add_argument(
        "--no-hover-estimate", action="store_true", help="do not adapt the hover thrust in flight"
    )
    g.add_argument(
        "--drag-per-mass",
        type=float,
        default=None,
        metavar="K_D",
        help="linear drag per unit mass (1/s), fed forward along the reference through g(t) "
        "(deviation from the paper; PX4 SIH: SIH_KDV / SIH_MASS = 1.0); default: the preset's "
        "(flight 1.0, paper 0)",
    )
    g.add_argument(
        "--disturbance-bw",
        type=float,
        default=None,
        metavar="RAD_S",
        help="bandwidth of the disturbance observer whose estimate enters g(t) (deviation from "
        "the paper; 0 = off); default: the preset's (flight 4.5, paper 0)",
    )
    g.add_argument(
        "--rate-source",
        choices=("omega-cl", "tau-cl"),
        default="omega-cl",
        help="body rates from ω^cl (25) directly, or from τ^cl (31) integrated",
    )
    g.add_argument(
        "--yaw",
        choices=("hold", "follow"),
        default="hold",
        help="hold the start heading, or face along the reference velocity",
    )
    g.add_argument(
        "--frame",
        choices=("start", "local"),
        default="start",
        help="route relative to the vehicle at the start (x along its heading), or in the "
        "autopilot's local frame (ENU of its NED origin)",
    )
    g.add_argument(
        "--takeoff-s",
        type=float,
        default=5.0,
        help="transfer from the start to the route's first point, rest to rest, C⁴ (s)",
    )
    g.add_argument(
        "--ramp-s",
        type=float,
        default=4.0,
        help="gentle start along the route: its clock speeds up from 0 to 1 over this (s)",
    )
    g.add_argument(
        "--fix-guid-options",
        action="store_true",
        help="ArduPilot: set GUID_OPTIONS bit 3 so thrust is read as thrust",
    )
    g.add_argument(
        "--lockstep",
        action="store_true",
        help="the autopilot's simulated clock waits for our answers (sitl-mock --lockstep): "
        "take its time from its attitude samples alone, never from the wall clock; every "
        "setpoint is stamped with the time_boot_ms of the sample it answers"
        + ("; the demo starts the mock in lockstep too" if demo else ""),
    )
    s = ap.add_argument_group("safety supervisor")
    s.add_argument(
        "--stale-s", type=float, default=0.2, help="telemetry older than this is stale (s)"
    )
    s.add_argument(
        "--tilt-max-deg", type=float, default=45.0, help="tilt cone: abort to land beyond (deg)"
    )
    s.add_argument(
        "--fence-xy", type=float, default=15.0, help="geofence half-width around the start (m)"
    )
    s.add_argument(
        "--fence-up", type=float, default=10.0, help="geofence height above the start (m)"
    )
    s.add_argument(
        "--fence-down", type=float, default=2.0, help="geofence depth below the start (m)"
    )
    s.add_argument(
        "--max-error-m",
        type=float,
        default=3.0,
        help="tracking error beyond which the flight aborts to land (m)",
    )
    s.add_argument(
        "--ground-margin-m",
        type=float,
        default=0.3,
        help="the route must stay this far above the start (pre-flight check); below it, a "
        "vehicle that should be up is taken to be on the ground (m)",
    )
    s.add_argument(
        "--fallback-s",
        type=float,
        default=1.0,
        help="how long a fallback (level, hover thrust) may last before landing (s)",
    )
    ap.add_argument(
        "--config",
        metavar="FILE.toml",
        help="settings file: the long options as keys (e.g. duration = 20, gains_xy = "
        '"0.5,0.5,0.5,0.5"); the command line overrides it',
    )


def _extension(args: argparse.Namespace, name: str) -> float:
    """A flight extension's value: the option, else the preset's."""
    value = getattr(args, name, None)
    return float(EXTENSIONS[args.preset][name] if value is None else value)


def _fly_config(args: argparse.Namespace, connect: str | None = None) -> Any:
    from vt_offboard.bridge import FlyConfig  # noqa: PLC0415
    from vt_offboard.flight import FlightConfig  # noqa: PLC0415
    from vt_offboard.supervisor import SafetyLimits  # noqa: PLC0415

    return FlyConfig(
        connect=connect or args.connect,
        autopilot=args.autopilot,
        duration_s=args.duration,
        rate_hz=args.rate_hz,
        arm=getattr(args, "arm", True),
        on_exit=args.on_exit,
        wait_landed=args.wait_landed,
        log_dir=Path(args.log_dir) if args.log_dir else None,
        hover_thrust=args.hover_thrust,
        fix_guid_options=args.fix_guid_options,
        lockstep=args.lockstep,
        discover_timeout_s=getattr(args, "heartbeat_wait_s", 10.0),
        flight=FlightConfig(
            estimate_hover=not args.no_hover_estimate,
            drag_per_mass=_extension(args, "drag_per_mass"),
            disturbance_bw=_extension(args, "disturbance_bw"),
            rate_source=args.rate_source,
            yaw=args.yaw,
            frame=args.frame,
            takeoff_s=args.takeoff_s,
            ramp_s=args.ramp_s,
        ),
        limits=SafetyLimits(
            stale_s=args.stale_s,
            tilt_max_deg=args.tilt_max_deg,
            fence_xy_m=args.fence_xy,
            fence_up_m=args.fence_up,
            fence_down_m=args.fence_down,
            max_error_m=args.max_error_m,
            ground_margin_m=args.ground_margin_m,
            fallback_s=args.fallback_s,
        ),
    )


def _print_report(rep: Any) -> None:
    print(f"flight {rep.outcome or 'ended'}: {rep.reason}")
    print(
        f"  cycles {rep.cycles} ({rep.output_rate_hz:.0f} Hz), "
        f"fallback cycles {rep.fallback_cycles}, "
        f"latency p50 {rep.latency_p50_ms:.2f} ms / p99 {rep.latency_p99_ms:.2f} ms"
    )
    print(
        f"  tracking error RMS on the route {rep.rms_error_m * 100:.2f} cm "
        f"(last 5 s: {rep.rms_error_last_5s_m * 100:.2f} cm), hover thrust {rep.hover_thrust:.4f}"
    )
    if rep.log_path:
        print(f"  log: {rep.log_path}  tlog: {rep.tlog_path}")
    for problem in getattr(rep, "log_problems", ()):
        print(f"  warning: {problem}")


def _run_bridge(args: argparse.Namespace, connect: str | None = None) -> Any:
    from vt_offboard.bridge import Bridge  # noqa: PLC0415

    if not (math.isfinite(args.duration) and 0 < args.duration <= MAX_FLY_S):
        raise ConfigError(f"--duration must be in (0, {MAX_FLY_S:g}] s, got {args.duration:g}")
    cfg = _fly_config(args, connect)
    law = _law_settings(args)
    tsettings = _trajectory_settings(args)
    ctrl = build_controller(**{**law, "g_box": tuple(law["g_box"])})
    traj = build_trajectory(**tsettings)
    bridge = Bridge(cfg, ctrl, traj, meta={"controller": law, "trajectory": tsettings})
    with _signals_end_the_flight(bridge):
        return bridge.run()


class Stopped(KeyboardInterrupt):
    """SIGTERM or SIGHUP: ends a flight as Ctrl-C does (land or hold first, then exit 0)."""


@contextlib.contextmanager
def _signals_end_the_flight(bridge: Any) -> Iterator[None]:
    """SIGTERM and SIGHUP end the flight the way Ctrl-C does: the bridge hands the vehicle over
    (land or hold, acknowledged or timed out) before the process exits. Once the hand-over has
    begun, further signals are noted and ignored so that they cannot cut it short."""

    def handler(signum: int, _frame: object) -> None:
        name = signal.Signals(signum).name
        if bridge.phase in ("ending",) or getattr(bridge, "_handed_over", False):
            logging.getLogger("vt_offboard").warning("%s during the hand-over: ignored", name)
            return
        raise Stopped(name)

    old = {sig: signal.getsignal(sig) for sig in (signal.SIGTERM, signal.SIGHUP)}
    try:
        for sig in old:
            signal.signal(sig, handler)
    except ValueError:  # not the main thread (tests drive main() from threads): no handlers
        old = {}
    try:
        yield
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)


def _apply_realtime(args: argparse.Namespace) -> None:
    if not args.realtime:
        return
    from vt_offboard.realtime import raise_priority  # noqa: PLC0415

    raised, what = raise_priority()
    if raised:
        logging.getLogger("vt_offboard").info("realtime: %s", what)
    else:
        logging.getLogger("vt_offboard").warning("--realtime not permitted here (%s)", what)


def _cmd_fly(args: argparse.Namespace) -> int:
    _apply_realtime(args)
    rep = _run_bridge(args)
    _print_report(rep)
    return EXIT_OK


def _cmd_demo(args: argparse.Namespace) -> int:
    from sitl_mock.process import MockProcess  # noqa: PLC0415

    if not (math.isfinite(args.speedup) and 0 < args.speedup <= 100):
        raise ConfigError(f"--speedup must be in (0, 100], got {args.speedup}")
    args.fix_guid_options = args.fix_guid_options or args.autopilot == "ardupilot"
    if args.mock_vehicle == "ideal" and args.drag_per_mass is None:
        args.drag_per_mass = 0.0  # the demo knows its vehicle: the ideal one has no drag
    _apply_realtime(args)  # before the mock starts: its process inherits the priority
    mock_args = [
        "--autopilot",
        args.autopilot,
        "--speedup",
        f"{args.speedup:g}",
        "--yaw-deg",
        f"{args.yaw_deg:g}",
    ]
    mock_args += ["--lockstep"] if args.lockstep else []
    mock_args += ["--ideal"] if args.mock_vehicle == "ideal" else []
    clock = "lockstep" if args.lockstep else f"{args.speedup:g}x real time"
    print(
        f"demo: sitl_mock ({args.autopilot}, {args.mock_vehicle} vehicle, {clock}) in its own "
        f"process; flying '{(args.trajectory or ['paper'])[0]}' over UDP ..."
    )
    mock = MockProcess(mock_args)
    try:
        mock.start()
    except RuntimeError as exc:
        raise LinkError(str(exc)) from exc
    try:
        host, port = mock.address
        rep = _run_bridge(args, connect=f"udpout:{host}:{port}")
    finally:
        mock.stop()
    _print_report(rep)
    st = mock.stats
    if st:
        line = f"  mock: {st['real_time_factor']:.2f}x real time (asked {st['speedup']:g}x)" + (
            f", fell behind {st['behind_events']:.0f} times" if st["behind_events"] else ""
        )
        if st["lockstep_answers"]:
            line += (
                f"; lockstep answers {st['lockstep_answers']:.0f}, misses "
                f"{st['lockstep_misses']:.0f}, round trip seen by the mock p50 "
                f"{st['answer_latency_p50_ms']:.2f} ms / p99 {st['answer_latency_p99_ms']:.2f} ms"
            )
        print(line)
    from vt_offboard.flightlog import read_flight_log  # noqa: PLC0415
    from vt_offboard.plots import plot_flight  # noqa: PLC0415

    out = Path(rep.log_path).parent  # --out, or --out-2 … when --out held a flight already
    paths = plot_flight(read_flight_log(Path(rep.log_path)), out)
    print("  plots: " + ", ".join(str(p) for p in paths))
    return EXIT_OK


def _cmd_replay(args: argparse.Namespace) -> int:
    from vt_offboard.replay.report import run_replay  # noqa: PLC0415

    return run_replay(args)


def _load_toml_defaults(ap: argparse.ArgumentParser, argv: Sequence[str] | None) -> None:
    """Apply a ``--config FILE.toml`` as the subcommand's defaults (the command line wins)."""
    import tomllib  # noqa: PLC0415

    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--config")
    known, _ = pre.parse_known_args(argv)
    if not known.config:
        return
    try:
        data = tomllib.loads(Path(known.config).read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"cannot read {known.config}: {exc}") from exc
    # which subcommand: the first of its names in argv
    subs: Any = ap._subparsers._group_actions[0].choices  # type: ignore[union-attr]
    command = next((a for a in (argv or sys.argv[1:]) if a in subs), None)
    if command is None:
        return
    parser = subs[command]
    keys: dict[str, str] = {}  # TOML key (long option, - or _) → argparse dest
    for action in parser._actions:
        keys[action.dest] = action.dest
        for opt in action.option_strings:
            if opt.startswith("--"):
                keys[opt[2:].replace("-", "_")] = action.dest
    actions = {a.dest: a for a in parser._actions}
    defaults: dict[str, Any] = {}
    for key, value in data.items():
        dest = keys.get(key.replace("-", "_"))
        if dest is None or dest in ("config", "help"):
            raise ConfigError(f"{known.config}: unknown setting {key!r} for '{command}'")
        defaults[dest] = _toml_value(known.config, key, value, actions[dest])
    parser.set_defaults(**defaults)


def _toml_value(path: str, key: str, value: Any, action: argparse.Action) -> Any:
    """A TOML value checked against its option's type, as the command line would check it.

    argparse converts only string defaults, so a TOML ``arm = "false"`` (a non-empty string)
    would arm and ``duration = true`` would fly 1 s: flags take TOML booleans only, numbers
    take numbers (not booleans), and every value goes through the option's own type and
    choices."""
    where = f"{path}: {key}"
    if isinstance(action, argparse._StoreTrueAction | argparse._StoreFalseAction):
        if not isinstance(value, bool):
            raise ConfigError(f"{where} must be true or false, got {value!r}")
        return value
    if action.dest == "trajectory":
        items = [value] if isinstance(value, str) else value
        if not (isinstance(items, list) and items and all(isinstance(v, str) for v in items)):
            raise ConfigError(f'{where} must be a name or ["name", "FILE"], got {value!r}')
        return items
    if isinstance(value, bool | dict):
        raise ConfigError(f"{where}: expected a {_kind(action)}, got {value!r}")
    if isinstance(value, list):  # gains_xy = [0.5, 0.5, 0.5, 0.5] → "0.5,0.5,0.5,0.5"
        if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value):
            raise ConfigError(f"{where}: expected numbers, got {value!r}")
        value = ",".join(map(str, value))
    elif action.type in (float, int) and isinstance(value, str):
        raise ConfigError(f"{where}: expected a {_kind(action)}, got the string {value!r}")
    conv = action.type
    if conv is None and not isinstance(value, str):
        what = action.metavar or action.dest.upper()
        raise ConfigError(f"{where}: expected text like {what!r}, got {value!r}")
    try:
        out = conv(value if isinstance(value, str) else str(value)) if callable(conv) else value
    except (TypeError, ValueError, argparse.ArgumentTypeError) as exc:
        raise ConfigError(f"{where}: {exc}") from exc
    if action.choices is not None and out not in action.choices:
        raise ConfigError(f"{where} must be one of {', '.join(map(str, action.choices))}")
    return out


def _kind(action: argparse.Action) -> str:
    if action.type is float:
        return "number"
    return "whole number" if action.type is int else "value"


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``vt-offboard`` console script."""
    ap = _parser()
    try:
        _load_toml_defaults(ap, argv)
    except ConfigError as exc:
        print(f"vt-offboard: configuration error: {exc}", file=sys.stderr)
        return EXIT_CONFIG
    args = ap.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(levelname)s %(name)s: %(message)s",
    )
    try:
        if args.command == "simulate":
            return _cmd_simulate(args)
        if args.command == "fly":
            return _cmd_fly(args)
        if args.command == "demo":
            return _cmd_demo(args)
        if args.command == "replay":
            return _cmd_replay(args)
        if args.command == "campaign":  # issue 12
            from vt_offboard.campaign import cli as campaign_cli  # noqa: PLC0415

            return campaign_cli.run(args)
    except KeyboardInterrupt:
        print("vt-offboard: interrupted", file=sys.stderr)
        return EXIT_OK
    except (FlightRefused, CommandRejected) as exc:
        print(f"vt-offboard: refused: {exc}", file=sys.stderr)
        return EXIT_REFUSED
    except FlightAborted as exc:
        print(f"vt-offboard: aborted (land commanded): {exc}", file=sys.stderr)
        return EXIT_ABORTED
    except (LinkTimeout, LinkError) as exc:
        print(f"vt-offboard: link: {exc}", file=sys.stderr)
        return EXIT_LINK
    except UnknownLogFormat as exc:
        print(f"vt-offboard: {exc}", file=sys.stderr)
        return EXIT_CONFIG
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
