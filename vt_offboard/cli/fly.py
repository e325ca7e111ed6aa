"""``vt-offboard fly``: the bridge against any MAVLink autopilot; its report, the dry run's
summary, the live status line and the plots after the flight (also ``demo``'s)."""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
from pathlib import Path
from typing import Any

from vt_offboard.cli.common import (
    EXIT_OK,
    _add_config_option,
    _add_talk_options,
    _apply_realtime,
    _settings,
    _warn_ignored,
)
from vt_offboard.config import DemoCommand, FlyCommand, add_options, controller_from_kwargs
from vt_offboard.errors import ForcedExit, TakenOver
from vt_offboard.stop import StopRequest


def add_parser(sub: Any) -> None:
    """``fly``'s subcommand, its options generated from the settings."""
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


def _print_report(rep: Any) -> None:
    print(f"flight {(rep.outcome or 'ended').replace('_', ' ')}: {rep.reason}")
    if not rep.cycles:
        return
    print(
        f"  cycles {rep.cycles} ({rep.output_rate_hz:.0f} Hz), "
        f"fallback cycles {rep.fallback_cycles}, held {rep.held_cycles}, "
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
