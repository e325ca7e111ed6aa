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

One module per command (:mod:`~vt_offboard.cli.simulate`, :mod:`~vt_offboard.cli.fly`,
:mod:`~vt_offboard.cli.demo`, :mod:`~vt_offboard.cli.replay`, :mod:`~vt_offboard.cli.shadow`;
``campaign``'s is :mod:`vt_offboard.campaign.cli`), each with its subparser and its run; what they
share is :mod:`~vt_offboard.cli.common` and the parser :mod:`~vt_offboard.cli.parser`. This
module is the dispatch and the one mapping of errors to exit codes (:func:`main`); it re-exports
the names the single ``cli.py`` had.
"""

from __future__ import annotations

import logging
import sys
from collections.abc import Sequence

from vt_offboard.cli.common import (
    EXIT_ABORTED,
    EXIT_CONFIG,
    EXIT_ERROR,
    EXIT_INADMISSIBLE,
    EXIT_LINK,
    EXIT_OK,
    EXIT_REFUSED,
    EXIT_TAKEN_OVER,
    _add_config_option,
    _add_talk_options,
    _any_settings,
    _apply_realtime,
    _fly_config,
    _law_settings,
    _output_dir,
    _settings,
    _trajectory_settings,
    _warn_ignored,
    law_options_given,
    log,
)
from vt_offboard.cli.demo import _cmd_demo
from vt_offboard.cli.fly import (
    _after_flight,
    _close_status,
    _cmd_fly,
    _print_dry_run,
    _print_link_security,
    _print_report,
    _run_bridge,
    _start_live,
    _StatusLine,
)
from vt_offboard.cli.parser import _parser
from vt_offboard.cli.replay import _cmd_replay
from vt_offboard.cli.shadow import _cmd_shadow
from vt_offboard.cli.simulate import (
    RUN_COLUMNS,
    _check_simulation,
    _cmd_simulate,
    write_run_csv,
    write_sim_log,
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
from vt_offboard.stop import EXIT_FORCED, StopRequest, handling_stop_signals

__all__ = [
    "EXIT_ABORTED",
    "EXIT_CONFIG",
    "EXIT_ERROR",
    "EXIT_FORCED",
    "EXIT_INADMISSIBLE",
    "EXIT_LINK",
    "EXIT_OK",
    "EXIT_REFUSED",
    "EXIT_TAKEN_OVER",
    "RUN_COLUMNS",
    "_StatusLine",
    "_add_config_option",
    "_add_talk_options",
    "_after_flight",
    "_any_settings",
    "_apply_realtime",
    "_check_simulation",
    "_close_status",
    "_cmd_demo",
    "_cmd_fly",
    "_cmd_replay",
    "_cmd_shadow",
    "_cmd_simulate",
    "_fly_config",
    "_law_settings",
    "_output_dir",
    "_parser",
    "_print_dry_run",
    "_print_link_security",
    "_print_report",
    "_run_bridge",
    "_settings",
    "_start_live",
    "_trajectory_settings",
    "_warn_ignored",
    "law_options_given",
    "log",
    "main",
    "write_run_csv",
    "write_sim_log",
]


def _say_on_stderr(text: str) -> None:
    """A stop request acknowledged at once (the console script has its own, in
    :mod:`vt_offboard.entry`, which must not import this package before its handlers)."""
    print(text, file=sys.stderr, flush=True)


def main(argv: Sequence[str] | None = None, stop: StopRequest | None = None) -> int:
    """Entry point (the console script is :func:`vt_offboard.entry.main`, which installs the
    stop handlers first). ``stop``: the stop requests to honour; None: this call installs its
    own handlers for SIGINT, SIGTERM and SIGHUP (main thread only) for its duration."""
    if stop is None:
        own = StopRequest(_say_on_stderr)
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
