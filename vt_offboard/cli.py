"""``vt-offboard``: a thin command line over the library. Parses, calls, maps errors to exit codes.

Commands: ``simulate`` (system (1) in-process), ``fly`` (the bridge, against any MAVLink
autopilot), ``demo`` (the built-in mock autopilot + ``fly`` over UDP, with plots), ``replay``,
``shadow`` (the law beside an autopilot that flies itself, commanding nothing).

Exit codes:
  0  success: a flight that completed; or handed over to land for health (the battery under
     --land-battery-pct, the estimate invalid); or stopped (Ctrl-C, SIGTERM, SIGHUP): before
     arming with nothing commanded, armed after the hand-over to the land (or hold) mode
  1  unexpected error
  2  bad usage or configuration (argparse's and ConfigError)
  3  the state left the admissible set during a simulation
  4  link: no autopilot HEARTBEAT, a command unanswered, the link lost or the autopilot rebooted
  5  refused: mode change or arming refused, not armed, no position estimate, GUID_OPTIONS,
     the vehicle already armed in OFFBOARD/GUIDED under another controller
  6  aborted by the safety supervisor (tilt cone, geofence, stale telemetry); land commanded
  7  taken over: the vehicle left OFFBOARD/GUIDED not by our command (RC, ground station, the
     autopilot's failsafe), was disarmed, or another controller's setpoints reached it; nothing
     was sent or commanded after it was seen
  8  forced exit: three stop requests within 2 s; nothing more was sent, the vehicle was left to
     the autopilot's offboard-loss failsafe (PX4: COM_OF_LOSS_T then COM_OBL_RC_ACT; ArduPilot:
     GUID_TIMEOUT then level and hold altitude)
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import dataclasses
import json
import logging
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from vt_offboard import __version__
from vt_offboard.config import (
    MAX_SIMULATE_S,
    Command,
    DemoCommand,
    FlyCommand,
    ReplayCommand,
    ShadowCommand,
    SimulateCommand,
    TrajectorySettings,
    add_options,
    controller_from_kwargs,
    from_namespace,
    from_sources,
    read_toml,
)
from vt_offboard.errors import (
    CommandRejected,
    ConfigError,
    FlightAborted,
    FlightRefused,
    ForcedExit,
    InvalidStateError,
    LinkError,
    LinkTimeout,
    TakenOver,
    UnknownLogFormat,
)
from vt_offboard.simulate import InitialState, SimResult, simulate
from vt_offboard.stop import EXIT_FORCED, StopRequest, handling_stop_signals

EXIT_OK, EXIT_ERROR, EXIT_CONFIG, EXIT_INADMISSIBLE = 0, 1, 2, 3
EXIT_LINK, EXIT_REFUSED, EXIT_ABORTED, EXIT_TAKEN_OVER = 4, 5, 6, 7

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


def _parser() -> argparse.ArgumentParser:
    """The command line: every setting's option generated from :mod:`vt_offboard.config`;
    options outside the settings (``--config``) are added here."""
    ap = argparse.ArgumentParser(
        prog="vt-offboard",
        description="Vector-thrust nonlinear position control (the paper's law) over MAVLink.",
    )
    ap.add_argument("--version", action="version", version=f"vt-offboard {__version__}")
    talk = ap.add_mutually_exclusive_group()
    talk.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    talk.add_argument(
        "-q",
        "--quiet",
        dest="log_quiet",
        action="store_true",
        help="warnings and errors only; fly, demo and shadow also without the live status line",
    )
    sub = ap.add_subparsers(dest="command", required=True)

    sim = sub.add_parser(
        "simulate",
        help="simulate system (1) under the law in-process (no MAVLink)",
        description="Integrate the paper's system (1) under T^cl (19) and τ^cl (31) by RK4; write "
        "run.csv (paper variables, z-up) and the paper's Fig. 2 panels as PNG.",
    )
    add_options(sim, SimulateCommand)
    _add_talk_options(sim)

    fly = sub.add_parser(
        "fly",
        help="fly the law through a MAVLink autopilot (PX4 OFFBOARD / ArduPilot GUIDED)",
        description="Connect to an autopilot, stream SET_ATTITUDE_TARGET (normalised thrust + FRD "
        "body rates, type_mask 128) computed by the paper's law from its telemetry, and hand the "
        "vehicle back to its land or hold mode at the end. Ctrl-C (or SIGTERM, SIGHUP) before "
        "arming stops having commanded nothing; armed, it hands over (land or hold) and exits "
        "0; three within 2 s force the exit, leaving the vehicle to the autopilot's failsafe. "
        "A mode change or disarm by anyone else ends the run at once, commanding nothing. "
        "Exit codes: 0 ok, 1 unexpected error, 2 configuration, 4 link, 5 refused, 6 aborted "
        "by the supervisor, 7 taken over by the pilot or another controller, 8 forced exit.",
    )
    add_options(fly, FlyCommand)
    _add_config_option(fly)
    _add_talk_options(fly, quiet=False)  # fly's -q is --quiet, a setting: the status line

    demo = sub.add_parser(
        "demo",
        help="start the built-in mock autopilot, fly the paper trajectory against it, plot it",
        description="Start sitl_mock in its own process (PX4 flavour by default), fly the route "
        "over real UDP sockets exactly as 'fly' would against PX4 SITL, then plot the flight.",
    )
    add_options(demo, DemoCommand)
    _add_config_option(demo)
    _add_talk_options(demo, quiet=False)

    rep = sub.add_parser(
        "replay",
        help="replay a recorded flight (our .npz, .tlog, .ulg, ArduPilot .bin) through the law",
        description="Rebuild the paper's state along a recorded flight, evaluate the law at every "
        "sample and report metrics (JSON and a table), plots and an HTML report.",
    )
    add_options(rep, ReplayCommand)
    _add_talk_options(rep)
    # --- shadow (issue 21): vt_offboard/shadow.py ---
    sh = sub.add_parser(
        "shadow",
        help="run the law beside an autopilot that flies itself, commanding nothing; compare",
        description="Listen to an autopilot someone else flies (a pilot, a mission, another "
        "offboard program; PX4's GCS link: --connect udpin:0.0.0.0:14550), run the law at the "
        "loop rate on its estimate with its own position setpoint (or --trajectory) as the "
        "reference, and log what the law would have commanded beside what the autopilot's "
        "controller commanded (ATTITUDE_TARGET), with the law's V, W, ξ and the supervisor's "
        "verdicts (computed, not acted on). Sends only its HEARTBEAT, SET_MESSAGE_INTERVAL and "
        "PARAM_REQUEST_READ. Ctrl-C ends it with the log written, exit 0. Exit codes: 0 ok, "
        "1 unexpected error, 2 configuration, 4 link.",
    )
    add_options(sh, ShadowCommand)
    _add_config_option(sh)
    _add_talk_options(sh, quiet=False)
    # --- campaign (issue 12): its options live in vt_offboard/campaign/cli.py ---
    from vt_offboard.campaign import cli as campaign_cli  # noqa: PLC0415 (a separate block)

    campaign_cli.add_parser(sub)
    return ap


def _add_talk_options(ap: argparse.ArgumentParser, quiet: bool = True) -> None:
    """``-v`` (and ``-q``, where the command has no ``--quiet`` of its own) after the command
    too: ``vt-offboard simulate -q`` means what ``vt-offboard -q simulate`` does. SUPPRESS: the
    top-level value stands unless given here."""
    ap.add_argument(
        "-v", "--verbose", action="store_true", default=argparse.SUPPRESS, help="debug logging"
    )
    if quiet:
        ap.add_argument(
            "-q",
            "--quiet",
            dest="log_quiet",
            action="store_true",
            default=argparse.SUPPRESS,
            help="warnings and errors only",
        )


def _output_dir(path: str, option: str = "--out") -> Path:
    """The output directory, made now: one line and exit 2 when it cannot be (a file of that
    name, a file on its path, no permission), not ``[Errno 17]`` and exit 1 after the work."""
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"{option} {path}: a file of that name exists; give a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"{option} {path}: cannot make the directory ({exc.strerror})") from exc
    return out


def _warn_ignored(trajectory: TrajectorySettings, default: str | None) -> None:
    """A trajectory option the route does not read is said, not silently dropped."""
    name = (trajectory.trajectory or (default,))[0] if trajectory.trajectory or default else None
    for option in trajectory.ignored(default):
        route = f"trajectory '{name}'" if name else "the autopilot's setpoints (no --trajectory)"
        log.warning("%s does not apply to %s: ignored", option, route)


def _add_config_option(ap: argparse.ArgumentParser) -> None:
    ap.add_argument(
        "--config",
        metavar="FILE.toml",
        help="settings file: the long options as keys (e.g. duration = 20, gains_xy = "
        '"0.5,0.5,0.5,0.5" or [0.5, 0.5, 0.5, 0.5]), at the top level or in a table per group '
        "([flight], [limits], [law], [trajectory], [link], [demo]); the command line "
        "overrides it",
    )


C = TypeVar("C", SimulateCommand, FlyCommand, DemoCommand, ReplayCommand, ShadowCommand)


def _settings(args: argparse.Namespace, command: type[C]) -> C:
    """The typed settings of a parsed command line: the options given, else the ``--config``
    TOML file's, else the defaults; all checked the same way (ConfigError, exit 2)."""
    path = getattr(args, "config", None)
    toml = read_toml(path) if path else None
    return from_sources(command, vars(args), toml, path or "settings")


