"""frames.py pins every sign: hover, roll right, pitch nose-up, yaw right, each both ways."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vt_offboard.frames import (
    body_rates_command_frd,
    enu_to_ned,
    frd_to_flu,
    ned_to_enu,
    paper_attitude,
    q_wxyz_from_euler_ned,
    rotation_enu_flu,
    wrap_pi,
    yaw_enu_from_ned,
    yaw_ned_from_q,
)

A = math.radians(20)


def test_hover_thrust_axis_is_up_and_omega_zero() -> None:
    att = paper_attitude([1, 0, 0, 0], [0, 0, 0])
    np.testing.assert_allclose(att.n, [0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(att.omega, 0, atol=1e-15)


def test_position_north_east_down_maps_to_enu() -> None:
    np.testing.assert_allclose(ned_to_enu([1.0, 2.0, -3.0]), [2.0, 1.0, 3.0])  # 3 m up
    np.testing.assert_allclose(enu_to_ned(ned_to_enu([1.0, 2.0, -3.0])), [1.0, 2.0, -3.0])
    batch = ned_to_enu(np.array([[0, 0, 1.0], [1, 0, 0]]))
    np.testing.assert_allclose(batch, [[0, 0, -1.0], [0, 1, 0]])


@pytest.mark.parametrize("sign", [1, -1])
def test_roll_right_tilts_thrust_to_the_right(sign: int) -> None:
    """Facing north, a roll to the right (positive FRD roll) tilts n toward east (+x ENU)."""
    att = paper_attitude(q_wxyz_from_euler_ned(sign * A, 0, 0), [0, 0, 0])
    np.testing.assert_allclose(att.n, [sign * math.sin(A), 0, math.cos(A)], atol=1e-12)


@pytest.mark.parametrize("sign", [1, -1])
def test_pitch_nose_up_tilts_thrust_backwards(sign: int) -> None:
    """Facing north, nose up (positive FRD pitch) tilts n toward south (−y ENU)."""
    att = paper_attitude(q_wxyz_from_euler_ned(0, sign * A, 0), [0, 0, 0])
    np.testing.assert_allclose(att.n, [0, -sign * math.sin(A), math.cos(A)], atol=1e-12)


@pytest.mark.parametrize("sign", [1, -1])
def test_yaw_right_is_clockwise_seen_from_above(sign: int) -> None:
    q = q_wxyz_from_euler_ned(0, 0, sign * A)
    assert yaw_ned_from_q(q) == pytest.approx(sign * A)
    att = paper_attitude(q, [0, 0, sign * 0.5])  # positive FRD yaw rate = turning right
    assert att.yaw == pytest.approx(math.pi / 2 - sign * A)
    np.testing.assert_allclose(att.omega_world, [0, 0, -sign * 0.5], atol=1e-12)  # clockwise: −z up
    np.testing.assert_allclose(att.omega, 0, atol=1e-12)  # about the thrust axis: not the paper's ω


@pytest.mark.parametrize("sign", [1, -1])
def test_roll_rate_moves_n_like_the_paper_omega(sign: int) -> None:
    """ṅ = ω × n: a right roll rate facing north moves n toward east."""
    att = paper_attitude([1, 0, 0, 0], [sign * 0.3, 0, 0])
    n_dot = np.cross(att.omega, att.n)
    assert np.sign(n_dot[0]) == sign
    np.testing.assert_allclose(n_dot, [sign * 0.3, 0, 0], atol=1e-12)


def test_body_rate_command_round_trips_the_paper_omega() -> None:
    rng = np.random.default_rng(3)
    for _ in range(50):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        rates = rng.normal(size=3)
        att = paper_attitude(q, rates)
        cmd = body_rates_command_frd(att.R, att.omega, 0.0)
        back = paper_attitude(q, cmd)
        np.testing.assert_allclose(back.omega, att.omega, atol=1e-12)
        spin = att.R[:, 2] @ (att.R @ frd_to_flu(cmd))
        assert spin == pytest.approx(0.0, abs=1e-12)  # no yaw added


@pytest.mark.parametrize("sign", [1, -1])
def test_yaw_rate_command_sign(sign: int) -> None:
    R = rotation_enu_flu([1, 0, 0, 0])
    cmd = body_rates_command_frd(R, [0, 0, 0], sign * 0.4)  # counter-clockwise up = yaw left
    np.testing.assert_allclose(cmd, [0, 0, -sign * 0.4], atol=1e-15)


def test_command_drops_the_component_of_omega_along_n() -> None:
    R = rotation_enu_flu(q_wxyz_from_euler_ned(0.3, -0.2, 1.0))
    n = R[:, 2]
    cmd = body_rates_command_frd(R, 0.7 * n, 0.0)
    np.testing.assert_allclose(cmd, 0, atol=1e-12)


def test_yaw_conversions_and_wrap() -> None:
    assert yaw_enu_from_ned(0.0) == pytest.approx(math.pi / 2)  # north is +90° from east
    assert yaw_enu_from_ned(math.pi / 2) == pytest.approx(0.0)  # east
    assert wrap_pi(3 * math.pi) == pytest.approx(math.pi)
    assert wrap_pi(-3.5 * math.pi) == pytest.approx(0.5 * math.pi)
    np.testing.assert_allclose(wrap_pi(np.array([4.0, -4.0])), [4 - 2 * math.pi, -4 + 2 * math.pi])


def test_rotate_frd_to_ned_matches_the_matrix() -> None:
    from vt_offboard.frames import rotate_frd_to_ned, rotation_ned_frd

    rng = np.random.default_rng(5)
    for _ in range(20):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        v = rng.normal(size=3)
        np.testing.assert_allclose(rotate_frd_to_ned(q, v), rotation_ned_frd(q) @ v, atol=1e-12)
    # facing east (yaw 90°), 1 m/s forward is 1 m/s east
    np.testing.assert_allclose(
        rotate_frd_to_ned(q_wxyz_from_euler_ned(0, 0, math.pi / 2), [1, 0, 0]),
        [0, 1, 0],
        atol=1e-12,
    )
