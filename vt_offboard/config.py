"""Typed settings, the one source of every user-facing option: the command line, the TOML keys and
``--help`` are all generated from the dataclasses of :mod:`vt_offboard.settings`, and validated
by one function.

Each setting is a dataclass field whose metadata (:class:`Meta`, made by :func:`setting`) holds
its help text, unit, option name and bounds; its type annotation says how text and TOML values
are read (``float``, ``int``, ``bool`` (a flag), ``str``, a ``Literal`` (choices), ``tuple[float,
…]`` (``"a,b,c"`` or a TOML list), ``tuple[str, ...]`` (the ``--trajectory NAME [FILE]`` words),
each optionally ``| None``). A command (:class:`SimulateCommand`, :class:`FlyCommand`,
:class:`DemoCommand`, :class:`ReplayCommand`) is a dataclass of setting groups whose default
factories hold the command's own defaults (``fly`` defaults to the ``flight`` preset and
standard gravity).

Precedence: the command line, then the TOML file (``--config``), then the default. Both sources
go through :func:`check_value`, so a bad value is refused with the same message from either
(exit 2, :class:`~vt_offboard.errors.ConfigError`). TOML keys are the field names (or the long
option without its dashes, ``-`` or ``_``), at the top level or in a table named after their
group (``[law]``, ``[flight]``, ``[limits]``, ``[link]``, ``[trajectory]``, ``[demo]``).

The declaration machinery (:func:`setting`, :class:`Meta`, :class:`Setting`, the reading and
checking of values) is :mod:`sitl_mock.declare`, shared with ``sitl-mock``'s command line (the
mock never imports this package); its errors are re-raised here as ConfigError.

The settings live in :mod:`vt_offboard.settings`, one module per job (the shared checks; one
module per group: law, flight, limits, link, trajectory; each command's composite; the command
line and TOML; the builders); this module re-exports every name, so ``from vt_offboard.config
import ...`` stays the one import. Neither imports the command line (:mod:`vt_offboard.cli`
imports them).
"""

from __future__ import annotations

from sitl_mock.declare import Meta, Setting, SettingError, setting, settings_of
from vt_offboard.settings.base import (
    MAX_FLY_S,
    MAX_REPLAY_RATE_HZ,
    MAX_SIMULATE_S,
    Checked,
    check_value,
    from_text,
    from_toml,
    parse_floats,
)
from vt_offboard.settings.build import (
    TRAJECTORIES,
    build_controller,
    build_trajectory,
    check_text_file,
    controller_from_kwargs,
    default_log_dir,
)
from vt_offboard.settings.commands import (
    COMMANDS,
    C,
    Command,
    DemoCommand,
    DemoSettings,
    FlyCommand,
    LiveReplaySettings,
    LiveSettings,
    ReplayCommand,
    ReplaySettings,
    ShadowCommand,
    SimulateCommand,
    SimulateSettings,
    command_settings,
    fly_config,
    groups_of,
)
from vt_offboard.settings.flight import FlightSettings
from vt_offboard.settings.law import Gains, LawSettings
from vt_offboard.settings.limits import LimitsSettings
from vt_offboard.settings.link import LinkSettings
from vt_offboard.settings.shadow import ShadowSettings
from vt_offboard.settings.sources import add_options, from_namespace, from_sources, read_toml
from vt_offboard.settings.trajectory import TrajectorySettings

__all__ = [
    "COMMANDS",
    "MAX_FLY_S",
    "MAX_REPLAY_RATE_HZ",
    "MAX_SIMULATE_S",
    "TRAJECTORIES",
    "C",
    "Checked",
    "Command",
    "DemoCommand",
    "DemoSettings",
    "FlightSettings",
    "FlyCommand",
    "Gains",
    "LawSettings",
    "LimitsSettings",
    "LinkSettings",
    "LiveReplaySettings",
    "LiveSettings",
    "Meta",
    "ReplayCommand",
    "ReplaySettings",
    "Setting",
    "SettingError",
    "ShadowCommand",
    "ShadowSettings",
    "SimulateCommand",
    "SimulateSettings",
    "TrajectorySettings",
    "add_options",
    "build_controller",
    "build_trajectory",
    "check_text_file",
    "check_value",
    "command_settings",
    "controller_from_kwargs",
    "default_log_dir",
    "fly_config",
    "from_namespace",
    "from_sources",
    "from_text",
    "from_toml",
    "groups_of",
    "parse_floats",
    "read_toml",
    "setting",
    "settings_of",
]
