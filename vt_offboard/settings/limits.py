"""``[limits]``: the safety supervisor's limits (:class:`LimitsSettings`,
:class:`vt_offboard.supervisor.SafetyLimits`)."""

from __future__ import annotations

import typing
from dataclasses import dataclass
from typing import ClassVar

from sitl_mock.declare import setting
from vt_offboard.settings.base import Checked

if typing.TYPE_CHECKING:
    from vt_offboard.supervisor import SafetyLimits


@dataclass(frozen=True)
class LimitsSettings(Checked):
    """The safety supervisor's limits (:class:`vt_offboard.supervisor.SafetyLimits`)."""

    TITLE: ClassVar[str] = "safety supervisor"

    stale_s: float = setting(0.2, "telemetry older than this is stale", "s", gt=0, le=2)
    tilt_max_deg: float = setting(45.0, "tilt cone: abort to land beyond", "deg", ge=5, le=90)
    fence_xy: float = setting(15.0, "geofence half-width around the start", "m", gt=0, le=10000)
    fence_up: float = setting(10.0, "geofence height above the start", "m", gt=0, le=10000)
    fence_down: float = setting(2.0, "geofence depth below the start", "m", gt=0, le=10000)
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

    def safety_limits(self) -> SafetyLimits:
        """The :class:`~vt_offboard.supervisor.SafetyLimits` (which checks the relations)."""
        from vt_offboard.supervisor import SafetyLimits  # noqa: PLC0415

        return SafetyLimits(
            stale_s=self.stale_s,
            tilt_max_deg=self.tilt_max_deg,
            fence_xy_m=self.fence_xy,
            fence_up_m=self.fence_up,
            fence_down_m=self.fence_down,
            max_error_m=self.max_error_m,
            ground_margin_m=self.ground_margin_m,
            fallback_s=self.fallback_s,
        )
