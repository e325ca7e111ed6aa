"""What every ``vt-offboard`` command shares: the exit codes, the talk and ``--config`` options,
the typed settings of a parsed command line (and their thin views), the output directory, the
warning for an option that does not apply, the ``--realtime`` priority."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path
from typing import Any, TypeVar

from vt_offboard.config import (
    Command,
    DemoCommand,
    FlyCommand,
    ReplayCommand,
    ShadowCommand,
    SimulateCommand,
    TrajectorySettings,
    from_namespace,
    from_sources,
    read_toml,
)
from vt_offboard.errors import ConfigError

__all__ = [
    "EXIT_ABORTED",
    "EXIT_CONFIG",
    "EXIT_ERROR",
    "EXIT_INADMISSIBLE",
    "EXIT_LINK",
    "EXIT_OK",
    "EXIT_REFUSED",
    "EXIT_TAKEN_OVER",
    "law_options_given",
]

EXIT_OK, EXIT_ERROR, EXIT_CONFIG, EXIT_INADMISSIBLE = 0, 1, 2, 3


EXIT_LINK, EXIT_REFUSED, EXIT_ABORTED, EXIT_TAKEN_OVER = 4, 5, 6, 7


log = logging.getLogger("vt_offboard")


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


def _add_config_option(ap: argparse.ArgumentParser) -> None:
    ap.add_argument(
        "--config",
        metavar="FILE.toml",
        help="settings file: the long options as keys (e.g. duration = 20, gains_xy = "
        '"0.5,0.5,0.5,0.5" or [0.5, 0.5, 0.5, 0.5]), at the top level or in a table per group '
        "([flight], [limits], [law], [trajectory], [link], [demo]); the command line "
        "overrides it",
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


def _apply_realtime(realtime: bool) -> None:
    if not realtime:
        return
    from vt_offboard.realtime import raise_priority  # noqa: PLC0415

    raised, what = raise_priority()
    if raised:
        logging.getLogger("vt_offboard").info("realtime: %s", what)
    else:
        logging.getLogger("vt_offboard").warning("--realtime not permitted here (%s)", what)
