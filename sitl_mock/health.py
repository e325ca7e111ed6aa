"""The health the mock reports, and how it fails on demand (:class:`HealthFaults`): the battery
(PX4's thresholds, a 4S pack's voltage, each flavour's rounding), the GPS fix, and the
estimator's flags (EKF2's and EKF3's). Pure functions of the options and the simulated time,
used by the encoders (:mod:`sitl_mock.encoders`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.autopilot import Autopilot
from sitl_mock.modes import Flavour

M = mavlink

#: PX4's battery thresholds (BAT_LOW_THR, BAT_CRIT_THR, BAT_EMERGEN_THR: 15, 7, 5 %)
BATTERY_LOW_PCT, BATTERY_CRITICAL_PCT, BATTERY_EMERGENCY_PCT = 15.0, 7.0, 5.0
BATTERY_CELLS = 4
#: the mock's cell voltage: linear from 3.5 V (0 %) to 4.2 V (100 %), unloaded
CELL_EMPTY_V, CELL_FULL_V = 3.5, 4.2
ATT, VEL_H, VEL_V = M.ESTIMATOR_ATTITUDE, M.ESTIMATOR_VELOCITY_HORIZ, M.ESTIMATOR_VELOCITY_VERT
POS_H_REL, POS_H_ABS = M.ESTIMATOR_POS_HORIZ_REL, M.ESTIMATOR_POS_HORIZ_ABS
POS_V_ABS, CONST_POS = M.ESTIMATOR_POS_VERT_ABS, M.ESTIMATOR_CONST_POS_MODE
PRED_REL, PRED_ABS = M.ESTIMATOR_PRED_POS_HORIZ_REL, M.ESTIMATOR_PRED_POS_HORIZ_ABS
#: what a working horizontal aiding (GPS) adds to the estimator's flags
HORIZONTAL = VEL_H | POS_H_REL | POS_H_ABS | PRED_REL | PRED_ABS


@dataclass(frozen=True, slots=True)
class HealthFaults:
    """What the health streams say and how they fail (``MockConfig``'s options): the battery
    starts at ``battery_pct`` and, with ``battery_drain_s``, falls linearly by 100 % over that
    many simulated seconds (to 0); from ``ekf_fail_at_s`` (simulated s) on the estimator reports
    its horizontal velocity and position invalid while the position messages keep coming, as a
    real EKF's do; GPS_RAW_INT reports ``gps_fix_type`` (GPS_FIX_TYPE), and below a 3D fix the
    estimator has no horizontal aiding either."""

    battery_pct: float = 100.0
    battery_drain_s: float | None = None
    ekf_fail_at_s: float | None = None
    gps_fix_type: int = M.GPS_FIX_TYPE_3D_FIX

    def __post_init__(self) -> None:
        if not (isinstance(self.battery_pct, int | float) and 0 <= self.battery_pct <= 100):
            raise ValueError(f"battery level must be in [0, 100] %, got {self.battery_pct}")
        d = self.battery_drain_s
        if d is not None and not (math.isfinite(d) and d > 0):
            raise ValueError(f"battery drain time must be > 0 s, got {d}")
        f = self.ekf_fail_at_s
        if f is not None and not (math.isfinite(f) and f >= 0):
            raise ValueError(f"EKF failure time must be ≥ 0 s, got {f}")
        if self.gps_fix_type not in range(M.GPS_FIX_TYPE_PPP + 1):
            raise ValueError(f"GPS fix type must be 0..8 (GPS_FIX_TYPE), got {self.gps_fix_type}")

    def battery_at(self, t_s: float) -> float:
        """The battery level (%) at simulated time ``t_s``."""
        if self.battery_drain_s is None:
            return float(self.battery_pct)
        return max(0.0, self.battery_pct - 100.0 * t_s / self.battery_drain_s)

    def horizontal_ok(self, ap: Autopilot) -> bool:
        """The estimator has a horizontal velocity and position: it has initialised, the GPS
        has a 3D fix, and the injected failure has not begun."""
        failed = self.ekf_fail_at_s is not None and ap.t_s >= self.ekf_fail_at_s
        return ap.position_valid and self.gps_fix_type >= M.GPS_FIX_TYPE_3D_FIX and not failed

    def estimator_flags(self, ap: Autopilot) -> int:
        """ESTIMATOR_STATUS/EKF_STATUS_REPORT flags (bits 1..512 mean the same in both). EKF2
        and EKF3 keep attitude, vertical velocity and (baro) height; without horizontal aiding
        both say CONST_POS_MODE (EKF2: fake position; EKF3: AID_NONE). EKF2 also sets it at rest
        (``vehicle_at_rest``), EKF3 does not."""
        flags: int = ATT | VEL_V | POS_V_ABS
        flags |= HORIZONTAL if self.horizontal_ok(ap) else CONST_POS
        if ap.flavour is Flavour.PX4 and ap.landed:
            flags |= CONST_POS
        return flags


def cell_mv(pct: float) -> int:
    """One cell's voltage (mV) at ``pct`` %, the mock's linear model."""
    return round(1000 * (CELL_EMPTY_V + (CELL_FULL_V - CELL_EMPTY_V) * pct / 100.0))


def charge_state(pct: float) -> int:
    """MAV_BATTERY_CHARGE_STATE by PX4's thresholds."""
    if pct < BATTERY_EMERGENCY_PCT:
        return int(M.MAV_BATTERY_CHARGE_STATE_EMERGENCY)
    if pct < BATTERY_CRITICAL_PCT:
        return int(M.MAV_BATTERY_CHARGE_STATE_CRITICAL)
    if pct < BATTERY_LOW_PCT:
        return int(M.MAV_BATTERY_CHARGE_STATE_LOW)
    return int(M.MAV_BATTERY_CHARGE_STATE_OK)


def reported_pct(flavour: Flavour, pct: float) -> int:
    """``battery_remaining`` as each reports it: PX4 rounds up (``ceilf(remaining * 100)``),
    ArduPilot truncates to a whole percent (``capacity_remaining_pct``)."""
    return math.ceil(pct - 1e-9) if flavour is Flavour.PX4 else math.floor(pct + 1e-9)


def gps_satellites(fix_type: int) -> int:
    """The mock's satellite count for a fix type (ArduPilot SITL's default is 10)."""
    return 10 if fix_type >= M.GPS_FIX_TYPE_3D_FIX else 5 if fix_type == 2 else 3