def _any_settings(args: argparse.Namespace) -> Command:
    path = getattr(args, "config", None)
    toml = read_toml(path) if path else None
    return from_namespace(args, toml, path or "settings")


# Thin views of the typed settings, for callers that hold a parsed namespace (tests, scripts).
def _law_settings(args: argparse.Namespace) -> dict[str, Any]:
    """The keyword arguments of :func:`~vt_offboard.config.build_controller` for ``args``."""
    return _any_settings(args).law.controller_kwargs()


def _trajectory_settings(args: argparse.Namespace, default: str = "paper") -> dict[str, Any]:
    """The keyword arguments of :func:`~vt_offboard.config.build_trajectory` for ``args``."""
    return _any_settings(args).trajectory.trajectory_kwargs(default)


def _fly_config(args: argparse.Namespace, connect: str | None = None) -> Any:
    """The bridge's FlyConfig for a parsed ``fly`` (or ``demo``, with ``connect``)."""
    cmd = _any_settings(args)
    if isinstance(cmd, FlyCommand):
        return cmd.fly_config(connect)
    if isinstance(cmd, DemoCommand):
        return cmd.fly_config(connect or "udpout:127.0.0.1:14580")
    raise ConfigError(f"'{args.command}' does not fly")


def law_options_given(args: argparse.Namespace) -> bool:
    """Whether any law option differs from its default (replay then overrides the log's law)."""
    cmd = _any_settings(args)
    return isinstance(cmd, ReplayCommand) and cmd.law_given()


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


