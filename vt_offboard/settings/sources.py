"""A command's settings from its sources: the ``argparse`` options generated from the
declarations (:func:`add_options`), the TOML file (:func:`read_toml`), and the two merged and
checked (:func:`from_sources`, :func:`from_namespace`). Precedence: the command line, then the
TOML file, then the default."""

from __future__ import annotations

import argparse
import dataclasses
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from sitl_mock import declare as _declare
from sitl_mock.declare import Setting
from vt_offboard.control.presets import EXTENSIONS
from vt_offboard.errors import ConfigError
from vt_offboard.settings.base import check_value, from_text, from_toml
from vt_offboard.settings.commands import COMMANDS, C, Command, command_settings, groups_of

if typing.TYPE_CHECKING:
    pass


# -- argparse and TOML, generated -----------------------------------------------------------------
def _shown_default(command: Any, section: str, s: Setting) -> Any:
    """The default a command applies: the setting's, or, for a value left to the law preset
    (None), the preset's, so that ``fly --help`` shows the ``flight`` preset's numbers."""
    value = getattr(getattr(command, section), s.name)
    if value is not None or not hasattr(command, "law"):
        return value
    if section == "law":
        return command.law.preset_value(s.name)
    if s.name in EXTENSIONS[command.law.preset]:
        return EXTENSIONS[command.law.preset][s.name]
    return None


def add_options(ap: argparse.ArgumentParser, cmd_cls: type) -> None:
    """The command's options, one per setting, grouped by section, with the command's help text
    (``HELP``), the default it applies and, for a None default, what it says (``DEFAULT_TEXT``).
    Values stay raw text (:func:`sitl_mock.declare.add_option`) and are read and checked by
    :func:`from_namespace`, so that the command line and TOML share one check."""
    groups: dict[str, Any] = {}
    command = cmd_cls()
    texts: Mapping[str, str] = getattr(cmd_cls, "DEFAULT_TEXT", {})
    for section, settings in command_settings(cmd_cls).items():
        title = groups_of(cmd_cls)[section].TITLE.format(  # type: ignore[attr-defined]
            preset=command.law.preset if section == "law" else ""
        )
        if title not in groups:
            groups[title] = ap.add_argument_group(title) if title else ap
        for s in settings:
            text: str = cmd_cls.HELP.get(s.name, s.meta.help)  # type: ignore[attr-defined]
            shown = _shown_default(command, section, s)
            help_ = _declare.help_text(s, text, shown, texts.get(s.name))
            _declare.add_option(groups[title], s, help_, getattr(getattr(command, section), s.name))


def _toml_keys(cmd_cls: type) -> dict[str, dict[str, Setting]]:
    out: dict[str, dict[str, Setting]] = {}
    for section, settings in command_settings(cmd_cls).items():
        out[section] = {k: s for s in settings for k in s.toml_keys()}
    return out


def read_toml(path: str) -> dict[str, Any]:
    """A TOML file's table (ConfigError when it cannot be read or parsed)."""
    import tomllib  # noqa: PLC0415

    try:
        return tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read {path}: {exc}") from exc


def from_sources(
    cmd_cls: type[C],
    given: Mapping[str, Any],
    toml: Mapping[str, Any] | None = None,
    toml_path: str = "settings",
) -> C:
    """The command's settings: each value from the command line (``given``: setting name →
    raw argparse value), else from the TOML table, else the default; each read and checked
    (:func:`check_value`), then the groups built (their own relations checked there)."""
    command = cmd_cls.NAME
    per_section = command_settings(cmd_cls)
    by_name = {s.name: (sec, s) for sec, ss in per_section.items() for s in ss}
    values: dict[str, dict[str, Any]] = {sec: {} for sec in per_section}
    keys = _toml_keys(cmd_cls)

    def take(section: str, key: str, value: Any, where: str) -> None:
        s = keys[section][key]
        try:
            values[section][s.name] = check_value(s, from_toml(s, value, where))
        except ConfigError as exc:
            msg = str(exc)
            raise ConfigError(msg if msg.startswith(where) else f"{where}: {msg}") from None

    for key, value in (toml or {}).items():
        k = key.replace("-", "_")
        if k in per_section and isinstance(value, dict):
            for sub, v in value.items():
                if sub.replace("-", "_") not in keys[k]:
                    raise ConfigError(
                        f"{toml_path}: unknown setting {sub!r} in [{k}] for '{command}'"
                    )
                take(k, sub.replace("-", "_"), v, f"{toml_path}: [{k}] {sub}")
            continue
        section = next((sec for sec in keys if k in keys[sec]), None)
        if section is None:
            raise ConfigError(f"{toml_path}: unknown setting {key!r} for '{command}'")
        take(section, k, value, f"{toml_path}: {key}")
    for name, raw in given.items():
        if name not in by_name:
            continue  # not a setting (the command, --config, a CLI-only option)
        section, s = by_name[name]
        values[section][name] = check_value(s, from_text(s, raw))
    defaults = cmd_cls()
    return cmd_cls(
        **{sec: dataclasses.replace(getattr(defaults, sec), **vals) for sec, vals in values.items()}
    )


def from_namespace(
    args: argparse.Namespace, toml: Mapping[str, Any] | None = None, toml_path: str = "settings"
) -> Command:
    """The settings of ``args.command`` from a namespace of :func:`add_options`' parser."""
    command: Any = COMMANDS[args.command]  # one of the four: from_sources is generic over them
    result: Command = from_sources(command, vars(args), toml, toml_path)
    return result
