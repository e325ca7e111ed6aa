"""sitl_mock physics, in-process: each test asserts a number the model must reproduce."""

from __future__ import annotations

import math

import pytest

from sitl_mock.dynamics import Quadrotor, euler_from_q, q_from_euler, rotation_ned_frd
from sitl_mock.rate_loop import RateController, mix
from sitl_mock.vehicle import GRAVITY, VehicleConfigError, VehicleParams

DT = 0.0025
P = VehicleParams()


def _airborne(params: VehicleParams = P, z: float = -50.0) -> Quadrotor:
    q = Quadrotor(params)
    q.set_pose((0.0, 0.0, z), (1.0, 0.0, 0.0, 0.0))
    return q


def _spin_up(q: Quadrotor, rc: RateController, thrust: float, seconds: float = 1.0) -> None:
    for _ in range(int(seconds / DT)):
        q.step(DT, rc.update(DT, (0.0, 0.0, 0.0), thrust, q.state().rates_frd))


def test_hover_thrust_equals_the_analytic_value() -> None:
    assert P.hover_thrust == pytest.approx(1.0 * GRAVITY / (4 * 5.0))
    for thrust, expected in ((P.hover_thrust, 0.0), (1.1 * P.hover_thrust, 0.1 * GRAVITY)):
        q, rc = _airborne(), RateController(P)
        _spin_up(q, rc, thrust, 1.0)  # motors settle (5 time constants)
        v0 = q.state().velocity_ned[2]
        _spin_up(q, rc, thrust, 1.0)
        accel_up = -(q.state().velocity_ned[2] - v0) / 1.0
        assert accel_up == pytest.approx(expected, abs=1e-3), f"thrust {thrust}"


def test_free_fall_at_g_until_the_ground_then_no_bounce() -> None:
    q = _airborne(z=-20.0)
    t = 0.0
    while t < 1.5:
        q.step(DT, (0.0, 0.0, 0.0, 0.0))
        t += DT
    s = q.state()
    assert s.position_ned[2] == pytest.approx(-20.0 + 0.5 * GRAVITY * t * t, rel=1e-9)
    assert s.velocity_ned[2] == pytest.approx(GRAVITY * t, rel=1e-9)
    for _ in range(int(2.0 / DT)):
        q.step(DT, (0.0, 0.0, 0.0, 0.0))
        assert q.state().position_ned[2] <= 0.0, "sank into the ground"
    s = q.state()
    assert s.on_ground
    assert s.position_ned[2] == 0.0
    assert s.velocity_ned == (0.0, 0.0, 0.0)


def test_landed_vehicle_is_held_still_by_the_ground() -> None:
    q = Quadrotor(P, yaw_rad=0.7)
    rc = RateController(P)
    start = q.state()
    for _ in range(int(5.0 / DT)):
        q.step(DT, rc.update(DT, (0.3, -0.2, 0.1), 0.3, q.state().rates_frd))
    end = q.state()
    assert end.on_ground
    assert end.position_ned == start.position_ned
    assert euler_from_q(end.q_wxyz) == pytest.approx(euler_from_q(start.q_wxyz), abs=1e-12)


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_commanded_body_rate_is_reached_within_the_rise_time(axis: int) -> None:
    q, rc = _airborne(), RateController(P)
    _spin_up(q, rc, P.hover_thrust)
    sp = [0.0, 0.0, 0.0]
    sp[axis] = 1.0
    trace = []
    for _ in range(int(1.0 / DT)):
        q.step(DT, rc.update(DT, tuple(sp), P.hover_thrust, q.state().rates_frd))  # type: ignore[arg-type]
        trace.append(q.state().rates_frd[axis])
    t90 = next(i for i, v in enumerate(trace) if v >= 0.9) * DT
    # roll/pitch: motor lag 0.05 s and k_p = 18/s give ~0.13 s; yaw (k_p = 6/s) ~0.3 s
    assert t90 < (0.2 if axis < 2 else 0.4)
    assert max(trace) < 1.15, "overshoot"
    assert trace[-1] == pytest.approx(1.0, abs=0.02)