# -- link security (issue 10): what the report says of signing and other autopilots -----------
def _print_link_security(rep: Any) -> None:
    c = rep.link_counters
    if c.get("rx_signed") or c.get("rx_unsigned") or c.get("rx_bad_signature"):
        print(
            f"  signing: {c.get('rx_signed', 0)} signed messages accepted; dropped "
            f"{c.get('rx_unsigned', 0)} unsigned, {c.get('rx_bad_signature', 0)} badly signed, "
            f"{c.get('rx_replayed', 0)} replayed"
        )
    if c.get("rx_other_autopilot"):
        print(f"  another autopilot on the link: {c['rx_other_autopilot']} HEARTBEATs ignored")


# ------------------------------------------------------------------------------------------------


def _print_report(rep: Any) -> None:
    print(f"flight {(rep.outcome or 'ended').replace('_', ' ')}: {rep.reason}")
    if not rep.cycles:
        return
    print(
        f"  cycles {rep.cycles} ({rep.output_rate_hz:.0f} Hz), "
        f"fallback cycles {rep.fallback_cycles}, "
        f"latency p50 {rep.latency_p50_ms:.2f} ms / p99 {rep.latency_p99_ms:.2f} ms"
    )
    if math.isfinite(rep.rms_error_m):
        print(
            f"  tracking error RMS on the route {rep.rms_error_m * 100:.2f} cm "
            f"(last 5 s: {rep.rms_error_last_5s_m * 100:.2f} cm), "
            f"hover thrust {rep.hover_thrust:.4f}, drag {rep.drag_per_mass:.3f}/s"
        )
    else:
        print(
            f"  the route was not reached (stopped in the take-off); hover thrust "
            f"{rep.hover_thrust:.4f}"
        )
    if rep.loop_stalls:
        print(
            f"  warning: the loop came late {rep.loop_stalls} times (longest "
            f"{rep.max_stall_s:.2f} s of the autopilot's time)"
        )
    _print_link_security(rep)
    if rep.log_path:
        print(f"  log: {rep.log_path}  tlog: {rep.tlog_path}")
    if getattr(rep, "mcap_path", ""):  # issue 21: the flight for Foxglove
        print(f"  foxglove: {rep.mcap_path}")
    for problem in getattr(rep, "log_problems", ()):
        print(f"  warning: {problem}")


