"""Typed, bounded setting declarations: the one machinery from which both command lines
(``vt-offboard``'s :mod:`vt_offboard.config` and ``sitl-mock``'s :mod:`sitl_mock.cli`) make their
options, TOML keys and ``--help``, and check every value the same way.

Each setting is a dataclass field whose metadata (:class:`Meta`, made by :func:`setting`) holds
its help text, unit, option name and bounds; its type annotation says how text and TOML values
are read (``float``, ``int``, ``bool`` (a flag), ``str``, a ``Literal`` (choices), ``tuple[float,
…]`` (``"a,b,c"`` or a TOML list), ``tuple[str, ...]`` (words, ``nargs="+"``), each optionally
``| None``).

It lives here, in the standard library alone, because ``sitl_mock`` never imports
``vt_offboard`` (the mock must not share the bridge's code) while ``vt_offboard`` may import
``sitl_mock`` (``demo`` starts the mock): one copy that both can use, not two that drift. It
imports nothing of ``sitl_mock`` either (tests/unit/test_architecture.py), so it can become a
package of its own once every environment is reinstalled (the editable installs map only the
two packages). Errors are :class:`SettingError`; :mod:`vt_offboard.config` re-raises them as its
``ConfigError``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal


class SettingError(ValueError):
    """A value a setting refuses; the message names the option (or the TOML key)."""


@dataclass(frozen=True)
class Meta:
    """What a setting's field says about itself: help, unit (SI, or ``deg``), its long option
    (default ``--`` + the name with ``-``), aliases, metavar, the interval a number must lie in
    (``low``/``high``, open or closed; numbers are finite unless ``allow_inf``), and how ``--help``
    says a None default (``default_text``)."""

    help: str
    unit: str = ""
    option: str | None = None
    aliases: tuple[str, ...] = ()
    metavar: str | tuple[str, ...] | None = None
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    allow_inf: bool = False
    positional: bool = False
    default_text: str | None = None

    def interval(self) -> str:
        """The interval as a user reads it: ``(0, 100]``, ``[1, ∞)``."""
        lo = "−∞" if self.low is None else _bound(self.low)
        hi = "∞" if self.high is None else _bound(self.high)
        return f"{'(' if self.low_open or self.low is None else '['}{lo}, {hi}" + (
            ")" if self.high_open or self.high is None else "]"
        )


def _bound(x: float) -> str:
    """A bound as a user writes it: ``4294967295``, not ``4.29497e+09``."""
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e10 else f"{x:g}"


def setting(
    default: Any,
    help: str,
    unit: str = "",
    *,
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
    **kw: Any,
) -> Any:
    """A settings field: its default and :class:`Meta` (``gt``/``ge``/``lt``/``le``: bounds)."""
    meta = Meta(
        help=help,
        unit=unit,
        low=gt if gt is not None else ge,
        high=lt if lt is not None else le,
        low_open=gt is not None,
        high_open=lt is not None,
        **kw,
    )
    return field(default=default, metadata={"setting": meta})


@dataclass(frozen=True)
class Setting:
    """One field of a settings group, resolved: its name, type, default and :class:`Meta`."""

    name: str
    kind: str  # "flag", "float", "int", "str", "choice", "floats", "words"
    optional: bool
    default: Any
    meta: Meta
    choices: tuple[str, ...] = ()
    count: int = 0  # for "floats"

    @property
    def option(self) -> str:
        """The long option (``--fence-xy``); the positional's name for a positional."""
        if self.meta.positional:
            return self.name
        return self.meta.option or "--" + self.name.replace("_", "-")

    def toml_keys(self) -> set[str]:
        """The TOML keys that name it (``-`` and ``_`` alike)."""
        names = {self.name, self.option.lstrip("-"), *(a.lstrip("-") for a in self.meta.aliases)}
        return {k.replace("-", "_") for k in names}


def _resolve(cls: type, name: str, hint: Any, f: dataclasses.Field[Any]) -> Setting:
    meta = f.metadata["setting"]
    optional = False
    args = typing.get_args(hint)
    if typing.get_origin(hint) in (typing.Union, types.UnionType) and type(None) in args:
        optional = True
        (hint,) = (a for a in args if a is not type(None))
        args = typing.get_args(hint)
    origin = typing.get_origin(hint)
    if hint is bool:
        return Setting(name, "flag", optional, f.default, meta)
    if hint in (float, int, str):
        return Setting(name, hint.__name__, optional, f.default, meta)
    if origin is Literal:
        return Setting(name, "choice", optional, f.default, meta, choices=tuple(args))
    if origin is tuple and args and args[-1] is Ellipsis:
        return Setting(name, "words", optional, f.default, meta)
    if origin is tuple and all(a is float for a in args):
        return Setting(name, "floats", optional, f.default, meta, count=len(args))
    raise TypeError(f"{cls.__name__}.{name}: no settings kind for {hint!r}")  # a bug, not input


