"""ODOMETRY frames (MAVLink common.xml): ``frame_id`` is the pose frame, ``child_frame_id`` the
velocity's. MAV_FRAME_LOCAL_FRD (20) is an earth-fixed frame whose forward axis is the vehicle's
heading at some unknown moment (PX4: "FRD world-fixed frame, arbitrary heading reference"): it
cannot be read as north/east, nor converted without that heading, so it is refused and counted.
Every expected value is worked by hand."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from vt_offboard.mavlink.telemetry import Telemetry

_TX = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
YAW_90_WXYZ = [math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)]  # nose east


def _odometry(
    frame_id: int,
    child_frame_id: int,
    pos: tuple[float, float, float] = (1.0, 2.0, -3.0),
    vel: tuple[float, float, float] = (1.0, 0.0, 0.0),
    q_wxyz: list[float] = YAW_90_WXYZ,
    time_usec: int = 2_000_000,
) -> Any:
    """An ODOMETRY message from system 1, component 1, through pymavlink's codec."""
    nan_cov = [math.nan] + [0.0] * 20
    msg = _TX.odometry_encode(
        time_usec, frame_id, child_frame_id, *pos, q_wxyz, *vel, 0.0, 0.0, 0.0, nan_cov, nan_cov
    )
    rx = mavlink.MAVLink(None)
    out = rx.parse_buffer(msg.pack(_TX))
    assert out is not None and len(out) == 1
    return out[0]


@pytest.mark.parametrize(
    ("child", "vel_ned"),
    [
        (mavlink.MAV_FRAME_BODY_FRD, [0.0, 1.0, 0.0]),  # 1 m/s forward, nose east: east
        (mavlink.MAV_FRAME_BODY_NED, [0.0, 1.0, 0.0]),  # velocity: same as BODY_FRD
        (mavlink.MAV_FRAME_LOCAL_NED, [1.0, 0.0, 0.0]),  # already north/east/down
    ],
)
def test_local_ned_pose_is_accepted_with_its_velocity_frame(
    child: int, vel_ned: list[float]
) -> None:
    tm = Telemetry(1, 1)
    tm.update(_odometry(mavlink.MAV_FRAME_LOCAL_NED, child), 10.0)
    e = tm.est
    assert e.position_source == "ODOMETRY"
    assert e.t_pos_s == pytest.approx(2.0)
    np.testing.assert_allclose(e.position_ned, [1.0, 2.0, -3.0])
    np.testing.assert_allclose(e.velocity_ned, vel_ned, atol=1e-6)
    assert not tm.rejected


def test_local_frd_pose_is_refused_and_counted() -> None:
    tm = Telemetry(1, 1)
    tm.update(_odometry(mavlink.MAV_FRAME_LOCAL_FRD, mavlink.MAV_FRAME_BODY_FRD), 10.0)
    assert not tm.est.has_position, "an arbitrary-heading FRD position was read as north/east"
    assert tm.rejected["ODOMETRY"] == 1
    assert "LOCAL_FRD" in tm.last_reject_reason
    assert "frame_id 20" in tm.last_reject_reason


def test_local_frd_pose_does_not_displace_local_position_ned() -> None:
    tm = Telemetry(1, 1)
    lp = _TX.local_position_ned_encode(1500, 4.0, 5.0, -6.0, 0.1, 0.2, 0.3)
    tm.update(mavlink.MAVLink(None).parse_buffer(lp.pack(_TX))[0], 10.0)
    tm.update(_odometry(mavlink.MAV_FRAME_LOCAL_FRD, mavlink.MAV_FRAME_BODY_FRD), 10.1)
    assert tm.est.position_source == "LOCAL_POSITION_NED"
    np.testing.assert_allclose(tm.est.position_ned, [4.0, 5.0, -6.0])
    assert tm.rejected["ODOMETRY"] == 1


@pytest.mark.parametrize(
    "child", [mavlink.MAV_FRAME_LOCAL_FRD, mavlink.MAV_FRAME_LOCAL_ENU, mavlink.MAV_FRAME_GLOBAL]
)
def test_velocity_in_another_frame_is_refused(child: int) -> None:
    tm = Telemetry(1, 1)
    tm.update(_odometry(mavlink.MAV_FRAME_LOCAL_NED, child), 10.0)
    assert not tm.est.has_position, f"velocity in frame {child} was read as NED"
    assert tm.rejected["ODOMETRY"] == 1
    assert f"child_frame_id {child}" in tm.last_reject_reason


@pytest.mark.parametrize("frame", [mavlink.MAV_FRAME_LOCAL_ENU, mavlink.MAV_FRAME_BODY_FRD, 0])
def test_other_pose_frames_are_refused(frame: int) -> None:
    tm = Telemetry(1, 1)
    tm.update(_odometry(frame, mavlink.MAV_FRAME_BODY_FRD), 10.0)
    assert not tm.est.has_position
    assert tm.rejected["ODOMETRY"] == 1
    assert f"frame_id {frame}" in tm.last_reject_reason
