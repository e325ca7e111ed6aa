"""The mock's encoders: one small function per streamed message (:class:`Telemetry`), each a
function of the autopilot, the simulated time and the reported state (an estimate,
:mod:`sitl_mock.estimator`): no wall clock reaches a message. Each packs its payload with
pymavlink's own precompiled struct; :class:`sitl_mock.link.Link` frames it. What is sent when:
:mod:`sitl_mock.streams`.
"""

from __future__ import annotations

import collections
import math
import struct
from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.autopilot import Autopilot
from sitl_mock.dynamics import BodyState, euler_from_q, rotation_ned_frd
from sitl_mock.health import (
    BATTERY_CELLS,
    BATTERY_LOW_PCT,
    HealthFaults,
    cell_mv,
    charge_state,
    gps_satellites,
    reported_pct,
)
from sitl_mock.link import Wire
from sitl_mock.modes import Behaviour, Flavour

M = mavlink
EKF_STATUS_REPORT = ardupilotmega.MAVLINK_MSG_ID_EKF_STATUS_REPORT

#: Sensors reported present, enabled and healthy in SYS_STATUS (MAVSDK reads these).
SENSORS = (
    M.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | M.MAV_SYS_STATUS_SENSOR_3D_MAG
    | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | M.MAV_SYS_STATUS_SENSOR_GPS
    | M.MAV_SYS_STATUS_AHRS
    | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | M.MAV_SYS_STATUS_SENSOR_RC_RECEIVER
)
CAPABILITIES = (
    M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
)
HOME_LAT_DEG, HOME_LON_DEG, HOME_ALT_M = 47.397742, 8.545594, 488.0  # PX4 SITL's default home
EARTH_R = 6_378_137.0
#: A fixed simulated epoch for SYSTEM_TIME (2025-12-13): deterministic runs, no wall clock.
EPOCH_US = 1_765_584_000_000_000
_NAN_COV = [math.nan] + [0.0] * 20
_LAT_SCALE = EARTH_R * math.cos(math.radians(HOME_LAT_DEG))


# -- the encoders -------------------------------------------------------------------------------
class Frame:
    """What one message reports: the autopilot, the simulated time and the reported state."""

    __slots__ = ("ap", "s", "t_ms", "t_us")

    def __init__(self, ap: Autopilot, t_ms: int, t_us: int, s: BodyState) -> None:
        self.ap, self.t_ms, self.t_us, self.s = ap, t_ms, t_us, s


#: An encoder: a :class:`Frame` -> a packed message, or None (nothing to report yet).
Encoder = Callable[[Frame], "Packed | None"]


def heartbeat_fields(ap: Autopilot) -> tuple[int, int, int, int]:
    """(autopilot, base_mode, custom_mode, system_status) of the HEARTBEAT."""
    base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if ap.flavour is Flavour.PX4:
        autopilot = M.MAV_AUTOPILOT_PX4
        base |= M.MAV_MODE_FLAG_STABILIZE_ENABLED
        base |= M.MAV_MODE_FLAG_GUIDED_ENABLED | M.MAV_MODE_FLAG_AUTO_ENABLED
    else:
        autopilot = M.MAV_AUTOPILOT_ARDUPILOTMEGA
        base |= M.MAV_MODE_FLAG_STABILIZE_ENABLED | M.MAV_MODE_FLAG_GUIDED_ENABLED
    if ap.armed:
        base |= M.MAV_MODE_FLAG_SAFETY_ARMED
    if ap.in_failsafe:
        status = M.MAV_STATE_CRITICAL
    else:
        status = M.MAV_STATE_ACTIVE if ap.armed else M.MAV_STATE_STANDBY
    return autopilot, base, ap.mode.custom_mode, status


def rate_mode(ap: Autopilot) -> bool:
    """The last setpoint was rates-only (ATTITUDE_TARGET reports its attitude ignored)."""
    sp = ap.setpoint
    return bool(sp and sp.type_mask & M.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE)


#: A packed message: its wire format and its payload (framed by :meth:`Link.send_payload`).
Packed = tuple[Wire, bytes]