_SETTINGS: dict[type, tuple[Setting, ...]] = {}


def settings_of(cls: type) -> tuple[Setting, ...]:
    """The settings of a group dataclass, in declaration order (resolved once per class)."""
    if cls not in _SETTINGS:
        hints = typing.get_type_hints(cls)
        _SETTINGS[cls] = tuple(
            _resolve(cls, f.name, hints[f.name], f)
            for f in dataclasses.fields(cls)
            if "setting" in f.metadata
        )
    return _SETTINGS[cls]


# -- reading and checking values ------------------------------------------------------------------
def format_value(value: Any) -> str:
    """A value as a user writes it: ``0,0,0`` for a triple, ``1e+06``, ``paper``."""
    if isinstance(value, tuple | list):
        return ",".join(f"{v:g}" if isinstance(v, float) else str(v) for v in value)
    return f"{value:g}" if isinstance(value, float) else str(value)


def check_value(s: Setting, value: Any) -> Any:
    """A typed value checked against its setting (choices, finiteness, interval): the one check
    both the command line and TOML go through. Raises SettingError naming the option."""
    if value is None:
        if not s.optional:
            raise SettingError(f"{s.option} needs a value")
        return None
    if s.kind == "choice" and value not in s.choices:
        raise SettingError(f"{s.option} must be one of {', '.join(s.choices)}, got {value!r}")
    nums: tuple[float, ...] = ()
    if s.kind in ("float", "int"):
        nums = (value,)
    elif s.kind == "floats":
        nums = value
    m = s.meta
    for v in nums:
        finite = isinstance(v, int) or math.isfinite(v)  # an int beyond a float is still finite
        if m.low is not None or m.high is not None:
            inside = (
                (finite or m.allow_inf)
                and (m.low is None or (v > m.low if m.low_open else v >= m.low))
                and (m.high is None or (v < m.high if m.high_open else v <= m.high))
            )
            if not inside:
                unit = f" {m.unit}" if m.unit else ""
                raise SettingError(
                    f"{s.option} must be in {m.interval()}{unit}, got {format_value(v)}"
                )
        elif not (finite or (m.allow_inf and not math.isnan(v))):
            raise SettingError(f"{s.option} must be a finite number, got {format_value(v)}")
    return value


def _float(text: str, where: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise SettingError(f"{where}: expected a number, got {text!r}") from None


def parse_floats(text: str, count: int, what: str) -> tuple[float, ...]:
    """``"a,b,c"`` → floats, exactly ``count`` of them, all finite."""
    try:
        vals = tuple(float(x) for x in text.replace(" ", "").split(","))
    except ValueError as exc:
        raise SettingError(
            f"{what}: expected {count} comma-separated numbers, got {text!r}"
        ) from exc
    if len(vals) != count or not all(math.isfinite(v) for v in vals):
        raise SettingError(f"{what}: expected {count} finite comma-separated numbers, got {text!r}")
    return vals


def from_text(s: Setting, raw: Any) -> Any:
    """The command line's value (a string, the ``nargs`` list, or a flag's True) → its type."""
    where = s.option
    if s.kind == "flag":
        return bool(raw)
    if s.kind == "words":
        return tuple(raw)
    if s.kind == "float":
        return _float(raw, where)
    if s.kind == "int":
        try:
            return int(raw)
        except ValueError:
            raise SettingError(f"{where}: expected a whole number, got {raw!r}") from None
    if s.kind == "floats":
        return parse_floats(raw, s.count, where)
    return str(raw)


def from_toml(s: Setting, value: Any, where: str) -> Any:
    """A TOML value → its setting's type, refusing what the command line could not say:
    flags take booleans only (``arm = "false"`` must not arm), numbers take numbers (not
    booleans, not strings), number lists take a list or the command line's ``"a,b,c"``."""
    if s.kind == "flag":
        if not isinstance(value, bool):
            raise SettingError(f"{where} must be true or false, got {value!r}")
        return value
    if s.kind == "words":
        items = [value] if isinstance(value, str) else value
        if not (isinstance(items, list) and items and all(isinstance(v, str) for v in items)):
            raise SettingError(f'{where} must be a name or ["name", "FILE"], got {value!r}')
        return tuple(items)
    if s.kind in ("float", "int"):
        what = "number" if s.kind == "float" else "whole number"
        if isinstance(value, str):
            raise SettingError(f"{where}: expected a {what}, got the string {value!r}")
        ok = isinstance(value, int) or (s.kind == "float" and isinstance(value, float))
        if isinstance(value, bool) or not ok:
            raise SettingError(f"{where}: expected a {what}, got {value!r}")
        return float(value) if s.kind == "float" else int(value)
    if s.kind == "floats":
        if isinstance(value, str):
            return parse_floats(value, s.count, where)
        if not isinstance(value, list):
            like = s.meta.metavar or ",".join(["X"] * s.count)
            raise SettingError(
                f"{where}: expected text like {like!r} or a list of {s.count} numbers, "
                f"got {value!r}"
            )
        if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value):
            raise SettingError(f"{where}: expected numbers, got {value!r}")
        if len(value) != s.count:
            raise SettingError(f"{where}: expected {s.count} numbers, got {len(value)}")
        return tuple(float(v) for v in value)
    if not isinstance(value, str):
        raise SettingError(f"{where}: expected text, got {value!r}")
    return value


