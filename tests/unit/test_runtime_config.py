"""Issue 22 item 2: the bridge's runtime objects (:class:`FlyConfig`, :class:`ShadowConfig`) are
the declared settings, not a second list: each field an option sets refuses what that option
refuses, at the option's documented bounds (``fly --help``: ``--rate-hz`` 20..500, ``--duration``
(0, 86400] s, ``--hover-thrust`` (0.05, 0.95), …), with the error naming the option."""

from __future__ import annotations

import math
from typing import Any

import pytest

from vt_offboard.config import FlightSettings, FlyCommand, LinkSettings
from vt_offboard.errors import ConfigError
from vt_offboard.fly_config import FlyConfig
from vt_offboard.shadow import ShadowConfig

#: (field, the option that sets it, values just inside its documented bounds, just outside)
BOUNDS: list[tuple[str, str, tuple[Any, ...], tuple[Any, ...]]] = [
    ("rate_hz", "--rate-hz", (20.0, 500.0), (19.99, 500.01, math.nan)),
    ("duration_s", "--duration", (0.01, 86400.0), (0.0, 86400.5, math.inf)),
    ("hover_thrust", "--hover-thrust", (0.051, 0.949, None), (0.05, 0.95)),
    ("discover_timeout_s", "--heartbeat-wait-s", (0.1, 3600.0), (0.0, 3601.0)),
    ("link_bytes_per_s", "--link-bytes-per-s", (100.0, None), (99.0, 2e9)),
    ("autopilot", "--autopilot", ("px4", "ardupilot", "auto"), ("apm",)),
    # fly sets the position wait from --wait-ready-s, whose 0 means "ready at once"
    ("position_timeout_s", "--wait-ready-s", (0.0, 3600.0), (-1.0, 3601.0)),
]


#: every runtime object with each field it has (shadow plans no link: no link_bytes_per_s)
CASES = [(cls, *b) for cls in (FlyConfig, ShadowConfig) for b in BOUNDS if hasattr(cls(), b[0])]


@pytest.mark.parametrize(
    ("cls", "name", "option", "good", "bad"),
    CASES,
    ids=[f"{c[0].__name__}-{c[1]}" for c in CASES],
)
def test_each_field_holds_its_options_bounds(
    cls: type, name: str, option: str, good: tuple[Any, ...], bad: tuple[Any, ...]
) -> None:
    for v in good:
        assert getattr(cls(**{name: v}), name) == v
    for v in bad:
        with pytest.raises(ConfigError, match=f"^{option} "):
            cls(**{name: v})


def test_the_defaults_are_the_options_defaults() -> None:
    """What a FlyConfig made in code flies is what ``fly`` with no options flies."""
    built = FlyCommand().fly_config()
    code = FlyConfig()
    for name in ("connect", "autopilot", "duration_s", "rate_hz", "arm", "on_exit", "lockstep"):
        assert getattr(code, name) == getattr(built, name), name
    assert code.discover_timeout_s == LinkSettings().heartbeat_wait_s == 10.0
    assert FlightSettings().rate_hz == 100.0  # the default fly --help states


def test_wait_ready_0_builds_a_flight() -> None:
    """``fly --wait-ready-s 0`` (the vehicle must be ready at once) was refused as
    "position_timeout_s must be in (0, 3600]": an option's bound the runtime object contradicted."""
    cfg = FlyCommand(flight=FlightSettings(wait_ready_s=0.0)).fly_config()
    assert cfg.position_timeout_s == 0.0 and cfg.wait_ready_s == 0.0


def test_internal_fields_are_named_as_fields() -> None:
    """A field no option sets names itself, not an option a user cannot find in --help."""
    with pytest.raises(ConfigError, match=r"^heartbeat_timeout_s must be in"):
        FlyConfig(heartbeat_timeout_s=0.0)
    with pytest.raises(ConfigError, match=r"^system_id must be in"):
        FlyConfig(system_id=0)
    with pytest.raises(ConfigError, match=r"^system_id must be a whole number"):
        ShadowConfig(system_id=1.5)  # type: ignore[arg-type]


def test_shadow_still_refuses_setup_signing() -> None:
    from vt_offboard.mavlink.signing import LinkSecurity

    with pytest.raises(ConfigError, match="SETUP_SIGNING"):
        ShadowConfig(security=LinkSecurity(signing_key=bytes(range(1, 33)), setup_signing=True))
