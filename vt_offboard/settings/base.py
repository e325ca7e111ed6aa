"""What every settings group shares: :class:`Checked` (a group checks its fields when it is
made), the shared declaration machinery's reading and checking (:mod:`sitl_mock.declare`) with
its errors as :class:`~vt_offboard.errors.ConfigError` (exit 2), and the bounds several groups
use."""

from __future__ import annotations

import contextlib
import dataclasses
import numbers
import typing
from collections.abc import Iterator
from typing import Any

from sitl_mock import declare as _declare
from sitl_mock.declare import Setting, SettingError, settings_of
from vt_offboard.errors import ConfigError

if typing.TYPE_CHECKING:
    pass


#: the longest simulation (s of simulated time): 720 000 RK4 steps at the default 5 ms
MAX_SIMULATE_S = 3600.0
#: the longest flight (s): far beyond any battery; the log's space check bounds it further
MAX_FLY_S = 86400.0
#: the highest replay resampling rate (Hz)
MAX_REPLAY_RATE_HZ = 1000.0


# -- the declarations (sitl_mock.declare: shared with the mock's command line) -------------------
@contextlib.contextmanager
def _as_config_error() -> Iterator[None]:
    """The shared machinery's SettingError as this package's ConfigError (exit 2)."""
    try:
        yield
    except SettingError as exc:
        raise ConfigError(str(exc)) from None


def check_value(s: Setting, value: Any) -> Any:
    """A typed value checked against its setting (:func:`sitl_mock.declare.check_value`)."""
    with _as_config_error():
        return _declare.check_value(s, value)


def parse_floats(text: str, count: int, what: str) -> tuple[float, ...]:
    """``"a,b,c"`` → floats, exactly ``count`` of them, all finite."""
    with _as_config_error():
        return _declare.parse_floats(text, count, what)


def from_text(s: Setting, raw: Any) -> Any:
    """The command line's value → its type (:func:`sitl_mock.declare.from_text`)."""
    with _as_config_error():
        return _declare.from_text(s, raw)


def from_toml(s: Setting, value: Any, where: str) -> Any:
    """A TOML value → its setting's type (:func:`sitl_mock.declare.from_toml`)."""
    with _as_config_error():
        return _declare.from_toml(s, value, where)


# -- the setting groups ---------------------------------------------------------------------------
def declared(group: type, name: str, **changes: Any) -> Any:
    """``group``'s declaration of field ``name`` as a field of another group or runtime object:
    the same default, help, unit, option name (so an error names the option the user writes)
    and bounds, but for ``changes`` (``default``, or a field of :class:`~sitl_mock.declare.Meta`).
    One declaration, however many objects carry the value."""
    f = {f.name: f for f in dataclasses.fields(group)}[name]
    default = changes.pop("default", f.default)
    meta = f.metadata["setting"]
    if meta.option is None and "option" not in changes:
        changes["option"] = "--" + name.replace("_", "-")
    meta = dataclasses.replace(meta, **changes)
    return dataclasses.field(default=default, metadata={"setting": meta})


class Checked:
    """A settings group checks every field on construction (:func:`check_value`), so a group
    built in code is held to the same rules as one read from the command line or TOML; a group
    built in code must also give numbers where numbers are declared (the command line's and
    TOML's values are read into their types first): ``True`` or ``"1"`` for a limit is refused,
    not compared."""

    def __post_init__(self) -> None:
        for s in settings_of(type(self)):
            value = getattr(self, s.name)
            _check_numbers(s, value)
            check_value(s, value)


def _check_numbers(s: Setting, value: Any) -> None:
    """ConfigError unless a number setting holds a number (not a bool), a number list numbers."""
    if value is None or s.kind not in ("float", "int", "floats"):
        return
    want: type = numbers.Integral if s.kind == "int" else numbers.Real
    items = value if s.kind == "floats" and isinstance(value, tuple | list) else (value,)
    if s.kind == "floats" and len(items) != s.count:
        raise ConfigError(f"{s.option} must be {s.count} numbers, got {value!r}")
    for v in items:
        if isinstance(v, bool) or not isinstance(v, want):
            what = "a whole number" if s.kind == "int" else "a number"
            raise ConfigError(f"{s.option} must be {what}, got {value!r}")