class Checked:
    """A settings group checks every field on construction (:func:`check_value`), so a group
    built in code is held to the same rules as one read from the command line or TOML."""

    def __post_init__(self) -> None:
        for s in settings_of(type(self)):
            check_value(s, getattr(self, s.name))


# -- argparse, generated --------------------------------------------------------------------------
def help_text(s: Setting, text: str, default: Any, default_text: str | None = None) -> str:
    """An option's help: ``text``, then its unit and the default a user would write (a None
    default: ``default_text``, else the setting's own, else nothing)."""
    notes = [s.meta.unit] if s.meta.unit else []
    if s.meta.low is not None or s.meta.high is not None:
        notes.append(f"in {s.meta.interval()}")  # the bounds check_value holds it to
    said = default_text or s.meta.default_text
    if s.kind == "flag":
        if default:
            notes.append("default: on")
    elif default not in (None, ""):
        notes.append(f"default: {format_value(default)}")
    elif said:
        notes.append(f"default: {said}")
    return text + (f" ({'; '.join(notes)})" if notes else "")


def add_option(group: Any, s: Setting, help: str, default: Any) -> None:
    """One setting's option on an argparse parser or group. Its value stays raw text here
    (``default=SUPPRESS``: absent unless given), read and checked later (:func:`from_text`,
    :func:`check_value`), so that the command line and TOML share one check."""
    if s.meta.positional:
        group.add_argument(s.name, help=help)
        return
    kw: dict[str, Any] = {"help": help, "default": argparse.SUPPRESS}
    if s.kind == "flag":  # a flag that is on by default has its --no- form
        kw["action"] = argparse.BooleanOptionalAction if default else "store_true"
    else:
        kw["metavar"] = s.meta.metavar or (
            "{" + ",".join(s.choices) + "}" if s.kind == "choice" else None
        )
        if s.kind == "words":
            kw["nargs"] = "+"
    group.add_argument(s.option, *s.meta.aliases, dest=s.name, **kw)


def add_group_options(ap: argparse.ArgumentParser, cls: type) -> None:
    """Every setting of one group dataclass as an option of ``ap``, with its help."""
    for s in settings_of(cls):
        add_option(ap, s, help_text(s, s.meta.help, s.default), s.default)


def group_from_sources(
    cls: type[Any],
    given: Mapping[str, Any],
    toml: Mapping[str, Any] | None = None,
    toml_path: str = "settings",
) -> Any:
    """One group's settings: each value from the command line (``given``: setting name → raw
    argparse value), else from the flat TOML table, else the default; each read and checked."""
    settings = settings_of(cls)
    keys = {k: s for s in settings for k in s.toml_keys()}
    values: dict[str, Any] = {}
    for key, value in (toml or {}).items():
        s = keys.get(key.replace("-", "_"))
        where = f"{toml_path}: {key}"
        if s is None:
            raise SettingError(f"{toml_path}: unknown setting {key!r}")
        try:
            values[s.name] = check_value(s, from_toml(s, value, where))
        except SettingError as exc:
            msg = str(exc)
            raise SettingError(msg if msg.startswith(where) else f"{where}: {msg}") from None
    for s in settings:
        if s.name in given:
            values[s.name] = check_value(s, from_text(s, given[s.name]))
    return cls(**values)
