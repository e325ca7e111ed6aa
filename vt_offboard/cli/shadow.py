"""``vt-offboard shadow`` (issue 21; the run is :mod:`vt_offboard.shadow`): the law beside an
autopilot that flies itself, commanding nothing; its summary printed, also when the link failed.
``vt-offboard shadow --connect URL --duration S --log DIR`` is called by checks outside the
repository: its options stay as they are."""

from __future__ import annotations

import argparse
from typing import Any

from vt_offboard.cli.common import (
    EXIT_OK,
    _add_config_option,
    _add_talk_options,
    _settings,
    _warn_ignored,
)
from vt_offboard.config import ShadowCommand, add_options, controller_from_kwargs
from vt_offboard.stop import StopRequest


def add_parser(sub: Any) -> None:
    """``shadow``'s subcommand, its options generated from the settings."""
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
