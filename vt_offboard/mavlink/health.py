"""Health gates before and during flight (issue 20, item 3): the autopilot's own health
messages read into reasons a user understands. Pure: no socket, no clock (the caller hands in
each message and its arrival time).

Fed (:meth:`Health.update`) with the autopilot's messages only (the caller filters by system
and component), it keeps the last of:

* SYS_STATUS: the sensor bits (``onboard_control_sensors_present/enabled/health``), the battery
  level (``battery_remaining``, %, −1 unknown) and voltage (``voltage_battery``, mV, UINT16_MAX
  unknown). PX4 fills them from its health report (a component is healthy when it has no error
  or warning, "enabled" when present or required but missing) and its lowest battery
  (``SYS_STATUS.hpp``); ArduPilot from its sensor checks and first battery.
* BATTERY_STATUS: ``battery_remaining`` per battery ``id``; the lowest level any of these or
  SYS_STATUS says counts (PX4's SYS_STATUS takes its lowest battery too, a safety choice; and
  the two streams' reports interleave, so the lowest is also the freshest of a draining one).
  It is never guessed from the voltage: the cell count and the curve are the autopilot's
  parameters, and a gate on an invented number would be worse than none.
* ESTIMATOR_STATUS (PX4, msg 230, ``flags`` = EKF2's ``solution_status_flags``) or
  EKF_STATUS_REPORT (ArduPilot, msg 193 of the ardupilotmega dialect, decoded by
  :mod:`vt_offboard.mavlink.dialect`). Bits 1..512 mean the same in both; above they differ
  (1024 is PX4's GPS glitch but ArduPilot's "never initialised"; ArduPilot's GPS glitch is
  32768), so each is read into one :class:`Estimate`. PX4's CONST_POS_MODE is also set when the
  vehicle is at rest on the ground, so it is no reason by itself: the position bits decide.
* GPS_RAW_INT: ``fix_type`` and ``satellites_visible`` (255 unknown).
* LOCAL_POSITION_NED, ODOMETRY, GLOBAL_POSITION_INT: when no estimator status comes, that a
  position arrives is the estimate's validity (ArduPilot sends LOCAL_POSITION_NED only once
  its EKF has a position; ODOMETRY's ``quality`` −1 says "failed").

Gates (``GATES``) and what a gate whose message never came does ("unknown"):

* ``sensors``: a sensor present, enabled and unhealthy in SYS_STATUS (gyro, accelerometer,
  magnetometer, barometer, GPS, AHRS, motor outputs, battery). Not the RC receiver (offboard
  flight needs none; PX4 flags a missing one as unhealthy) nor the pre-arm bit (arming answers
  for itself). Unknown (no SYS_STATUS): passes, with a note.
* ``battery``: the level ≥ ``min_battery_pct``. Unknown (no level anywhere): passes, with a
  note (a bench supply or a SITL without a battery model reports none).
* ``gps``: GPS_RAW_INT's fix type ≥ 3 (3D). Unknown (no GPS_RAW_INT): passes when the
  estimator says it has an absolute horizontal position (its GPS is working), fails when an
  estimator status says it has none, passes with a note when there is no estimator status
  either (the estimator gate then decides on the position messages).
* ``estimator``: attitude, horizontal and vertical velocity, a horizontal position (relative
  or absolute: offboard flies in the local frame) and a vertical position; no GPS glitch, no
  accelerometer error, not uninitialised. Unknown (no estimator status): a position message
  has arrived (and ODOMETRY did not say it failed).

In flight (:meth:`Health.in_flight`): the battery below ``land_battery_pct``, or the estimate's
validity (attitude, velocity, horizontal position) lost for ``estimate_loss_s`` or longer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

M = mavlink

#: The gates :meth:`Health.not_ready` checks, each skippable by name.
GATES = ("sensors", "battery", "gps", "estimator")

#: The SYS_STATUS sensors the ``sensors`` gate checks, with the names a user reads.
SENSOR_NAMES: dict[int, str] = {
    M.MAV_SYS_STATUS_SENSOR_3D_GYRO: "gyro",
    M.MAV_SYS_STATUS_SENSOR_3D_ACCEL: "accelerometer",
    M.MAV_SYS_STATUS_SENSOR_3D_MAG: "magnetometer",
    M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE: "barometer",
    M.MAV_SYS_STATUS_SENSOR_GPS: "GPS",
    M.MAV_SYS_STATUS_AHRS: "AHRS",
    M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS: "motor outputs",
    M.MAV_SYS_STATUS_SENSOR_BATTERY: "battery",
}

#: ArduPilot's EKF_STATUS_FLAGS (ardupilotmega.xml) that differ from ESTIMATOR_STATUS_FLAGS
EKF_UNINITIALIZED = 1024
EKF_GPS_GLITCHING = 32768
ESTIMATOR_STATUS_ID = M.MAVLINK_MSG_ID_ESTIMATOR_STATUS
EKF_STATUS_REPORT_ID = 193
GPS_FIX_3D = M.GPS_FIX_TYPE_3D_FIX
_POSITION_MESSAGES = ("LOCAL_POSITION_NED", "ODOMETRY", "GLOBAL_POSITION_INT")


@dataclass(frozen=True, slots=True)
class HealthOptions:
    """The gates' thresholds (battery in %, times in s) and the gates to skip (``GATES``)."""

    min_battery_pct: float = 30.0
    land_battery_pct: float = 20.0
    estimate_loss_s: float = 1.0
    skip: frozenset[str] = field(default_factory=frozenset)

    def __post_init__(self) -> None:
        for name in ("min_battery_pct", "land_battery_pct"):
            v = getattr(self, name)
            if not 0.0 <= v <= 100.0:
                raise ValueError(f"{name} must be in [0, 100] %, got {v}")
        if "battery" not in self.skip and self.land_battery_pct >= self.min_battery_pct:
            raise ValueError(
                f"land_battery_pct ({self.land_battery_pct:g}) must be below min_battery_pct "
                f"({self.min_battery_pct:g})"
            )
        if not (math.isfinite(self.estimate_loss_s) and self.estimate_loss_s > 0):
            raise ValueError(f"estimate_loss_s must be > 0 s, got {self.estimate_loss_s}")
        unknown = sorted(set(self.skip) - set(GATES))
        if unknown:
            raise ValueError(f"unknown health gates {unknown}; known: {', '.join(GATES)}")