def test_positive_frd_roll_rate_lowers_the_right_side() -> None:
    q, rc = _airborne(), RateController(P)
    _spin_up(q, rc, P.hover_thrust)
    for _ in range(int(0.3 / DT)):
        q.step(DT, rc.update(DT, (1.0, 0.0, 0.0), P.hover_thrust, q.state().rates_frd))
    R = rotation_ned_frd(q.state().q_wxyz)
    right_wing_down = R[2][1]  # NED z (down) component of the body y (right) axis
    assert right_wing_down > 0.05
    roll, _, _ = euler_from_q(q.state().q_wxyz)
    assert roll > 0.05


def test_positive_frd_yaw_rate_turns_clockwise_seen_from_above() -> None:
    q, rc = _airborne(), RateController(P)
    _spin_up(q, rc, P.hover_thrust)
    for _ in range(int(0.8 / DT)):
        q.step(DT, rc.update(DT, (0.0, 0.0, 1.0), P.hover_thrust, q.state().rates_frd))
    assert euler_from_q(q.state().q_wxyz)[2] > 0.2  # heading increases: north → east


def test_angular_momentum_is_conserved_in_a_torque_free_spin() -> None:
    q = _airborne(z=-1e4)
    q.set_rates((1.0, -2.0, 3.0))
    Ix, Iy, Iz = P.inertia_kg_m2

    def momentum() -> tuple[tuple[float, ...], float]:
        s = q.state()
        R = rotation_ned_frd(s.q_wxyz)
        Lb = (Ix * s.rates_frd[0], Iy * s.rates_frd[1], Iz * s.rates_frd[2])
        L = tuple(sum(R[i][j] * Lb[j] for j in range(3)) for i in range(3))
        E = 0.5 * sum(Ii * w * w for Ii, w in zip(P.inertia_kg_m2, s.rates_frd, strict=True))
        return L, E

    L0, E0 = momentum()
    for _ in range(int(3.0 / DT)):
        q.step(DT, (0.0, 0.0, 0.0, 0.0))
    L1, E1 = momentum()
    assert math.dist(L0, L1) / math.hypot(*L0) < 1e-7
    assert pytest.approx(E0, rel=1e-7) == E1
    assert q.state().rates_frd != (1.0, -2.0, 3.0), "the gyroscopic term must move the rates"


def test_mixer_keeps_rotors_in_range_and_gives_up_yaw_first() -> None:
    Tmax = P.max_thrust_per_rotor_n
    thrusts, sat = mix(P, 0.5, (0.05, 0.0, 0.5))
    assert all(0.0 <= t <= Tmax for t in thrusts)
    assert sat.yaw
    d = P.arm_length_m / math.sqrt(2)
    roll = d * (-thrusts[0] + thrusts[1] + thrusts[2] - thrusts[3])
    assert roll == pytest.approx(0.05, rel=1e-9), "roll torque kept while yaw saturates"
    thrusts, sat = mix(P, 0.5, (0.0, 0.0, 0.01))
    assert not sat.yaw and not sat.roll_pitch
    assert sum(thrusts) == pytest.approx(0.5 * 4 * Tmax)


def test_euler_quaternion_round_trip() -> None:
    for angles in ((0.1, -0.2, 0.3), (-1.0, 0.5, -2.5), (0.0, 0.0, math.pi - 1e-9)):
        assert euler_from_q(q_from_euler(*angles)) == pytest.approx(angles, abs=1e-9)


def test_vehicle_file_and_its_errors(tmp_path) -> None:  # type: ignore[no-untyped-def]
    f = tmp_path / "v.toml"
    f.write_text("[vehicle]\nmass_kg = 1.5\ninertia_kg_m2 = [0.03, 0.03, 0.05]\n")
    v = VehicleParams.from_file(f)
    assert v.mass_kg == 1.5
    assert v.hover_thrust == pytest.approx(1.5 * GRAVITY / 20)
    f.write_text("mass_kg = 1.5\nwings = 2\n")
    with pytest.raises(VehicleConfigError, match="unknown vehicle parameters"):
        VehicleParams.from_file(f)
    with pytest.raises(VehicleConfigError, match="cannot hover"):
        VehicleParams(mass_kg=3.0)
