"""Signs of the conversions the campaign's FlightLaw path uses (frames.py), each against the
module's established conversions or a hand-worked case: ENU → NED, the attitude of a thrust
axis, and body FRD ↔ world ENU."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vt_offboard import frames

TILTS = [(0.0, 0.0, 1.0), (0.6, 0.0, 0.8), (0.0, -0.6, 0.8), (0.48, 0.64, 0.6), (1.0, 0.0, 0.0)]


def test_enu_to_ned_floats_by_hand() -> None:
    # east 1, north 2, up 3 → north 2, east 1, down −3
    assert frames.enu_to_ned_floats((1.0, 2.0, 3.0)) == (2.0, 1.0, -3.0)


@pytest.mark.parametrize("n", TILTS)
def test_the_attitude_of_a_thrust_axis_has_that_axis(n: tuple[float, float, float]) -> None:
    q = frames.q_wxyz_of_thrust_axis(n)
    assert math.fsum(c * c for c in q) == pytest.approx(1.0, abs=1e-12)
    R = frames.rotation_enu_flu(q)  # the module's own FRD→NED quaternion read in ENU/FLU
    np.testing.assert_allclose(R[:, 2], n, atol=1e-12)


def test_level_is_heading_east_and_upside_down_is_a_roll() -> None:
    # level: body x east, i.e. NED yaw +90°
    q = frames.q_wxyz_of_thrust_axis((0.0, 0.0, 1.0))
    np.testing.assert_allclose(q, frames.q_wxyz_from_euler_ned(0.0, 0.0, math.pi / 2), atol=1e-12)
    R = frames.rotation_enu_flu(frames.q_wxyz_of_thrust_axis((0.0, 0.0, -1.0)))
    np.testing.assert_allclose(R[:, 2], (0.0, 0.0, -1.0), atol=1e-12)
    np.testing.assert_allclose(R[:, 0], (1.0, 0.0, 0.0), atol=1e-12)  # about x: x kept


@pytest.mark.parametrize("rpy", [(0.0, 0.0, 0.0), (0.3, -0.2, 1.1), (-1.0, 0.5, -2.5)])
def test_body_frd_and_world_enu_against_the_ned_rotation(rpy: tuple[float, float, float]) -> None:
    q = frames.q_wxyz_from_euler_ned(*rpy)
    R = frames.rotation_enu_flu(q)
    rows = tuple(tuple(float(x) for x in row) for row in R)
    v_frd = (0.3, -1.2, 2.0)
    via_ned = frames.ned_to_enu(frames.rotate_frd_to_ned(q, v_frd))
    world = frames.body_frd_to_world_enu_floats(rows, v_frd)  # type: ignore[arg-type]
    np.testing.assert_allclose(world, via_ned, atol=1e-12)
    back = frames.world_enu_to_body_frd_floats(rows, world)  # type: ignore[arg-type]
    np.testing.assert_allclose(back, v_frd, atol=1e-12)


def test_body_forward_at_yaw_0_is_north() -> None:
    rows = tuple(tuple(float(x) for x in r) for r in frames.rotation_enu_flu((1.0, 0, 0, 0)))
    # FRD forward (1, 0, 0) with NED yaw 0 points north: ENU (0, 1, 0)
    world = frames.body_frd_to_world_enu_floats(rows, (1.0, 0.0, 0.0))  # type: ignore[arg-type]
    np.testing.assert_allclose(world, (0.0, 1.0, 0.0), atol=1e-15)
