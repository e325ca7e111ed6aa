"""Offboard entry and exit, per autopilot, with the rules written down.

PX4 (v1.16): OFFBOARD is main mode 6 (DO_SET_MODE param1 = 1 (custom), param2 = 6). It may be
selected while disarmed without setpoints, but arming in OFFBOARD, and switching to OFFBOARD
while armed, are refused unless setpoints have streamed at ≥ 2 Hz for the last second; if they
stop for longer than COM_OF_LOSS_T (1 s) PX4 leaves OFFBOARD and fails safe. Hold is AUTO.LOITER
(main 4, sub 3), Land is AUTO.LAND (main 4, sub 6) or MAV_CMD_NAV_LAND.

ArduPilot (Copter): GUIDED is custom_mode 4 (DO_SET_MODE param2 = 4), LAND 9, LOITER 5, BRAKE 17.
In GUIDED, SET_ATTITUDE_TARGET's ``thrust`` is a climb rate (0.5 = hold altitude) unless
GUID_OPTIONS bit 3 (value 8) is set, when it is a normalised thrust; without a setpoint for
GUID_TIMEOUT (3 s) the vehicle levels and holds altitude.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Literal

from pymavlink.dialects.v20 import common as mavlink

from vt_offboard.errors import FlightRefused
from vt_offboard.mavlink.session import Session

log = logging.getLogger("vt_offboard.offboard")

PX4_OFFBOARD = (6, 0)
PX4_HOLD = (4, 3)
PX4_LAND = (4, 6)
AP_GUIDED, AP_LOITER, AP_LAND, AP_BRAKE = 4, 5, 9, 17
GUID_OPTION_THRUST_AS_THRUST = 8


def px4_main_sub(custom_mode: int) -> tuple[int, int]:
    """PX4's custom_mode: main mode in bits 16–23, sub mode in bits 24–31."""
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


def mode_name(kind: str, custom_mode: int) -> str:
    """A human name for a custom_mode (logs and messages)."""
    if kind == "px4":
        names = {
            PX4_OFFBOARD: "OFFBOARD",
            PX4_HOLD: "HOLD",
            PX4_LAND: "LAND",
            (3, 0): "POSCTL",
            (2, 0): "ALTCTL",
        }
        ms = px4_main_sub(custom_mode)
        return names.get(ms, f"{ms[0]}.{ms[1]}")
    names_ap = {
        AP_GUIDED: "GUIDED",
        AP_LOITER: "LOITER",
        AP_LAND: "LAND",
        AP_BRAKE: "BRAKE",
        0: "STABILIZE",
    }
    return names_ap.get(custom_mode, str(custom_mode))


def is_offboard(kind: str, custom_mode: int) -> bool:
    """Whether the autopilot is in the mode that follows our setpoints."""
    if kind == "px4":
        return px4_main_sub(custom_mode)[0] == PX4_OFFBOARD[0]
    return custom_mode == AP_GUIDED


def set_offboard_mode(session: Session, kind: str) -> None:
    """PX4 OFFBOARD or ArduPilot GUIDED (raises CommandRejected with the autopilot's reason)."""
    if kind == "px4":
        session.command("DO_SET_MODE OFFBOARD", mavlink.MAV_CMD_DO_SET_MODE, (1, *PX4_OFFBOARD))
    else:
        session.command("DO_SET_MODE GUIDED", mavlink.MAV_CMD_DO_SET_MODE, (1, AP_GUIDED))


def arm(session: Session) -> None:
    """MAV_CMD_COMPONENT_ARM_DISARM(1)."""
    session.command("ARM", mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1, 0))


#: the modes the bridge may hand a vehicle over to when it ends a flight itself
HandOverMode = Literal["land", "hold"]


def in_mode(kind: str, custom_mode: int, mode: HandOverMode) -> bool:
    """Whether a HEARTBEAT's custom_mode is the hand-over ``mode`` (PX4 AUTO.LAND / AUTO.LOITER,
    ArduPilot LAND / BRAKE)."""
    if kind == "px4":
        return px4_main_sub(custom_mode) == (PX4_LAND if mode == "land" else PX4_HOLD)
    return custom_mode == (AP_LAND if mode == "land" else AP_BRAKE)


