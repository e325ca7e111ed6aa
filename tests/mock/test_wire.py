"""The mock's own framing of its streams against pymavlink's encoder, byte for byte.

Each streamed message is packed by :class:`sitl_mock.streams.Telemetry` with a precompiled
struct and framed by :meth:`sitl_mock.link.Link.frame`; the reference is pymavlink's generated
``*_encode(...)`` with the message's fields in definition order, then ``msg.pack(tx)`` (the mock's
former path), and pymavlink's parser reading our frame back (CRC and signature checked by it).
"""

from __future__ import annotations

import math
import os
import random
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.autopilot import AttitudeSetpoint, Autopilot
from sitl_mock.dynamics import BodyState, euler_from_q, rotation_ned_frd
from sitl_mock.link import Link, x25crc
from sitl_mock.modes import Flavour
from sitl_mock.streams import (
    CAPABILITIES,
    EARTH_R,
    EPOCH_US,
    HOME_ALT_M,
    HOME_LAT_DEG,
    HOME_LON_DEG,
    SENSORS,
    Frame,
    Telemetry,
    heartbeat_fields,
)
from sitl_mock.vehicle import VehicleParams

M = mavlink
OFS = (0.1, -0.2, -0.3)
KEY = bytes(range(32))


def _slow_x25(data: bytes) -> int:
    """CRC-16/MCRF4XX bit by bit from its definition (reflected 0x1021 = 0x8408, init 0xFFFF)."""
    crc = 0xFFFF
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = (crc >> 1) ^ 0x8408 if crc & 1 else crc >> 1
    return crc


def test_crc_matches_its_definition_and_pymavlink() -> None:
    rng = random.Random(3)
    assert x25crc(b"123456789") == 0x6F91  # CRC-16/MCRF4XX's check value
    for n in (0, 1, 2, 7, 64, 255, 281):
        data = bytes(rng.randrange(256) for _ in range(n))
        assert x25crc(data) == _slow_x25(data) == M.x25crc(data).crc


def _state(rng: random.Random) -> BodyState:
    q = [rng.uniform(-1, 1) for _ in range(4)]
    n = math.sqrt(sum(c * c for c in q))
    return BodyState(
        tuple(rng.uniform(-30, 30) for _ in range(3)),  # type: ignore[arg-type]
        tuple(rng.uniform(-5, 5) for _ in range(3)),  # type: ignore[arg-type]
        tuple(c / n for c in q),  # type: ignore[arg-type]
        tuple(rng.uniform(-2, 2) for _ in range(3)),  # type: ignore[arg-type]
        (0.5, 0.5, 0.5, 0.5),
        tuple(rng.uniform(-12, 12) for _ in range(3)),  # type: ignore[arg-type]
        False,
    )


def _autopilot(flavour: Flavour, rates_only: bool) -> Autopilot:
    ap = Autopilot(VehicleParams(), flavour)
    ap.t_s = 10.0  # past MOCK_EKF_INIT_S: position valid
    ap.armed = True
    mask = 128 if rates_only else 0
    ap.setpoint = AttitudeSetpoint(9.99, mask, (0.9, 0.1, -0.2, 0.37), (0.1, -0.2, 0.3), 0.55)
    ap.last_q_sp = (0.8, 0.2, 0.3, -0.1)
    ap.last_rates_sp = (0.3, -0.1, 0.05)
    ap.body.on_ground = not rates_only  # both landed states
    return ap


