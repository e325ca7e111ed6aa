"""``[shadow]``: what only ``vt-offboard shadow`` has (:class:`ShadowSettings`): the rate it asks
for the autopilot's targets and how it reads the reference's derivatives."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Literal

from sitl_mock.declare import setting
from vt_offboard.settings.base import Checked


@dataclass(frozen=True)
class ShadowSettings(Checked):
    """What only ``shadow`` has (:class:`vt_offboard.shadow.ShadowConfig`)."""

    TITLE: ClassVar[str] = "shadow"

    target_hz: float = setting(
        50.0,
        "rate asked for the autopilot's ATTITUDE_TARGET and POSITION_TARGET_LOCAL_NED (PX4 "
        "sends ATTITUDE_TARGET at ~10 Hz on its onboard link unless asked)",
        "Hz",
        ge=1,
        le=500,
    )
    setpoint_derivatives: Literal["auto", "message", "fit"] = setting(
        "auto",
        "the reference's velocity and acceleration: 'message' the setpoint's fields where its "
        "type_mask gives them, 'fit' a least-squares quadratic through the last "
        "--fit-window-s of setpoints; 'auto': fit for PX4 (its fields are its loops' outputs, "
        "not the reference's derivatives), message otherwise",
    )
    fit_window_s: float = setting(
        0.3, "window of the setpoint fit (at least 3 setpoints wide)", "s", gt=0.01, le=5
    )