def _run_bridge(
    cmd: FlyCommand | DemoCommand, stop: StopRequest, connect: str | None = None
) -> Any:
    from vt_offboard.bridge import Bridge  # noqa: PLC0415

    cfg = cmd.fly_config(connect) if isinstance(cmd, FlyCommand) else cmd.fly_config(connect or "")
    law = cmd.law.controller_kwargs()
    tsettings = cmd.trajectory.trajectory_kwargs()
    ctrl = controller_from_kwargs(law)
    traj = cmd.trajectory.build()
    _warn_ignored(cmd.trajectory, "paper")
    live = _start_live(cmd.live.live)
    bridge = Bridge(
        cfg, ctrl, traj, meta={"controller": law, "trajectory": tsettings}, stop=stop, live=live
    )
    if cfg.status:
        bridge.on_status = _StatusLine()
    if cfg.log_dir is None:
        print("fly: --no-log: this flight writes no log", file=sys.stderr)
    try:
        return bridge.run()
    except (TakenOver, ForcedExit):
        _close_status(bridge)
        _print_report(bridge.report)  # what was flown, then the one line of the exit
        raise
    finally:
        _close_status(bridge)
        if live is not None:
            live.close()


def _start_live(address: str | None) -> Any:
    """``--live [HOST:]PORT`` (issue 21): the Foxglove server, started before the link opens
    (ConfigError, exit 2: a bad address, a port in use, foxglove-sdk missing); None without."""
    if address is None:
        return None
    from vt_offboard.viewer.live import LAYOUT, LiveView  # noqa: PLC0415

    view = LiveView(address)
    print(f"live: {view.url} (open {LAYOUT} in Foxglove)", flush=True)
    return view


def _close_status(bridge: Any) -> None:
    line = bridge.on_status
    if isinstance(line, _StatusLine):
        line.close()
        bridge.on_status = None


def _apply_realtime(realtime: bool) -> None:
    if not realtime:
        return
    from vt_offboard.realtime import raise_priority  # noqa: PLC0415

    raised, what = raise_priority()
    if raised:
        logging.getLogger("vt_offboard").info("realtime: %s", what)
    else:
        logging.getLogger("vt_offboard").warning("--realtime not permitted here (%s)", what)


class _StatusLine:
    """The live status line on stderr: rewritten in place on a terminal, once a second; a line
    every 5 s when stderr is a file or a pipe (a log stays readable)."""

    def __init__(self) -> None:
        self.tty = sys.stderr.isatty()
        self._n = 0

    def __call__(self, status: Any) -> None:
        from vt_offboard.status import format_status  # noqa: PLC0415

        self._n += 1
        line = format_status(status)
        with contextlib.suppress(OSError, ValueError):
            if self.tty:
                print(f"\r\033[K{line}", end="", file=sys.stderr, flush=True)
            elif self._n % 5 == 1:
                print(line, file=sys.stderr, flush=True)

    def close(self) -> None:
        """End the line a terminal was rewriting."""
        if self.tty and self._n:
            print(file=sys.stderr)


