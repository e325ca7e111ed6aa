"""The mock autopilot's parameters: PX4/ArduPilot names, types and ranges, settable over MAVLink."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class ParamSpec:
    """A parameter: default, whether it is an integer (MAV_PARAM_TYPE_INT32) and its range."""

    default: float
    is_int: bool
    lo: float
    hi: float
    doc: str


PX4_PARAMS: dict[str, ParamSpec] = {
    "MPC_THR_HOVER": ParamSpec(
        0.5,
        False,
        0.1,
        0.8,
        "hover thrust (normalised): PX4's default 0.5, not the vehicle's (MockConfig."
        "hover_param_exact sets the true value)",
    ),
    "COM_OF_LOSS_T": ParamSpec(1.0, False, 0.0, 60.0, "offboard loss timeout (s)"),
    "COM_OBL_RC_ACT": ParamSpec(
        0,
        True,
        0,
        7,
        "offboard loss action, PX4 v1.16's default 0: 0 Position / 1 Altitude (with no RC, as "
        "PX4 SIH does: POSCTL reported, in failsafe, descending to land), 4 Land, 5 Hold "
        "(others: Hold)",
    ),
    "COM_DISARM_PRFLT": ParamSpec(
        10.0, False, -1.0, 20.0, "auto-disarm if no takeoff within (s); < 0 off"
    ),
    "COM_DISARM_LAND": ParamSpec(2.0, False, -1.0, 20.0, "auto-disarm after landing (s); < 0 off"),
    "MPC_LAND_SPEED": ParamSpec(0.7, False, 0.2, 3.0, "landing descent speed (m/s)"),
    "MIS_TAKEOFF_ALT": ParamSpec(2.5, False, 0.5, 50.0, "takeoff altitude (m)"),
    "MOCK_PREARM_FAIL": ParamSpec(0, True, 0, 1, "1: every pre-arm check fails (tests)"),
    "MOCK_EKF_INIT_S": ParamSpec(
        1.0, False, 0.0, 30.0, "time after boot before a position estimate exists (s)"
    ),
}

ARDUPILOT_PARAMS: dict[str, ParamSpec] = {
    "MOT_THST_HOVER": ParamSpec(0.35, False, 0.125, 0.6875, "hover thrust (normalised)"),
    "GUID_OPTIONS": ParamSpec(
        0, True, 0, 65535, "bit 3 (8): SET_ATTITUDE_TARGET thrust is thrust, not climb rate"
    ),
    "GUID_TIMEOUT": ParamSpec(3.0, False, 0.1, 5.0, "guided attitude/rate setpoint timeout (s)"),
    "WPNAV_SPEED_UP": ParamSpec(250.0, False, 10.0, 1000.0, "climb rate at thrust = 1 (cm/s)"),
    "WPNAV_SPEED_DN": ParamSpec(150.0, False, 10.0, 500.0, "descent rate at thrust = 0 (cm/s)"),
    "LAND_SPEED": ParamSpec(50.0, False, 30.0, 200.0, "final landing speed (cm/s)"),
    "DISARM_DELAY": ParamSpec(10, True, 0, 127, "auto-disarm on the ground after (s)"),
    "MOCK_PREARM_FAIL": ParamSpec(0, True, 0, 1, "1: every pre-arm check fails (tests)"),
    "MOCK_EKF_INIT_S": ParamSpec(
        1.0, False, 0.0, 30.0, "time after boot before a position estimate exists (s)"
    ),
}


class ParamStore:
    """Named values with their specs; ``set`` validates and returns a reason on refusal."""

    def __init__(self, specs: dict[str, ParamSpec]) -> None:
        self.specs = specs
        self.values = {k: float(s.default) for k, s in specs.items()}
        self.names = list(specs)

    def __getitem__(self, name: str) -> float:
        return self.values[name]

    def set(self, name: str, value: float) -> str | None:
        """Set a value; returns None, or why it was refused (the value is then unchanged)."""
        spec = self.specs.get(name)
        if spec is None:
            return f"unknown parameter {name}"
        if not math.isfinite(value):
            return f"{name}: value must be finite"
        if not spec.lo <= value <= spec.hi:
            return f"{name}: {value:g} outside [{spec.lo:g}, {spec.hi:g}]"
        self.values[name] = float(round(value)) if spec.is_int else float(value)
        return None
