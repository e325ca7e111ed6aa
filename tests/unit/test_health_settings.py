"""The health gates' settings (FlightSettings, issue 20 item 3): the defaults the issue names,
the command line's names, the gates each --skip-*-check skips, and the one-line refusal of a
land level not below the start level."""

from __future__ import annotations

import pytest

from vt_offboard.config import FlightSettings, FlyCommand, from_sources
from vt_offboard.errors import ConfigError
from vt_offboard.mavlink.health import HealthOptions


def test_defaults() -> None:
    f = FlyCommand().flight
    assert (f.min_battery_pct, f.land_battery_pct, f.wait_ready_s) == (30.0, 20.0, 60.0)
    assert f.health_options() == HealthOptions(30.0, 20.0, 1.0, frozenset())


def test_the_command_line_reaches_the_health_options() -> None:
    given = {
        "min_battery_pct": "45",
        "land_battery_pct": "25.5",
        "skip_gps_check": True,
        "skip_sensors_check": True,
    }
    opts = from_sources(FlyCommand, given).flight.health_options()
    assert opts == HealthOptions(45.0, 25.5, 1.0, frozenset({"gps", "sensors"}))
    every = FlightSettings(
        skip_sensors_check=True,
        skip_battery_check=True,
        skip_gps_check=True,
        skip_estimator_check=True,
    )
    assert every.health_options().skip == {"sensors", "battery", "gps", "estimator"}


def test_a_land_level_not_below_the_start_level_is_one_line() -> None:
    f = FlightSettings(min_battery_pct=25.0, land_battery_pct=25.0)
    with pytest.raises(ConfigError) as err:
        f.health_options()
    assert str(err.value) == "--land-battery-pct (25) must be below --min-battery-pct (25)"
    # with the battery not checked the two levels say nothing
    skipped = FlightSettings(min_battery_pct=25.0, land_battery_pct=25.0, skip_battery_check=True)
    assert skipped.health_options().skip == {"battery"}


def test_out_of_range_is_refused_where_declared() -> None:
    too_high = r"^--min-battery-pct must be in \[0, 100\] percent, got 101"
    with pytest.raises(ConfigError, match=too_high):
        FlightSettings(min_battery_pct=101.0)
    with pytest.raises(ConfigError, match=r"^--wait-ready-s must be in \[0, 3600\] s, got -1"):
        FlightSettings(wait_ready_s=-1.0)