def _print_dry_run(rep: Any) -> None:
    d = rep.dry_run
    r = d["route"]
    print(f"dry run: {rep.reason}")
    print(
        f"  {d['autopilot']} in {d['mode']}, {'armed' if d['armed'] else 'disarmed'}"
        f"{' (fly would arm it)' if d['would_arm'] else ''}; hover thrust {d['hover_thrust']:.3f}"
    )
    print(
        f"  route from where the vehicle stands: {r['min_height_m']:.2f}..{r['max_height_m']:.2f}"
        f" m up, {r['max_horizontal_m']:.2f} m out; g(t) needs r = ({r['r_xy_needed']:.2f}, "
        f"{r['r_z_needed']:.2f}) m/s² of the law's ({d['law_r_xy_m_s2']:g}, "
        f"{d['law_r_z_m_s2']:g}); u∞ = ({d['u_inf_xy_m_s2']:g}, {d['u_inf_z_m_s2']:g}) m/s²; "
        f"cone α⋆ {r['alpha_star_deg']:.1f}°"
    )
    print(f"  setpoints at {d['setpoint_rate_hz']:g} Hz; link: {d['link_plan']}")
    if d.get("guid_options") is not None:
        print(f"  GUID_OPTIONS {d['guid_options']}")


def _after_flight(rep: Any, no_plots: bool) -> None:
    """The flight's plots and the replay report in its log directory (unless ``no_plots``)."""
    if no_plots or not rep.log_path or not rep.cycles:
        return
    from vt_offboard.flightlog import read_flight_log  # noqa: PLC0415
    from vt_offboard.plots import plot_flight  # noqa: PLC0415

    out = Path(rep.log_path).parent
    try:
        flown = read_flight_log(Path(rep.log_path))
        if not (flown.columns["action"] == 0).any():
            print("  no plots: the law never ran (stopped before the take-off)")
            return
        paths = plot_flight(flown, out)
    except (OSError, ValueError) as exc:  # the flight is over; a plot that fails loses nothing
        print(f"  plots failed: {exc}", file=sys.stderr)
        return
    print("  plots: " + ", ".join(str(p) for p in paths))
    print(f"  replay it: vt-offboard replay {rep.log_path} --out {out / 'replay'}")


def _cmd_fly(args: argparse.Namespace, stop: StopRequest) -> int:
    cmd = _settings(args, FlyCommand)
    _apply_realtime(cmd.flight.realtime)
    rep = _run_bridge(cmd, stop)
    if rep.outcome == "dry_run":
        _print_dry_run(rep)
        return EXIT_OK
    _print_report(rep)
    _after_flight(rep, cmd.flight.no_plots)
    return EXIT_OK


def _cmd_demo(args: argparse.Namespace, stop: StopRequest) -> int:
    from sitl_mock.process import MockProcess  # noqa: PLC0415

    cmd = _settings(args, DemoCommand)
    flight, mock_s = cmd.flight, cmd.demo
    if flight.autopilot == "ardupilot":
        flight = dataclasses.replace(flight, fix_guid_options=True)
    if mock_s.mock_vehicle == "ideal" and flight.drag_per_mass is None:
        # the demo knows its vehicle: the ideal one has no drag (nor anything to estimate)
        flight = dataclasses.replace(
            flight, drag_per_mass=0.0, drag_max=0.0 if flight.drag_max is None else flight.drag_max
        )
    cmd = dataclasses.replace(cmd, flight=flight)
    _apply_realtime(flight.realtime)  # before the mock starts: its process inherits the priority
    mock_args = [
        "--autopilot",
        flight.autopilot,
        "--speedup",
        f"{mock_s.speedup:g}",
        "--yaw-deg",
        f"{mock_s.yaw_deg:g}",
    ]
    mock_args += ["--lockstep"] if flight.lockstep else []
    mock_args += ["--ideal"] if mock_s.mock_vehicle == "ideal" else []
    clock = "lockstep" if flight.lockstep else f"free-running at {mock_s.speedup:g}x real time"
    print(
        f"demo: sitl_mock ({flight.autopilot}, {mock_s.mock_vehicle} vehicle, {clock}) in its own "
        f"process; flying '{(cmd.trajectory.trajectory or ('paper',))[0]}' over UDP ..."
    )
    mock = MockProcess(mock_args, stop=lambda: stop.requested)
    try:
        started = mock.start()
    except RuntimeError as exc:
        raise LinkError(str(exc)) from exc
    if not started:
        mock.stop()
        print(f"demo: {stop.reason} while the mock started: nothing flown")
        return EXIT_OK
    try:
        host, port = mock.address
        rep = _run_bridge(cmd, stop, connect=f"udpout:{host}:{port}")
    finally:
        mock.stop()
    _print_report(rep)
    if not rep.log_path or not rep.cycles:
        return EXIT_OK
    st = mock.stats
    if st:
        if flight.lockstep:  # its pace is the round trip's, not --speedup's
            line = f"  mock: {st['real_time_factor']:.2f}x real time (lockstep)"
        else:
            line = f"  mock: {st['real_time_factor']:.2f}x real time (asked {st['speedup']:g}x)"
            if st["behind_events"]:
                line += f", fell behind {st['behind_events']:.0f} times"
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