@dataclass(frozen=True, slots=True)
class Estimate:
    """One estimator status, in words common to PX4's and ArduPilot's flags."""

    source: str  # the message it came in
    flags: int  # as received
    attitude: bool
    velocity_horiz: bool
    velocity_vert: bool
    pos_horiz_rel: bool
    pos_horiz_abs: bool
    pos_vert_abs: bool
    gps_glitch: bool
    accel_error: bool
    uninitialized: bool

    @classmethod
    def of(cls, source: str, flags: int) -> Estimate:
        """Read ``flags`` of ESTIMATOR_STATUS or EKF_STATUS_REPORT (the module docstring)."""
        px4 = source == "ESTIMATOR_STATUS"
        return cls(
            source=source,
            flags=flags,
            attitude=bool(flags & M.ESTIMATOR_ATTITUDE),
            velocity_horiz=bool(flags & M.ESTIMATOR_VELOCITY_HORIZ),
            velocity_vert=bool(flags & M.ESTIMATOR_VELOCITY_VERT),
            pos_horiz_rel=bool(flags & M.ESTIMATOR_POS_HORIZ_REL),
            pos_horiz_abs=bool(flags & M.ESTIMATOR_POS_HORIZ_ABS),
            pos_vert_abs=bool(flags & M.ESTIMATOR_POS_VERT_ABS),
            gps_glitch=bool(flags & (M.ESTIMATOR_GPS_GLITCH if px4 else EKF_GPS_GLITCHING)),
            accel_error=px4 and bool(flags & M.ESTIMATOR_ACCEL_ERROR),
            uninitialized=not px4 and bool(flags & EKF_UNINITIALIZED),
        )

    def missing(self) -> list[str]:
        """What a flight needs that this estimate lacks, in words ([] when nothing)."""
        out = []
        if self.uninitialized:
            out.append("not initialised")
        if not self.attitude:
            out.append("no attitude")
        if not self.velocity_horiz:
            out.append("no horizontal velocity")
        if not self.velocity_vert:
            out.append("no vertical velocity")
        if not (self.pos_horiz_rel or self.pos_horiz_abs):
            out.append("no horizontal position")
        if not self.pos_vert_abs:
            out.append("no vertical position")
        if self.gps_glitch:
            out.append("GPS glitch")
        if self.accel_error:
            out.append("accelerometer error")
        return out

    def lost(self) -> list[str]:
        """What of the estimate the law flies on is invalid: attitude, velocity, horizontal
        position ([] when all are valid)."""
        out = []
        if not self.attitude:
            out.append("attitude")
        if not (self.velocity_horiz and self.velocity_vert):
            out.append("velocity")
        if not (self.pos_horiz_rel or self.pos_horiz_abs):
            out.append("horizontal position")
        return out