def _reference(tx: Any, msg_id: int, f: Frame, counters: dict[str, int]) -> Any:
    """The message as the mock's former encoders made it, through pymavlink's ``*_encode``
    (fields in the message definition's order)."""
    ap, t_ms, t_us, s = f.ap, f.t_ms, f.t_us, f.s
    p = tuple(a + b for a, b in zip(s.position_ned, OFS, strict=True))
    v, w, q = s.velocity_ned, s.rates_frd, s.q_wxyz
    if msg_id == M.MAVLINK_MSG_ID_HEARTBEAT:
        autopilot, base, custom, status = heartbeat_fields(ap)
        return tx.heartbeat_encode(M.MAV_TYPE_QUADROTOR, autopilot, base, custom, status)
    if msg_id == M.MAVLINK_MSG_ID_ATTITUDE:
        return tx.attitude_encode(t_ms, *euler_from_q(q), *w)
    if msg_id == M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION:
        return tx.attitude_quaternion_encode(t_ms, *q, *w)
    if msg_id == M.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
        return tx.local_position_ned_encode(t_ms, *p, *v)
    if msg_id == M.MAVLINK_MSG_ID_ODOMETRY:
        R = rotation_ned_frd(q)
        v_frd = [sum(R[j][i] * v[j] for j in range(3)) for i in range(3)]
        cov = [math.nan] + [0.0] * 20
        return tx.odometry_encode(
            t_us, M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_BODY_FRD, *p, list(q), *v_frd, *w,
            cov, cov, 0, M.MAV_ESTIMATOR_TYPE_VIO, 100,
        )  # fmt: skip
    if msg_id == M.MAVLINK_MSG_ID_HIGHRES_IMU:
        return tx.highres_imu_encode(
            t_us, *s.accel_frd, *w, 0.21, 0.0, 0.42, 954.0, 0.0, -p[2], 25.0, 0x1FFF
        )
    if msg_id == M.MAVLINK_MSG_ID_ATTITUDE_TARGET:
        sp = ap.setpoint
        assert sp is not None
        mask = 128 if sp.type_mask & 128 else 0
        thrust = sp.thrust if ap.mode.behaviour.value == "offboard" else ap.thrust_cmd
        return tx.attitude_target_encode(t_ms, mask, list(ap.last_q_sp), *ap.last_rates_sp, thrust)
    if msg_id == M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
        landed = M.MAV_LANDED_STATE_ON_GROUND if ap.landed else M.MAV_LANDED_STATE_IN_AIR
        return tx.extended_sys_state_encode(M.MAV_VTOL_STATE_MC, landed)
    if msg_id == M.MAVLINK_MSG_ID_SYS_STATUS:
        # healthy, the position estimate's bit PX4's or ArduPilot's; a full 4S battery: 4.2 V
        estimate = 0x4000 if ap.flavour is Flavour.PX4 else M.MAV_SYS_STATUS_AHRS
        present = SENSORS | M.MAV_SYS_STATUS_SENSOR_BATTERY | estimate
        present |= M.MAV_SYS_STATUS_PREARM_CHECK
        return tx.sys_status_encode(
            present, present, present, 250, 16800, 500, 100, counters["rx_bad"], 0, 0, 0, 0, 0
        )
    if msg_id == M.MAVLINK_MSG_ID_BATTERY_STATUS:
        return tx.battery_status_encode(
            0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, 0x7FFF,
            [4200] * 4 + [0xFFFF] * 6, 500, -1, -1, 100, 0, M.MAV_BATTERY_CHARGE_STATE_OK,
            [0] * 4, 0, 0,
        )  # fmt: skip
    if msg_id == M.MAVLINK_MSG_ID_GPS_RAW_INT:
        lat = HOME_LAT_DEG + math.degrees(p[0] / EARTH_R)
        lon = HOME_LON_DEG + math.degrees(p[1] / (EARTH_R * math.cos(math.radians(HOME_LAT_DEG))))
        vel = int(math.hypot(v[0], v[1]) * 100)
        cog = int((math.degrees(math.atan2(v[1], v[0])) % 360) * 100)
        return tx.gps_raw_int_encode(
            t_us, 3, int(lat * 1e7), int(lon * 1e7), int((HOME_ALT_M - p[2]) * 1000), 70, 110,
            vel, cog, 10,
        )  # fmt: skip
    # attitude, both velocities, both horizontal positions, height, both predictions: 0x33F;
    # PX4 at rest on the ground adds CONST_POS_MODE (0x80)
    good = 0x33F | (0x80 if ap.flavour is Flavour.PX4 and ap.landed else 0)
    if msg_id == M.MAVLINK_MSG_ID_ESTIMATOR_STATUS:
        return tx.estimator_status_encode(t_us, good, 0.1, 0.1, 0.1, 0.1, 0.0, 0.0, 0.5, 0.7)
    if msg_id == ardupilotmega.MAVLINK_MSG_ID_EKF_STATUS_REPORT:
        return ardupilotmega.MAVLink_ekf_status_report_message(good, 0.1, 0.1, 0.1, 0.1, 0.0, 0.0)
    if msg_id == M.MAVLINK_MSG_ID_SYSTEM_TIME:
        return tx.system_time_encode(EPOCH_US + t_us, t_ms)
    if msg_id == M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
        lat = HOME_LAT_DEG + math.degrees(p[0] / EARTH_R)
        lon = HOME_LON_DEG + math.degrees(p[1] / (EARTH_R * math.cos(math.radians(HOME_LAT_DEG))))
        hdg = int((math.degrees(euler_from_q(q)[2]) % 360) * 100)
        return tx.global_position_int_encode(
            t_ms, int(lat * 1e7), int(lon * 1e7), int((HOME_ALT_M - p[2]) * 1000),
            int(-p[2] * 1000), int(v[0] * 100), int(v[1] * 100), int(v[2] * 100), hdg,
        )  # fmt: skip
    if msg_id == M.MAVLINK_MSG_ID_HOME_POSITION:
        return tx.home_position_encode(
            int(HOME_LAT_DEG * 1e7), int(HOME_LON_DEG * 1e7), int(HOME_ALT_M * 1000), *OFS,
            [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, t_us,
        )  # fmt: skip
    if msg_id == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
        version = 0x010F0000 if ap.flavour is Flavour.PX4 else 0x04050000
        return tx.autopilot_version_encode(
            CAPABILITIES, version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0x26AC, 0x11, 0x4D4F434B
        )
    if msg_id == M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED:
        pt = ap.position_target()
        assert pt is not None  # armed, holding
        (x, y, z), yaw = pt
        ignore = 8 | 16 | 32 | 64 | 128 | 256 | 2048  # velocity, acceleration, yaw rate
        nan = math.nan
        return tx.position_target_local_ned_encode(
            t_ms, M.MAV_FRAME_LOCAL_NED, ignore | (4 if math.isnan(z) else 0),
            x + OFS[0], y + OFS[1], z + OFS[2], nan, nan, nan, nan, nan, nan, yaw, 0.0,
        )  # fmt: skip
    raise AssertionError(f"no reference for message {msg_id}")


def _check_all(link: Link, signed: bool) -> int:
    rng = random.Random(11)
    counters: Any = {"rx_bad": 7}
    tel = Telemetry(OFS, counters)
    ids = [M.MAVLINK_MSG_ID_HEARTBEAT, *tel.encoders]
    rx = ardupilotmega.MAVLink(None)  # common and EKF_STATUS_REPORT
    if signed:
        rx.signing.secret_key = KEY
    checked = 0
    for flavour in Flavour:
        for rates_only in (False, True):
            ap = _autopilot(flavour, rates_only)
            for k in range(5):
                ticks = 4000 + 37 * k
                f = Frame(ap, ticks * 1000 // 400, ticks * 1_000_000 // 400, _state(rng))
                link.tx.seq = (17 * k + 3) % 256
                for msg_id in ids:
                    packed = (
                        tel.heartbeat(ap)
                        if msg_id == M.MAVLINK_MSG_ID_HEARTBEAT
                        else tel.encoders[msg_id](f)
                    )
                    assert packed is not None
                    sig = link.tx.signing
                    t0 = sig.timestamp = max(sig.timestamp, 10**14)  # ahead of the wall clock
                    seq = link.tx.seq
                    ours = link.frame(*packed)
                    assert sig.timestamp == t0 + (1 if signed else 0)
                    assert link.tx.seq == (seq + 1) % 256  # the next frame, the next number
                    sig.timestamp, link.tx.seq = t0, seq
                    theirs = bytes(_reference(link.tx, msg_id, f, counters).pack(link.tx))
                    link.tx.seq = (seq + 1) % 256
                    assert ours == theirs, M.mavlink_map[msg_id].msgname
                    back = rx.parse_char(ours)  # pymavlink checks the CRC and signature
                    assert back is not None and back.get_msgId() == msg_id
                    assert back.get_signed() is signed
                    checked += 1
    return checked


def test_streamed_frames_equal_pymavlinks_unsigned() -> None:
    link = Link(("127.0.0.1", 0), None, 1, 1)
    try:
        assert _check_all(link, signed=False) == 4 * 5 * 18  # 17 streams + the heartbeat
    finally:
        link.close()


def test_streamed_frames_equal_pymavlinks_signed() -> None:
    link = Link(("127.0.0.1", 0), None, 3, 7, signing_key=KEY)
    try:
        assert _check_all(link, signed=True) == 4 * 5 * 18
    finally:
        link.close()


@pytest.mark.parametrize("payload", [b"\0" * 9, b"\x01" + b"\0" * 8, b"\0" * 8 + b"\x02"])
def test_trailing_zeros_are_trimmed_as_pymavlink_does(payload: bytes) -> None:
    link = Link(("127.0.0.1", 0), None, 1, 1)
    try:
        from sitl_mock.link import Wire

        wire = Wire.of(M.MAVLink_system_time_message)  # 12 bytes: Q I
        full = payload + b"\0" * 3
        msg = M.MAVLink_system_time_message(*wire.payload.unpack(full))
        theirs = bytes(msg.pack(link.tx))  # before ours: framing advances the sequence
        buf = link.frame(wire, full)
        assert buf == theirs
        assert buf[1] == max(1, len(full.rstrip(b"\0")))
    finally:
        link.close()


def test_random_payloads_frame_as_pymavlink() -> None:
    link = Link(("127.0.0.1", 0), None, 1, 1)
    try:
        from sitl_mock.link import Wire

        wire = Wire.of(M.MAVLink_attitude_message)
        for _ in range(50):
            raw = os.urandom(wire.payload.size)
            fields = wire.payload.unpack(raw)
            if any(isinstance(x, float) and math.isnan(x) for x in fields):
                continue  # NaN payloads do not round-trip bit for bit through a float
            msg = M.MAVLink_attitude_message(*fields)
            theirs = bytes(msg.pack(link.tx))  # before ours: framing advances the sequence
            assert link.frame(wire, wire.payload.pack(*fields)) == theirs
    finally:
        link.close()


def test_each_frame_gets_the_next_sequence_number_and_it_wraps() -> None:
    """MAVLink's packet sequence (byte 4 of a v2 frame) counts frames per sender, modulo 256,
    as PX4 sends it: a client counting losses by it sees none."""
    link = Link(("127.0.0.1", 0), None, 1, 1)
    try:
        from sitl_mock.link import Wire

        wire = Wire.of(M.MAVLink_system_time_message)
        seq0 = link.tx.seq
        seqs = [link.frame(wire, wire.payload.pack(k, k))[4] for k in range(300)]
        assert seqs == [(seq0 + k) % 256 for k in range(300)]
    finally:
        link.close()
