"""The autopilots' vocabulary the mock speaks: MAV_RESULT and MAV_SEVERITY codes, PX4's and
ArduCopter's mode numbers and tables (what the mock flies in each), the type-mask bits of
SET_ATTITUDE_TARGET and ArduCopter's GUID_OPTIONS bit: constants and small types, no logic."""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum, StrEnum

# MAV_RESULT
ACCEPTED, TEMPORARILY_REJECTED, DENIED, UNSUPPORTED, FAILED = 0, 1, 2, 3, 4
# MAV_SEVERITY
SEV_CRITICAL, SEV_ERROR, SEV_WARNING, SEV_NOTICE, SEV_INFO = 2, 3, 4, 5, 6

PX4_MAIN_MANUAL, PX4_MAIN_ALTCTL, PX4_MAIN_POSCTL, PX4_MAIN_AUTO = 1, 2, 3, 4
PX4_MAIN_ACRO, PX4_MAIN_OFFBOARD, PX4_MAIN_STABILIZED = 5, 6, 7
PX4_SUB_TAKEOFF, PX4_SUB_LOITER, PX4_SUB_LAND = 2, 3, 6

AP_STABILIZE, AP_ALT_HOLD, AP_GUIDED, AP_LOITER, AP_RTL, AP_LAND, AP_BRAKE = 0, 2, 4, 5, 6, 9, 17

TYPE_MASK_ROLL_RATE_IGNORE, TYPE_MASK_PITCH_RATE_IGNORE, TYPE_MASK_YAW_RATE_IGNORE = 1, 2, 4
TYPE_MASK_THRUST_IGNORE, TYPE_MASK_ATTITUDE_IGNORE = 64, 128

GUID_OPTION_THRUST_AS_THRUST = 8


class Flavour(StrEnum):
    """Which autopilot the mock plays."""

    PX4 = "px4"
    ARDUPILOT = "ardupilot"


class Behaviour(Enum):
    """What the mock flies in a mode."""

    HOLD = "hold"
    LAND = "land"
    TAKEOFF = "takeoff"
    OFFBOARD = "offboard"


@dataclass(frozen=True, slots=True)
class Mode:
    """A flight mode: its MAVLink custom_mode, its name, and what the mock does in it."""

    custom_mode: int
    name: str
    behaviour: Behaviour


def px4_custom_mode(main: int, sub: int = 0) -> int:
    """PX4's custom_mode: main mode in bits 16–23, sub mode in bits 24–31."""
    return (main << 16) | (sub << 24)


PX4_MODES: dict[tuple[int, int], Mode] = {
    (PX4_MAIN_POSCTL, 0): Mode(px4_custom_mode(3), "POSCTL", Behaviour.HOLD),
    (PX4_MAIN_ALTCTL, 0): Mode(px4_custom_mode(2), "ALTCTL", Behaviour.HOLD),
    (PX4_MAIN_AUTO, PX4_SUB_LOITER): Mode(px4_custom_mode(4, 3), "AUTO.LOITER", Behaviour.HOLD),
    (PX4_MAIN_AUTO, PX4_SUB_LAND): Mode(px4_custom_mode(4, 6), "AUTO.LAND", Behaviour.LAND),
    (PX4_MAIN_AUTO, PX4_SUB_TAKEOFF): Mode(
        px4_custom_mode(4, 2), "AUTO.TAKEOFF", Behaviour.TAKEOFF
    ),
    (PX4_MAIN_OFFBOARD, 0): Mode(px4_custom_mode(6), "OFFBOARD", Behaviour.OFFBOARD),
}
#: PX4's offboard-loss failsafe with COM_OBL_RC_ACT 0 or 1 and no RC: the HEARTBEAT says POSCTL,
#: the vehicle descends and lands as in Land
POSCTL_FAILSAFE_DESCEND = Mode(px4_custom_mode(3), "POSCTL", Behaviour.LAND)
AP_MODES: dict[int, Mode] = {
    AP_STABILIZE: Mode(AP_STABILIZE, "STABILIZE", Behaviour.HOLD),
    AP_ALT_HOLD: Mode(AP_ALT_HOLD, "ALT_HOLD", Behaviour.HOLD),
    AP_GUIDED: Mode(AP_GUIDED, "GUIDED", Behaviour.OFFBOARD),
    AP_LOITER: Mode(AP_LOITER, "LOITER", Behaviour.HOLD),
    AP_LAND: Mode(AP_LAND, "LAND", Behaviour.LAND),
    AP_BRAKE: Mode(AP_BRAKE, "BRAKE", Behaviour.HOLD),
}