W_HEARTBEAT = Wire.of(M.MAVLink_heartbeat_message)
W_ATTITUDE = Wire.of(M.MAVLink_attitude_message)
W_ATTITUDE_QUATERNION = Wire.of(M.MAVLink_attitude_quaternion_message)
W_LOCAL_POSITION_NED = Wire.of(M.MAVLink_local_position_ned_message)
W_ODOMETRY = Wire.of(M.MAVLink_odometry_message)
W_HIGHRES_IMU = Wire.of(M.MAVLink_highres_imu_message)
W_ATTITUDE_TARGET = Wire.of(M.MAVLink_attitude_target_message)
W_EXTENDED_SYS_STATE = Wire.of(M.MAVLink_extended_sys_state_message)
W_SYS_STATUS = Wire.of(M.MAVLink_sys_status_message)
W_SYSTEM_TIME = Wire.of(M.MAVLink_system_time_message)
W_GLOBAL_POSITION_INT = Wire.of(M.MAVLink_global_position_int_message)
W_HOME_POSITION = Wire.of(M.MAVLink_home_position_message)
W_AUTOPILOT_VERSION = Wire.of(M.MAVLink_autopilot_version_message)
W_BATTERY_STATUS = Wire.of(M.MAVLink_battery_status_message)
W_GPS_RAW_INT = Wire.of(M.MAVLink_gps_raw_int_message)
W_ESTIMATOR_STATUS = Wire.of(M.MAVLink_estimator_status_message)
W_EKF_STATUS_REPORT = Wire.of(ardupilotmega.MAVLink_ekf_status_report_message)
_NO_CELLS = (0xFFFF,) * (10 - BATTERY_CELLS)
W_POSITION_TARGET_LOCAL_NED = Wire.of(M.MAVLink_position_target_local_ned_message)
#: POSITION_TARGET_LOCAL_NED's type mask: velocity, acceleration and yaw rate not given (the
#: mock's position loop has no feed-forward to report); z also when it is not controlled
_PT_IGNORE = (
    M.POSITION_TARGET_TYPEMASK_VX_IGNORE
    | M.POSITION_TARGET_TYPEMASK_VY_IGNORE
    | M.POSITION_TARGET_TYPEMASK_VZ_IGNORE
    | M.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | M.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | M.POSITION_TARGET_TYPEMASK_AZ_IGNORE
    | M.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
)
_ZEROS_4 = (0.0, 0.0, 0.0, 0.0)
#: ODOMETRY's payload in two parts (little-endian, unpadded: the parts concatenate to the whole):
#: time, position, attitude, velocity, rates; then what never changes (the covariances unknown,
#: the frames, reset counter, estimator type and quality), packed once
_ODOMETRY_HEAD = struct.Struct("<Qfff4fffffff")
_ODOMETRY_TAIL = struct.Struct("<" + W_ODOMETRY.payload.format[len(_ODOMETRY_HEAD.format) :]).pack(
    *_NAN_COV,
    *_NAN_COV,
    M.MAV_FRAME_LOCAL_NED,
    M.MAV_FRAME_BODY_FRD,
    0,
    M.MAV_ESTIMATOR_TYPE_VIO,
    100,
)
_ZEROS_8 = (0,) * 8
_ZEROS_18 = (0,) * 18