def _cmd_shadow(args: argparse.Namespace, stop: StopRequest) -> int:
    from vt_offboard.shadow import Shadow, summary_lines  # noqa: PLC0415

    cmd = _settings(args, ShadowCommand)
    law = cmd.law.controller_kwargs()
    given = cmd.trajectory.trajectory is not None
    traj = cmd.trajectory.build() if given else None
    _warn_ignored(cmd.trajectory, None)
    meta = {"controller": law, "trajectory": cmd.trajectory.trajectory_kwargs() if given else None}
    shadow = Shadow(cmd.shadow_config(), controller_from_kwargs(law), traj, meta, stop=stop)
    try:
        shadow.run()
    finally:  # what was seen, also when the link failed (then the exit 4 line follows)
        print("\n".join(summary_lines(shadow.report)))
    return EXIT_OK


def _cmd_replay(args: argparse.Namespace) -> int:
    from vt_offboard.replay.report import run_replay  # noqa: PLC0415

    cmd = _settings(args, ReplayCommand)
    _output_dir(cmd.replay.out)
    _warn_ignored(cmd.trajectory, None)
    t0 = time.perf_counter()

    def progress(msg: str) -> None:
        print(f"[{time.perf_counter() - t0:6.2f} s] {msg}", file=sys.stderr, flush=True)

    print("\n".join(run_replay(cmd, progress)))
    code = EXIT_OK
    if cmd.live.live is not None:  # issue 21: then the log, played to Foxglove
        from vt_offboard.viewer.live import play_file  # noqa: PLC0415

        play_file(Path(cmd.replay.log), cmd.live.live, cmd.live.live_speed)
    return code


def main(argv: Sequence[str] | None = None, stop: StopRequest | None = None) -> int:
    """Entry point (the console script is :func:`vt_offboard.entry.main`, which installs the
    stop handlers first). ``stop``: the stop requests to honour; None: this call installs its
    own handlers for SIGINT, SIGTERM and SIGHUP (main thread only) for its duration."""
    if stop is None:
        own = StopRequest()
        with handling_stop_signals(own):
            return main(argv, own)
    ap = _parser()
    args = ap.parse_args(argv)
    quiet = getattr(args, "log_quiet", False) or getattr(args, "quiet", False)
    if args.verbose and quiet:
        ap.error("-v and -q say opposite things: give one")  # exit 2, argparse's one line
    if args.log_quiet and args.command in ("fly", "demo", "shadow"):
        args.quiet = True  # quiet is quiet: the status line too
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.WARNING if quiet else logging.INFO,
        format="%(levelname)s %(name)s: %(message)s",
    )
    try:
        if args.command == "simulate":
            return _cmd_simulate(args)
        if args.command == "fly":
            return _cmd_fly(args, stop)
        if args.command == "demo":
            return _cmd_demo(args, stop)
        if args.command == "replay":
            return _cmd_replay(args)
        if args.command == "shadow":
            return _cmd_shadow(args, stop)
        if args.command == "campaign":  # issue 12
            from vt_offboard.campaign import cli as campaign_cli  # noqa: PLC0415

            _output_dir(args.out)
            return campaign_cli.run(args)
    except KeyboardInterrupt:  # only from code that is not ours to stop (simulate, replay)
        print("vt-offboard: interrupted", file=sys.stderr)
        return EXIT_OK
    except TakenOver as exc:
        print(f"vt-offboard: taken over: {exc}; nothing was commanded after", file=sys.stderr)
        return EXIT_TAKEN_OVER
    except ForcedExit as exc:
        print(
            f"vt-offboard: forced exit ({exc}): nothing more sent; the autopilot's "
            "offboard-loss failsafe has the vehicle",
            file=sys.stderr,
        )
        return EXIT_FORCED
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