def hand_over_order(preferred: HandOverMode) -> tuple[HandOverMode, HandOverMode]:
    """The hand-over modes in the order they are asked for: the preferred one, then the other
    where the autopilot refuses it (hold → land; land → hold, rather than nothing)."""
    return ("hold", "land") if preferred == "hold" else ("land", "hold")


def request_mode(
    session: Session, kind: str, mode: HandOverMode, done: Callable[[], bool] | None = None
) -> None:
    """Ask for a hand-over mode: land (PX4 MAV_CMD_NAV_LAND, ArduPilot LAND) or hold (PX4
    AUTO.LOITER, ArduPilot BRAKE, which needs no GPS unlike LOITER). Raises CommandRejected or
    LinkTimeout; ``done`` ends the wait early (:meth:`Session.command`)."""
    if mode == "land":
        if kind == "px4":
            session.command(
                "NAV_LAND",
                mavlink.MAV_CMD_NAV_LAND,
                (0, 0, 0, float("nan"), float("nan"), float("nan"), float("nan")),
                done=done,
            )
        else:
            session.command(
                "DO_SET_MODE LAND", mavlink.MAV_CMD_DO_SET_MODE, (1, AP_LAND), done=done
            )
    elif kind == "px4":
        session.command("DO_SET_MODE HOLD", mavlink.MAV_CMD_DO_SET_MODE, (1, *PX4_HOLD), done=done)
    else:
        session.command("DO_SET_MODE BRAKE", mavlink.MAV_CMD_DO_SET_MODE, (1, AP_BRAKE), done=done)


def check_ardupilot_thrust(session: Session, fix: bool, would_fix: bool = False) -> int:
    """ArduPilot reads SET_ATTITUDE_TARGET thrust as a climb rate unless GUID_OPTIONS bit 3.

    The law commands a thrust, so bit 3 must be set; with ``fix`` the bridge sets it (and says so),
    otherwise it refuses to fly and says how to fix it. Returns GUID_OPTIONS as read or, after a
    fix, as the autopilot confirmed it.
    """
    value = session.read_param("GUID_OPTIONS")
    if value is None:
        raise FlightRefused("cannot read GUID_OPTIONS: the thrust semantics of GUIDED are unknown")
    opts = int(value)
    if opts & GUID_OPTION_THRUST_AS_THRUST:
        log.info("GUID_OPTIONS = %d: bit 3 set, thrust is read as thrust", opts)
        return opts
    if would_fix and not fix:  # a dry run: say what the flight would do, change nothing
        log.warning("GUID_OPTIONS = %d: --fix-guid-options would set bit 3 (value 8)", opts)
        return opts | GUID_OPTION_THRUST_AS_THRUST
    if not fix:
        raise FlightRefused(
            f"GUID_OPTIONS = {opts}: bit 3 is clear, so ArduPilot would read our thrust as a climb "
            "rate. Set GUID_OPTIONS |= 8 (SetAttitudeTarget_ThrustAsThrust) or pass "
            "--fix-guid-options"
        )
    want = opts | GUID_OPTION_THRUST_AS_THRUST
    if not session.set_param("GUID_OPTIONS", want, is_int=True):
        raise FlightRefused("setting GUID_OPTIONS bit 3 was not confirmed by the autopilot")
    confirmed = int(session.params["GUID_OPTIONS"])  # the echoed PARAM_VALUE
    log.warning("GUID_OPTIONS set to %d (bit 3: thrust is thrust)", confirmed)
    return confirmed


def level_thrust(kind: str, guid_options: int | None, hover_thrust: float) -> float:
    """The ``thrust`` of a level-attitude setpoint that holds altitude: the hover thrust, except
    on ArduPilot when GUID_OPTIONS (as read from the autopilot; None: unknown) has bit 3 clear,
    where thrust is a climb rate and 0.5 holds altitude."""
    if kind == "ardupilot" and not (guid_options or 0) & GUID_OPTION_THRUST_AS_THRUST:
        return 0.5
    return hover_thrust