def _expected_estimator(kind: str) -> str:
    return "EKF_STATUS_REPORT" if kind == "ardupilot" else "ESTIMATOR_STATUS"


#: how far (s) a status's own time may lie from its arrival's and still be taken as the time
#: the autopilot judged: a link's latency and a sample period apart, not another clock
OWN_TIME_WINDOW_S = 1.0


def _own_time_s(msg: Any, arrived_t_s: float) -> float:
    """When the autopilot judged what ``msg`` says (s since its boot): ESTIMATOR_STATUS's own
    ``time_usec`` where it has one on the same clock, else its arrival's time. Why: the arrival
    is stamped with the latest attitude sample's time, up to a sample period before the status
    was sent (lockstep: 5 ms early, so a loss 0.995 s long was reported as 1.0 s and handed
    over early; CI, the PX4 flavour). EKF_STATUS_REPORT carries no time: its arrival's, so an
    ArduPilot loss is measured to one loop period (it may count from up to a period before the
    status was sent: a hand-over that much early, never late)."""
    own_us = getattr(msg, "time_usec", 0)
    if own_us > 0:
        own_s = own_us / 1e6
        if abs(own_s - arrived_t_s) <= OWN_TIME_WINDOW_S:
            return own_s
    return arrived_t_s


class Health:
    """The last health messages of one autopilot and the gates on them (module docstring)."""

    def __init__(self) -> None:
        self.sensors: tuple[int, int, int] | None = None  # present, enabled, health
        self.sys_battery_pct: int | None = None
        self.voltage_v: float | None = None
        self.battery_pct_by_id: dict[int, int | None] = {}
        self.estimate: Estimate | None = None
        self.gps: tuple[int, int | None] | None = None  # fix type, satellites (None unknown)
        self.position_seen = False
        self.odometry_failed = False
        #: the autopilot's time (s since its boot) of the last position message
        self.last_position_t_s: float | None = None
        #: since when (the autopilot's time, s) the estimate the law flies on is invalid (None:
        #: valid, or not known)
        self.invalid_since_t_s: float | None = None

    # -- input -----------------------------------------------------------------------------
    def update(self, msg: Any, t_s: float) -> None:
        """Take one message of our autopilot that arrived at ``t_s`` of the autopilot's clock
        as the bridge knows it (the latest sample's time; others are ignored)."""
        kind = msg.get_type()
        if kind == "SYS_STATUS":
            self.sensors = (
                msg.onboard_control_sensors_present,
                msg.onboard_control_sensors_enabled,
                msg.onboard_control_sensors_health,
            )
            self.sys_battery_pct = msg.battery_remaining if msg.battery_remaining >= 0 else None
            v = msg.voltage_battery
            self.voltage_v = v / 1000.0 if v != 0xFFFF else None
        elif kind == "BATTERY_STATUS":
            pct = msg.battery_remaining
            self.battery_pct_by_id[msg.id] = pct if pct >= 0 else None
        elif kind in ("ESTIMATOR_STATUS", "EKF_STATUS_REPORT"):
            self.estimate = Estimate.of(kind, int(msg.flags))
            if self.estimate.lost():
                if self.invalid_since_t_s is None:
                    self.invalid_since_t_s = _own_time_s(msg, t_s)
            else:
                self.invalid_since_t_s = None
        elif kind == "GPS_RAW_INT":
            sats = msg.satellites_visible
            self.gps = (msg.fix_type, sats if sats != 255 else None)
        elif kind in _POSITION_MESSAGES:
            if kind == "ODOMETRY":
                self.odometry_failed = msg.quality == -1
            self.position_seen = True
            self.last_position_t_s = t_s

    # -- what is known -----------------------------------------------------------------------
    @property
    def battery_pct(self) -> int | None:
        """The battery level (%): the lowest that any BATTERY_STATUS or SYS_STATUS says (both
        are the autopilot's estimate of the same batteries, SYS_STATUS's its lowest; the lower,
        the safer, and whichever came last is the freshest); None when nothing says."""
        known = [p for p in self.battery_pct_by_id.values() if p is not None]
        if self.sys_battery_pct is not None:
            known.append(self.sys_battery_pct)
        return min(known) if known else None

    def _gps_line(self) -> str:
        fix, sats = self.gps if self.gps else (0, None)
        return f"fix type {fix}, {sats if sats is not None else 'unknown'} satellites"

    # -- the gates ---------------------------------------------------------------------------
    def not_ready(self, kind: str, opts: HealthOptions) -> list[str]:
        """Why the vehicle may not be flown yet, one line each ([]: ready). ``kind``: the
        autopilot (``px4``/``ardupilot``), which names the estimator message awaited."""
        out: list[str] = []
        skip = opts.skip
        if "sensors" not in skip and self.sensors is not None:
            present, enabled, health = self.sensors
            for bit, name in SENSOR_NAMES.items():
                if present & enabled & bit and not health & bit:
                    out.append(f"SYS_STATUS: {name} unhealthy")
        pct = self.battery_pct
        if "battery" not in skip and pct is not None and pct < opts.min_battery_pct:
            out.append(f"battery {pct} % < --min-battery-pct {opts.min_battery_pct:g}")
        est = self.estimate
        if "gps" not in skip:
            if self.gps is not None:
                if self.gps[0] < GPS_FIX_3D:
                    out.append(f"no 3D GPS fix ({self._gps_line()})")
            elif est is not None and not est.pos_horiz_abs:
                out.append(f"no GPS_RAW_INT, and {est.source} has no absolute horizontal position")
        if "estimator" not in skip:
            if est is not None:
                missing = est.missing()
                if missing:
                    out.append(f"estimator: {', '.join(missing)} ({est.source})")
            elif not self.position_seen:
                out.append(f"estimator: no {_expected_estimator(kind)} and no position message yet")
            elif self.odometry_failed:
                out.append("estimator: ODOMETRY reports the odometry failed (quality -1)")
        return out

    def notes(self, kind: str, opts: HealthOptions) -> list[str]:
        """The gates passed for want of their message ("unknown"), one line each."""
        out: list[str] = []
        skip = opts.skip
        if "sensors" not in skip and self.sensors is None:
            out.append("sensors unknown (no SYS_STATUS): not checked")
        if "battery" not in skip and self.battery_pct is None:
            volts = f", {self.voltage_v:.2f} V" if self.voltage_v is not None else ""
            out.append(f"battery level unknown{volts}: not checked")
        if "gps" not in skip and self.gps is None:
            if self.estimate is None:
                out.append("GPS unknown (no GPS_RAW_INT, no estimator status): not checked")
            elif self.estimate.pos_horiz_abs:
                out.append(f"GPS unknown (no GPS_RAW_INT): {self.estimate.source} has a fix")
        if "estimator" not in skip and self.estimate is None:
            out.append(
                f"no {_expected_estimator(kind)}: the estimate judged by its position messages"
            )
        return out

    def in_flight(self, now_s: float, opts: HealthOptions) -> str | None:
        """A reason to hand the vehicle over at ``now_s`` (the autopilot's time), or None: the
        battery below ``land_battery_pct``, or the estimate invalid for ``estimate_loss_s`` or
        longer."""
        pct = self.battery_pct
        if "battery" not in opts.skip and pct is not None and pct < opts.land_battery_pct:
            return f"battery {pct} % < --land-battery-pct {opts.land_battery_pct:g}"
        if "estimator" in opts.skip:
            return None
        est, since = self.estimate, self.invalid_since_t_s
        if est is not None and since is not None and now_s - since >= opts.estimate_loss_s:
            return (
                f"estimator: {', '.join(est.lost())} invalid for {now_s - since:.1f} s "
                f"({est.source})"
            )
        last = self.last_position_t_s
        if est is None and last is not None and now_s - last >= opts.estimate_loss_s:
            return f"estimator: no position message for {now_s - last:.1f} s"
        return None

    def snapshot(self) -> dict[str, Any]:
        """A small summary for the log and the report."""
        fix, sats = self.gps if self.gps else (None, None)
        est = self.estimate
        return {
            "battery_pct": self.battery_pct,
            "voltage_v": self.voltage_v,
            "gps_fix_type": fix,
            "gps_satellites": sats,
            "estimator": est.source if est else None,
            "estimator_flags": est.flags if est else None,
        }
