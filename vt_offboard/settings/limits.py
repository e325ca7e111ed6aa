"""``[limits]``: the safety supervisor's limits, declared once (:class:`LimitsSettings`).

The group read from the command line and TOML is the object the supervisor applies
(:class:`vt_offboard.supervisor.Supervisor`, which names it ``SafetyLimits``): one list of
fields, one set of defaults and bounds. The field names carry their unit (``fence_xy_m``, as the
flight log's metadata writes them); the options keep their short names (``--fence-xy``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from sitl_mock.declare import setting
from vt_offboard.errors import ConfigError
from vt_offboard.settings.base import Checked


@dataclass(frozen=True)
class LimitsSettings(Checked):
    """The safety supervisor's limits: staleness (s, autopilot clock), the tilt cone (deg from
    vertical), the geofence box (m around the start: ± ``fence_xy_m`` horizontally,
    ``fence_down_m`` below and ``fence_up_m`` above), the largest tracking error (m), the ground
    margin (m above the start that the route must keep, and below which a vehicle that should be
    up is taken to be on the ground) and how long a fallback may last before landing (s).

    Each field is checked on its own (its bounds, :class:`Checked`) when the group is made; the
    ground margin against the fence's height where the limits are applied
    (:meth:`check_relations`)."""

    TITLE: ClassVar[str] = "safety supervisor"

    stale_s: float = setting(0.2, "telemetry older than this is stale", "s", gt=0, le=2)
    tilt_max_deg: float = setting(45.0, "tilt cone: abort to land beyond", "deg", ge=5, le=90)
    fence_xy_m: float = setting(
        15.0,
        "geofence half-width around the start",
        "m",
        gt=0,
        le=10000,
        option="--fence-xy",
        metavar="FENCE_XY",
    )
    fence_up_m: float = setting(
        10.0,
        "geofence height above the start",
        "m",
        gt=0,
        le=10000,
        option="--fence-up",
        metavar="FENCE_UP",
    )
    fence_down_m: float = setting(
        2.0,
        "geofence depth below the start",
        "m",
        gt=0,
        le=10000,
        option="--fence-down",
        metavar="FENCE_DOWN",
    )
    max_error_m: float = setting(
        3.0, "tracking error beyond which the flight aborts to land", "m", gt=0, le=1000
    )
    ground_margin_m: float = setting(
        0.3,
        "the route must stay this far above the start (pre-flight check); below it, a vehicle "
        "that should be up is taken to be on the ground",
        "m",
        gt=0,
        le=100,
    )
    fallback_s: float = setting(
        1.0, "how long a fallback (level, hover thrust) may last before landing", "s", ge=0, le=30
    )

    def check_relations(self) -> None:
        """ConfigError unless the ground margin is below the geofence's height (no room to fly
        between them). Checked where the limits are applied (:class:`~vt_offboard.supervisor
        .Supervisor`, the commands' builders), not per field: each alone is valid, and a group
        built one field at a time must be."""
        if not self.ground_margin_m < self.fence_up_m:
            raise ConfigError(
                f"the ground margin (--ground-margin-m {self.ground_margin_m:g}) must be below "
                f"the geofence's height (--fence-up {self.fence_up_m:g})"
            )
