"""Which message the attitude comes from: ATTITUDE_QUATERNION whenever it streams.

An autopilot streams ATTITUDE and ATTITUDE_QUATERNION of the same instant; which arrives first
depends on the autopilot and on the packets' grouping. The quaternion must win from the second
instant on, whatever came first (found in lockstep runs: with ATTITUDE first at start-up the
bridge flew a whole flight on Euler angles, a few 1e-9 off the quaternion, and the same flight
parted by millimetres from run to run).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from vt_offboard.mavlink.telemetry import Telemetry

_TX = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)


def _rx(msg: Any) -> Any:
    out = mavlink.MAVLink(None).parse_buffer(msg.pack(_TX))
    assert out is not None and len(out) == 1
    return out[0]


# the two messages disagree on purpose (yaw 20° and 50°), so that the source shows in the value
_YAW_EULER, _YAW_Q = math.radians(20.0), math.radians(50.0)
_Q = (math.cos(_YAW_Q / 2), 0.0, 0.0, math.sin(_YAW_Q / 2))


def _attitude(t_ms: int) -> Any:
    return _rx(_TX.attitude_encode(t_ms, 0.0, 0.0, _YAW_EULER, 0.0, 0.0, 0.0))


def _quaternion(t_ms: int) -> Any:
    return _rx(_TX.attitude_quaternion_encode(t_ms, *_Q, 0.0, 0.0, 0.0))


def _yaw(tel: Telemetry) -> float:
    w, _, _, z = tel.est.q_wxyz
    return 2.0 * math.atan2(z, w)


def test_the_quaternion_wins_from_the_second_instant_when_attitude_came_first() -> None:
    tel = Telemetry(1, 1)
    sources = []
    for k in range(20):
        t = 1000 + 10 * k
        kinds = [tel.update(_attitude(t), 0.01 * k), tel.update(_quaternion(t), 0.01 * k)]
        sources.append([x for x in kinds if x is not None])
    # the first instant: ATTITUDE took the sample (nothing had said a quaternion streams)
    assert sources[0] == ["ATTITUDE"]
    # from then on only the quaternion brings a sample, and the attitude is the quaternion's
    assert all(s == ["ATTITUDE_QUATERNION"] for s in sources[1:])
    assert abs(_yaw(tel) - _YAW_Q) < 1e-6
    np.testing.assert_allclose(tel.est.q_wxyz, np.array(_Q), atol=1e-7)


def test_attitude_takes_over_when_the_quaternion_stops() -> None:
    tel = Telemetry(1, 1)
    for k in range(10):
        tel.update(_quaternion(1000 + 10 * k), 0.01 * k)
    assert abs(_yaw(tel) - _YAW_Q) < 1e-6
    # quaternions stop at 1090 ms; ATTITUDE alone brings samples once 0.5 s have passed
    kinds = {t: tel.update(_attitude(t), 1.0) for t in range(1100, 1700, 10)}
    assert all(kinds[t] is None for t in kinds if t - 1090 <= 500)
    assert all(kinds[t] == "ATTITUDE" for t in kinds if t - 1090 > 500)
    assert abs(_yaw(tel) - _YAW_EULER) < 1e-6


def _position(t_ms: int) -> Any:
    return _rx(_TX.local_position_ned_encode(t_ms, 1.0, 2.0, -3.0, 0.0, 0.0, 0.0))


def _odometry(t_ms: int) -> Any:
    args = (0.0, 0.0, -1.0, list(_Q), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, [0.0] * 21, [0.0] * 21)
    return _rx(_TX.odometry_encode(t_ms * 1000, 1, 1, *args))


def test_redundant_streams_are_the_ones_a_preferred_stream_repeats() -> None:
    """ATTITUDE is redundant while the quaternion flows, LOCAL_POSITION_NED while ODOMETRY is
    the position; each stops being so 0.5 s of the autopilot's time after its preferred stream
    stopped (then the bridge must not slow what it flies on)."""
    att, lpn = mavlink.MAVLINK_MSG_ID_ATTITUDE, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED
    tel = Telemetry(1, 1)
    assert tel.redundant_streams() == []
    for k in range(5):  # ATTITUDE and LOCAL_POSITION_NED only: both are needed
        t = 1000 + 10 * k
        tel.update(_attitude(t), 0.0)
        tel.update(_position(t), 0.0)
    assert tel.redundant_streams() == []
    tel.update(_quaternion(1050), 0.0)
    assert tel.redundant_streams() == [att]
    tel.update(_odometry(1050), 0.0)
    assert tel.est.position_source == "ODOMETRY"
    assert tel.redundant_streams() == [att, lpn]
    for k in range(1, 52):  # ATTITUDE and LOCAL_POSITION_NED go on, 510 ms past the others
        tel.update(_attitude(1050 + 10 * k), 0.0)
        tel.update(_position(1050 + 10 * k), 0.0)
        if k == 50:
            assert tel.redundant_streams() == [att, lpn]  # 500 ms: still within the window
    assert tel.redundant_streams() == []


def _odometry_x(t_ms: int, x: float) -> Any:
    q = [1.0, 0.0, 0.0, 0.0]
    return _rx(
        _TX.odometry_encode(
            t_ms * 1000, mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_LOCAL_NED,
            x, 0.0, -1.0, q, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, [math.nan] * 21, [math.nan] * 21,
        )
    )  # fmt: skip


def _local(t_ms: int, x: float) -> Any:
    return _rx(_TX.local_position_ned_encode(t_ms, x, 0.0, -1.0, 0.0, 0.0, 0.0))


def test_local_position_takes_over_when_odometry_stops() -> None:
    """ODOMETRY wins while it flows; a link budget that turns it off (or an autopilot that drops
    it) must not leave the position stale: 0.5 s of the autopilot's time after its last
    sample, LOCAL_POSITION_NED is the source again. Positions differ by source (x = 1 / 2)."""
    tel = Telemetry(1, 1)
    tel.update(_odometry_x(1000, 1.0), 0.0)
    assert tel.est.position_source == "ODOMETRY"
    tel.update(_local(1200, 2.0), 0.2)  # ODOMETRY 0.2 s old: still preferred
    assert tel.est.position_ned[0] == 1.0
    tel.update(_local(1600, 2.0), 0.6)  # 0.6 s old: stopped
    assert tel.est.position_source == "LOCAL_POSITION_NED"
    assert tel.est.position_ned[0] == 2.0 and tel.est.t_pos_s == 1.6