class Telemetry:
    """The encoders, bound to the reporting options. Each packs its message's payload in wire
    order (pymavlink's field order for the struct: by type size, arrays flattened, MAVLink 2
    extensions last) with pymavlink's own precompiled struct; the link frames it."""

    def __init__(
        self,
        local_origin_offset_ned: tuple[float, float, float],
        counters: collections.Counter[str],
        faults: HealthFaults | None = None,
    ) -> None:
        self.ofs = local_origin_offset_ned
        self.counters = counters
        self.faults = faults if faults is not None else HealthFaults()
        self.encoders: dict[int, Encoder] = {
            M.MAVLINK_MSG_ID_ATTITUDE: self.attitude,
            M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: self.attitude_quaternion,
            M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self.local_position_ned,
            M.MAVLINK_MSG_ID_ODOMETRY: self.odometry,
            M.MAVLINK_MSG_ID_HIGHRES_IMU: self.highres_imu,
            M.MAVLINK_MSG_ID_ATTITUDE_TARGET: self.attitude_target,
            M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self.extended_sys_state,
            M.MAVLINK_MSG_ID_SYS_STATUS: self.sys_status,
            M.MAVLINK_MSG_ID_SYSTEM_TIME: self.system_time,
            M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self.global_position_int,
            M.MAVLINK_MSG_ID_HOME_POSITION: self.home_position,
            M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: self.autopilot_version,
            M.MAVLINK_MSG_ID_BATTERY_STATUS: self.battery_status,
            M.MAVLINK_MSG_ID_GPS_RAW_INT: self.gps_raw_int,
            M.MAVLINK_MSG_ID_ESTIMATOR_STATUS: self.estimator_status,
            EKF_STATUS_REPORT: self.ekf_status_report,
            M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: self.position_target_local_ned,
        }

    def _pos(self, s: BodyState) -> tuple[float, float, float]:
        p, o = s.position_ned, self.ofs
        return (p[0] + o[0], p[1] + o[1], p[2] + o[2])

    def heartbeat(self, ap: Autopilot) -> Packed:
        autopilot, base, custom, status = heartbeat_fields(ap)
        # (custom_mode, type, autopilot, base_mode, system_status, mavlink_version 3)
        return W_HEARTBEAT, W_HEARTBEAT.payload.pack(
            custom, M.MAV_TYPE_QUADROTOR, autopilot, base, status, 3
        )

    def attitude(self, f: Frame) -> Packed:
        t_ms, s = f.t_ms, f.s
        r, p, y = euler_from_q(s.q_wxyz)
        w = s.rates_frd
        return W_ATTITUDE, W_ATTITUDE.payload.pack(t_ms, r, p, y, w[0], w[1], w[2])

    def attitude_quaternion(self, f: Frame) -> Packed:
        t_ms, s = f.t_ms, f.s
        q, w = s.q_wxyz, s.rates_frd
        return W_ATTITUDE_QUATERNION, W_ATTITUDE_QUATERNION.payload.pack(
            t_ms, q[0], q[1], q[2], q[3], w[0], w[1], w[2], *_ZEROS_4
        )

    def local_position_ned(self, f: Frame) -> Packed | None:
        ap, t_ms, s = f.ap, f.t_ms, f.s
        if not ap.position_valid:
            return None
        p, v = self._pos(s), s.velocity_ned
        return W_LOCAL_POSITION_NED, W_LOCAL_POSITION_NED.payload.pack(
            t_ms, p[0], p[1], p[2], v[0], v[1], v[2]
        )

    def odometry(self, f: Frame) -> Packed | None:
        ap, t_us, s = f.ap, f.t_us, f.s
        if not ap.position_valid:
            return None
        R = rotation_ned_frd(s.q_wxyz)
        v = s.velocity_ned
        p = self._pos(s)
        w = s.rates_frd
        return W_ODOMETRY, _ODOMETRY_HEAD.pack(
            t_us,
            p[0],
            p[1],
            p[2],
            *s.q_wxyz,
            R[0][0] * v[0] + R[1][0] * v[1] + R[2][0] * v[2],  # v_frd = Rᵀ v_ned
            R[0][1] * v[0] + R[1][1] * v[1] + R[2][1] * v[2],
            R[0][2] * v[0] + R[1][2] * v[1] + R[2][2] * v[2],
            w[0],
            w[1],
            w[2],
        ) + _ODOMETRY_TAIL

    def highres_imu(self, f: Frame) -> Packed:
        t_us, s = f.t_us, f.s
        a, w = s.accel_frd, s.rates_frd
        alt = -self._pos(s)[2]
        return W_HIGHRES_IMU, W_HIGHRES_IMU.payload.pack(
            t_us, a[0], a[1], a[2], w[0], w[1], w[2], 0.21, 0.0, 0.42, 954.0, 0.0, alt, 25.0,
            0x1FFF, 0,
        )  # fmt: skip

    def attitude_target(self, f: Frame) -> Packed:
        ap, t_ms = f.ap, f.t_ms
        mask = M.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE if rate_mode(ap) else 0
        sp = ap.setpoint
        # offboard: the setpoint's thrust (PX4's is stale there); otherwise the thrust the mock's
        # own loops command, as PX4 reports its position controller's
        thrust = sp.thrust if sp and ap.mode.behaviour is Behaviour.OFFBOARD else ap.thrust_cmd
        w = ap.last_rates_sp
        return W_ATTITUDE_TARGET, W_ATTITUDE_TARGET.payload.pack(
            t_ms, *ap.last_q_sp, w[0], w[1], w[2], thrust, mask
        )

    def position_target_local_ned(self, f: Frame) -> Packed | None:
        """The position setpoint of the mock's own position loop (PX4 sends its
        ``vehicle_local_position_setpoint``); nothing while no position loop runs."""
        pt = f.ap.position_target()
        if pt is None:
            return None
        (x, y, z), yaw = pt
        o = self.ofs
        mask = _PT_IGNORE | (M.POSITION_TARGET_TYPEMASK_Z_IGNORE if math.isnan(z) else 0)
        nan = math.nan
        return W_POSITION_TARGET_LOCAL_NED, W_POSITION_TARGET_LOCAL_NED.payload.pack(
            f.t_ms, x + o[0], y + o[1], z + o[2], nan, nan, nan, nan, nan, nan, yaw, 0.0, mask,
            M.MAV_FRAME_LOCAL_NED,
        )  # fmt: skip

    def extended_sys_state(self, f: Frame) -> Packed:
        ap = f.ap
        landed = M.MAV_LANDED_STATE_ON_GROUND if ap.landed else M.MAV_LANDED_STATE_IN_AIR
        if ap.armed and ap.mode.behaviour is Behaviour.LAND and not ap.landed:
            landed = M.MAV_LANDED_STATE_LANDING
        return W_EXTENDED_SYS_STATE, W_EXTENDED_SYS_STATE.payload.pack(M.MAV_VTOL_STATE_MC, landed)

    def sys_status(self, f: Frame) -> Packed:
        """The sensors present, enabled and healthy as PX4's health report marks them (a
        component is healthy without error or warning): the battery bit unhealthy below PX4's
        low threshold, the GPS without a 3D fix, the position estimate (PX4: XY position
        control; ArduPilot: AHRS) without horizontal aiding. The battery: its level and the
        voltage of the mock's 4S model."""
        ap, faults = f.ap, self.faults
        pct = faults.battery_at(ap.t_s)
        estimate_bit = (
            M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
            if ap.flavour is Flavour.PX4
            else M.MAV_SYS_STATUS_AHRS
        )
        present = SENSORS | M.MAV_SYS_STATUS_SENSOR_BATTERY | estimate_bit
        health = present
        if pct < BATTERY_LOW_PCT:
            health &= ~M.MAV_SYS_STATUS_SENSOR_BATTERY
        if faults.gps_fix_type < M.GPS_FIX_TYPE_3D_FIX:
            health &= ~M.MAV_SYS_STATUS_SENSOR_GPS
        if not faults.horizontal_ok(ap):
            health &= ~estimate_bit
        if ap.position_valid and ap.params["MOCK_PREARM_FAIL"] < 1:
            health |= M.MAV_SYS_STATUS_PREARM_CHECK
        present |= M.MAV_SYS_STATUS_PREARM_CHECK
        drop = min(10000, self.counters["rx_bad"])
        # present, enabled, health, load, voltage, current, drop_rate, errors ×5, battery, the
        # extended sensor words (0)
        return W_SYS_STATUS, W_SYS_STATUS.payload.pack(
            present, present, health, 250, BATTERY_CELLS * cell_mv(pct), 500, drop, 0, 0, 0, 0,
            0, reported_pct(ap.flavour, pct), 0, 0, 0,
        )  # fmt: skip

    def battery_status(self, f: Frame) -> Packed:
        """One 4S LiPo: its cells' voltages, 5 A, the level and PX4's charge state; consumed
        charge and energy, temperature and time remaining unknown."""
        ap = f.ap
        pct = self.faults.battery_at(ap.t_s)
        cell = cell_mv(pct)
        # current_consumed, energy_consumed, temperature, voltages ×10, current, id, function,
        # type, remaining, time_remaining, charge_state, voltages_ext ×4, mode, fault_bitmask
        return W_BATTERY_STATUS, W_BATTERY_STATUS.payload.pack(
            -1, -1, 0x7FFF, *(cell,) * BATTERY_CELLS, *_NO_CELLS, 500, 0,
            M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, reported_pct(ap.flavour, pct),
            0, charge_state(pct), 0, 0, 0, 0, 0, 0,
        )  # fmt: skip

    def gps_raw_int(self, f: Frame) -> Packed:
        """The fix type asked for, the reported position (no fix: none), HDOP 0.7."""
        t_us, s, fix = f.t_us, f.s, self.faults.gps_fix_type
        lat = lon = alt = 0
        if fix >= M.GPS_FIX_TYPE_2D_FIX:
            pos = self._pos(s)
            lat = int((HOME_LAT_DEG + math.degrees(pos[0] / EARTH_R)) * 1e7)
            lon = int((HOME_LON_DEG + math.degrees(pos[1] / _LAT_SCALE)) * 1e7)
            alt = int((HOME_ALT_M - pos[2]) * 1000)
        v = s.velocity_ned
        vel = int(math.hypot(v[0], v[1]) * 100)
        cog = int((math.degrees(math.atan2(v[1], v[0])) % 360) * 100)
        # time, lat, lon, alt, eph, epv, vel, cog, fix, satellites, the extensions (alt
        # ellipsoid, h/v/vel/hdg accuracy, yaw: 0, unknown)
        return W_GPS_RAW_INT, W_GPS_RAW_INT.payload.pack(
            t_us, lat, lon, alt, 70, 110, vel, cog, fix, gps_satellites(fix), 0, 0, 0, 0, 0, 0
        )

    def estimator_status(self, f: Frame) -> Packed:
        """PX4's: EKF2's solution flags, small test ratios, 0.5 m / 0.7 m accuracy."""
        flags = self.faults.estimator_flags(f.ap)
        return W_ESTIMATOR_STATUS, W_ESTIMATOR_STATUS.payload.pack(
            f.t_us, 0.1, 0.1, 0.1, 0.1, 0.0, 0.0, 0.5, 0.7, flags
        )

    def ekf_status_report(self, f: Frame) -> Packed:
        """ArduPilot's: EKF3's flags and its normalised variances (1 and above: failing)."""
        flags = self.faults.estimator_flags(f.ap)
        ok = self.faults.horizontal_ok(f.ap)
        var = 0.1 if ok else 1.0
        # velocity, horizontal position, vertical position, compass, terrain variances, flags,
        # airspeed variance
        return W_EKF_STATUS_REPORT, W_EKF_STATUS_REPORT.payload.pack(
            var, var, 0.1, 0.1, 0.0, flags, 0.0
        )

    def system_time(self, f: Frame) -> Packed:
        t_ms, t_us = f.t_ms, f.t_us
        return W_SYSTEM_TIME, W_SYSTEM_TIME.payload.pack(EPOCH_US + t_us, t_ms)

    def global_position_int(self, f: Frame) -> Packed | None:
        ap, t_ms, s = f.ap, f.t_ms, f.s
        if not ap.position_valid:
            return None
        pos = self._pos(s)
        lat = HOME_LAT_DEG + math.degrees(pos[0] / EARTH_R)
        lon = HOME_LON_DEG + math.degrees(pos[1] / _LAT_SCALE)
        v = s.velocity_ned
        hdg = int((math.degrees(euler_from_q(s.q_wxyz)[2]) % 360) * 100)
        return W_GLOBAL_POSITION_INT, W_GLOBAL_POSITION_INT.payload.pack(
            t_ms,
            int(lat * 1e7),
            int(lon * 1e7),
            int((HOME_ALT_M - pos[2]) * 1000),
            int(-pos[2] * 1000),
            int(v[0] * 100),
            int(v[1] * 100),
            int(v[2] * 100),
            hdg,
        )

    def home_position(self, f: Frame) -> Packed | None:
        ap, t_us = f.ap, f.t_us
        if not ap.position_valid:
            return None
        o = self.ofs
        return W_HOME_POSITION, W_HOME_POSITION.payload.pack(
            int(HOME_LAT_DEG * 1e7),
            int(HOME_LON_DEG * 1e7),
            int(HOME_ALT_M * 1000),
            o[0],
            o[1],
            o[2],
            1.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            t_us,
        )

    def autopilot_version(self, f: Frame) -> Packed:
        ap = f.ap
        # capabilities, uid, flight/middleware/os/board versions, vendor, product, the three
        # custom versions (8 bytes each), uid2 (18 bytes)
        return W_AUTOPILOT_VERSION, W_AUTOPILOT_VERSION.payload.pack(
            CAPABILITIES,
            0x4D4F434B,
            0x010F0000 if ap.flavour is Flavour.PX4 else 0x04050000,
            0,
            0,
            0,
            0x26AC,
            0x11,
            *_ZEROS_8,
            *_ZEROS_8,
            *_ZEROS_8,
            *_ZEROS_18,
        )
