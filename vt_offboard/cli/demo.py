"""``vt-offboard demo``: the built-in mock autopilot in its own process, ``fly`` against it over
UDP, then the plots."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
from typing import Any

from vt_offboard.cli.common import (
    EXIT_OK,
    _add_config_option,
    _add_talk_options,
    _apply_realtime,
    _settings,
)
from vt_offboard.cli.fly import _print_report, _run_bridge
from vt_offboard.config import DemoCommand, add_options
from vt_offboard.errors import LinkError
from vt_offboard.stop import StopRequest


def add_parser(sub: Any) -> None:
    """``demo``'s subcommand, its options generated from the settings."""
    demo = sub.add_parser(
        "demo",
        help="start the built-in mock autopilot, fly the paper trajectory against it, plot it",
        description="Start sitl_mock in its own process (PX4 flavour by default), fly the route "
        "over real UDP sockets exactly as 'fly' would against PX4 SITL, then plot the flight.",
    )
    add_options(demo, DemoCommand)
    _add_config_option(demo)
    _add_talk_options(demo, quiet=False)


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
