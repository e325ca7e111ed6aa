"""sitl_mock physics, in-process: each test asserts a number the model must reproduce."""

from __future__ import annotations

import math

import pytest

from sitl_mock.dynamics import Quadrotor, euler_from_q, q_from_euler, rotation_ned_frd
from sitl_mock.rate_loop import RateController, RateGains, allocate
from sitl_mock.vehicle import GRAVITY, VehicleConfigError, VehicleParams

DT = 0.0025
P = VehicleParams()  # PX4 SIH's quadrotor, drag and damping included
IDEAL = VehicleParams.ideal()  # the same without drag and angular damping


def _airborne(params: VehicleParams = P, z: float = -50.0) -> Quadrotor:
    q = Quadrotor(params)
    q.set_pose((0.0, 0.0, z), (1.0, 0.0, 0.0, 0.0))
    return q


def _spin_up(q: Quadrotor, rc: RateController, thrust: float, seconds: float = 1.0) -> None:
    for _ in range(int(seconds / DT)):
        q.step(DT, rc.update(DT, (0.0, 0.0, 0.0), thrust, q.state().rates_frd))


def test_sih_defaults_are_its_parameters() -> None:
    # SIH_MASS, SIH_IXX/IYY/IZZ, SIH_T_MAX, SIH_Q_MAX, SIH_L_ROLL/PITCH, SIH_T_TAU, SIH_KDV, SIH_KDW
    assert (P.mass_kg, P.inertia_kg_m2) == (1.0, (0.025, 0.025, 0.03))
    assert (P.max_thrust_per_rotor_n, P.max_torque_per_rotor_nm) == (5.0, 0.1)
    assert (P.roll_arm_m, P.pitch_arm_m, P.motor_time_constant_s) == (0.2, 0.2, 0.05)
    assert (P.linear_drag_n_per_m_s, P.angular_damping_nm_per_rad_s) == (1.0, 0.025)
    assert P.thrust_curve_quadratic == 0.0
    assert (IDEAL.linear_drag_n_per_m_s, IDEAL.angular_damping_nm_per_rad_s) == (0.0, 0.0)


def test_hover_thrust_equals_the_analytic_value() -> None:
    # m g / (4 T_max) = 9.80665 / 20: one float64 division
    assert P.hover_thrust == pytest.approx(0.4903325, rel=1e-15)
    for thrust, expected in ((P.hover_thrust, 0.0), (1.1 * P.hover_thrust, 0.1 * GRAVITY)):
        q, rc = _airborne(IDEAL), RateController(IDEAL)
        _spin_up(q, rc, thrust, 1.0)  # motors settle (5 time constants)
        v0 = q.state().velocity_ned[2]
        _spin_up(q, rc, thrust, 1.0)
        accel_up = -(q.state().velocity_ned[2] - v0) / 1.0
        # what is left of the motors' lag after 20 time constants (e^(−20) = 2e-9 of the
        # step, ~1e-9 m/s² over the second measured); a collective off by 1e-6 fails
        assert accel_up == pytest.approx(expected, abs=1e-6), f"thrust {thrust}"


def test_rotor_thrust_is_linear_in_the_command_as_in_sih() -> None:
    # SIH: T = T_MAX u per rotor; at u = 0.3 on all four rotors the net upward force is
    # 4 · 5 N · 0.3 − m g = 6 − 9.80665 N: a downward acceleration of 3.80665 m/s² on 1 kg
    q = _airborne(IDEAL)
    for _ in range(int(1.0 / DT)):  # the motor lag settles (20 time constants)
        q.step(DT, (0.3, 0.3, 0.3, 0.3))
    v0 = q.state().velocity_ned[2]
    for _ in range(int(0.5 / DT)):
        q.step(DT, (0.3, 0.3, 0.3, 0.3))
    # the lag's e^(−20) residue over the 0.5 s measured: 3e-10 relative; RK4 is exact here
    assert (q.state().velocity_ned[2] - v0) / 0.5 == pytest.approx(3.80665, rel=1e-8)


def test_a_quadratic_thrust_curve_moves_the_hover_point() -> None:
    v = VehicleParams.ideal(thrust_curve_quadratic=0.5)
    # 0.5 u + 0.5 u² = 0.4903325 → u = 0.60943... (hand: (−0.5 + √(0.25 + 0.980665)) / 1)
    assert v.hover_thrust == pytest.approx(-0.5 + math.sqrt(0.25 + 0.980665), rel=1e-12)  # ulps
    q, rc = _airborne(v), RateController(v)
    _spin_up(q, rc, v.hover_thrust, 1.0)
    v0 = q.state().velocity_ned[2]
    _spin_up(q, rc, v.hover_thrust, 1.0)
    # 1.4e-9 m/s in the second measured (the motors' lag after 20 time constants, as above)
    assert abs(q.state().velocity_ned[2] - v0) < 1e-6, "hovers at the curve's hover point"


def test_free_fall_at_g_until_the_ground_then_no_bounce() -> None:
    q = _airborne(IDEAL, z=-20.0)
    t = 0.0
    while t < 1.5:
        q.step(DT, (0.0, 0.0, 0.0, 0.0))
        t += DT
    s = q.state()
    # RK4 is exact for a constant acceleration: only rounding over 600 steps is left (4.5e-14
    # and 2.6e-14 relative)
    assert s.position_ned[2] == pytest.approx(-20.0 + 0.5 * GRAVITY * t * t, rel=1e-12)
    assert s.velocity_ned[2] == pytest.approx(GRAVITY * t, rel=1e-12)
    for _ in range(int(2.0 / DT)):
        q.step(DT, (0.0, 0.0, 0.0, 0.0))
        assert q.state().position_ned[2] <= 0.0, "sank into the ground"
    s = q.state()
    assert s.on_ground
    assert s.position_ned[2] == 0.0
    assert s.velocity_ned == (0.0, 0.0, 0.0)


def test_linear_drag_of_sih_bounds_the_fall() -> None:
    # m v' = m g − KDV v: v(t) = (m g / KDV)(1 − e^(−KDV t / m)) = 9.80665 (1 − e^(−t)) here
    q = _airborne(P, z=-1e4)
    for _ in range(int(1.5 / DT)):
        q.step(DT, (0.0, 0.0, 0.0, 0.0))
    # RK4 with λh = KDV dt / m = 0.0025 errs by (λh)⁵/120 per step: 600 steps, 5e-13 relative
    # (1.4e-13 seen)
    assert q.state().velocity_ned[2] == pytest.approx(9.80665 * (1 - math.exp(-1.5)), rel=1e-11)


def test_angular_damping_of_sih_slows_a_free_spin() -> None:
    # I_z r' = −KDW r about a principal axis: r(t) = r0 e^(−KDW t / I_z) = 3 e^(−t / 1.2)
    q = _airborne(P, z=-1e4)
    q.set_rates((0.0, 0.0, 3.0))
    for _ in range(int(1.0 / DT)):
        q.step(DT, (0.0, 0.0, 0.0, 0.0))
    # RK4, λh = 0.0025 / 1.2: 400 (λh)⁵/120 = 1.3e-13 relative (1.3e-13 seen)
    assert q.state().rates_frd[2] == pytest.approx(3.0 * math.exp(-1.0 / 1.2), rel=1e-11)


def test_landed_vehicle_is_held_still_by_the_ground() -> None:
    q = Quadrotor(P, yaw_rad=0.7)
    rc = RateController(P)
    start = q.state()
    for _ in range(int(5.0 / DT)):
        q.step(DT, rc.update(DT, (0.3, -0.2, 0.1), 0.3, q.state().rates_frd))
    end = q.state()
    assert end.on_ground
    assert end.position_ned == start.position_ned
    # held exactly (0 seen): 1e-12 only for rounding
    assert euler_from_q(end.q_wxyz) == pytest.approx(euler_from_q(start.q_wxyz), abs=1e-12)


@pytest.mark.parametrize("axis", [0, 1])
def test_commanded_roll_pitch_rate_is_reached_within_the_rise_time(axis: int) -> None:
    q, rc = _airborne(), RateController(P)
    _spin_up(q, rc, P.hover_thrust)
    sp = [0.0, 0.0, 0.0]
    sp[axis] = 1.0
    trace = []
    for _ in range(int(1.0 / DT)):
        q.step(DT, rc.update(DT, tuple(sp), P.hover_thrust, q.state().rates_frd))  # type: ignore[arg-type]
        trace.append(q.state().rates_frd[axis])
    t90 = next(i for i, v in enumerate(trace) if v >= 0.9) * DT
    # P = 0.15 through the mix is 0.15 · 4 · 0.2 m · 5 N / √2 / 0.025 kg m² ≈ 17 /s, plus the
    # 0.05 s motor lag and the 40 Hz gyro filter: ~0.14 s (0.135 s, both axes, deterministic);
    # 0.2 s is 1.5× that (P at two thirds rises in 0.185 s: the settled value below fails it)
    assert t90 < 0.2
    # the integrator (I 0.2) overshoots: 1.0845 at its peak, then settles slowly, +1.41 % left
    # at 1 s (both axes); 1.15 and 0.02 are those with a margin: no integrator (0.944 at 1 s),
    # twice its I (peak 1.175) or two thirds of P (1.0275 at 1 s) fail
    assert max(trace) < 1.15, "overshoot"
    assert trace[-1] == pytest.approx(1.0, abs=0.02)


@pytest.mark.parametrize(
    ("axis", "expected"),
    [
        # P-only steady state against SIH_KDW: Ω/Ω_sp = M/(M + KDW), M the moment per rad/s
        (0, 0.15 * 4 * 0.2 * 5.0 / math.sqrt(2) / (0.15 * 4 * 0.2 * 5.0 / math.sqrt(2) + 0.025)),
        (2, 0.2 * 4 * 0.1 / (0.2 * 4 * 0.1 + 0.025)),  # yaw: M = P · 4 Q_MAX
    ],
)
def test_proportional_rate_loop_settles_where_the_damping_says(axis: int, expected: float) -> None:
    gains = RateGains(i=(0.0, 0.0, 0.0))
    q, rc = _airborne(), RateController(P, gains)
    _spin_up(q, rc, P.hover_thrust)
    sp = [0.0, 0.0, 0.0]
    sp[axis] = 0.5
    for _ in range(int(4.0 / DT)):
        q.step(DT, rc.update(DT, tuple(sp), P.hover_thrust, q.state().rates_frd))  # type: ignore[arg-type]
    # settled: the slower, yaw transient (its 2 Hz torque filter) falls by ×150 per second,
    # 7.8e-3 at 1 s, 3.8e-7 at 3 s, 2.4e-9 at 4 s (roll 1e-14); a mix column off by 1 % moves
    # the ratio by 6e-4 and fails
    assert q.state().rates_frd[axis] / 0.5 == pytest.approx(expected, rel=1e-6)


def test_rate_pid_has_no_derivative_kick_and_a_clamped_integrator() -> None:
    rc = RateController(P)
    rc.update(DT, (0.0, 0.0, 0.0), 0.5, (0.0, 0.0, 0.0))
    rc.update(DT, (1.0, 0.0, 0.0), 0.5, (0.0, 0.0, 0.0))
    # D acts on the measured rate, not the error: a setpoint step gives P e only (0.15 · 1)
    assert rc.torque_sp[0] == pytest.approx(0.15, rel=1e-9)  # exact arithmetic, rounding only
    for _ in range(int(20.0 / DT)):  # held still: the integral winds up to MC_RR_INT_LIM = 0.3
        rc.update(DT, (1.0, 0.0, 0.0), 0.5, (0.0, 0.0, 0.0))
    assert rc.torque_sp[0] == pytest.approx(0.15 + 0.3, rel=1e-9)  # the clamp: exact


def test_rate_integrator_stops_in_the_saturated_direction() -> None:
    rc = RateController(P, RateGains(p=(1.0, 1.0, 0.2)))
    for _ in range(int(2.0 / DT)):  # P e = 3.5 alone is far beyond the mix's range
        rc.update(DT, (3.5, 0.0, 0.0), 0.5, (0.0, 0.0, 0.0))
    # One step integrates before the allocator reports the saturation: I · i_factor · e · dt =
    # 0.2 · (1 − (3.5 / 400°/s)²) · 3.5 · 0.0025 = 0.00131 (seen), then nothing. 0.002 is less
    # than two steps' worth (0.0026): one more step of wind-up fails.
    assert rc.torque_sp[0] == pytest.approx(3.5, abs=0.002), "no wind-up while saturated"


def test_positive_frd_roll_rate_lowers_the_right_side() -> None:
    q, rc = _airborne(), RateController(P)
    _spin_up(q, rc, P.hover_thrust)
    for _ in range(int(0.3 / DT)):
        q.step(DT, rc.update(DT, (1.0, 0.0, 0.0), P.hover_thrust, q.state().rates_frd))
    R = rotation_ned_frd(q.state().q_wxyz)
    right_wing_down = R[2][1]  # NED z (down) component of the body y (right) axis
    # the sign is the claim: 0.3 s at 1 rad/s after the 0.135 s rise rolls 0.23 rad (seen);
    # 0.05 is clear of zero and of a rate loop that never rose
    assert right_wing_down > 0.05
    roll, _, _ = euler_from_q(q.state().q_wxyz)
    assert roll > 0.05


def test_positive_frd_yaw_rate_turns_clockwise_seen_from_above() -> None:
    q, rc = _airborne(), RateController(P)
    _spin_up(q, rc, P.hover_thrust)
    for _ in range(int(0.8 / DT)):
        q.step(DT, rc.update(DT, (0.0, 0.0, 1.0), P.hover_thrust, q.state().rates_frd))
    # heading increases: north → east; 0.8 s at 1 rad/s, the slower yaw rise: 0.41 rad (seen),
    # 0.2 clear of zero (the sign is the claim)
    assert euler_from_q(q.state().q_wxyz)[2] > 0.2


def test_angular_momentum_is_conserved_in_a_torque_free_spin() -> None:
    q = _airborne(IDEAL, z=-1e4)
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
    # RK4 at |Ω| dt ≈ 0.009 rad per step: its O(dt⁴) drift over 1200 steps is 3e-13 in |L| and
    # 9e-16 in E (seen); 1e-10 is far above both and far below a missing gyroscopic term
    assert math.dist(L0, L1) / math.hypot(*L0) < 1e-10
    assert pytest.approx(E0, rel=1e-10) == E1
    assert q.state().rates_frd != (1.0, -2.0, 3.0), "the gyroscopic term must move the rates"


def _achieved(motors: tuple[float, ...]) -> tuple[float, float, float, float]:
    """Roll, pitch, yaw (N m) and collective (N) of SIH's quad for motor commands ``u``."""
    u0, u1, u2, u3 = motors
    return (
        0.2 * 5.0 * (-u0 + u1 + u2 - u3),
        0.2 * 5.0 * (u0 - u1 + u2 - u3),
        0.1 * (u0 + u1 - u2 - u3),
        5.0 * (u0 + u1 + u2 + u3),
    )


def test_mixer_unsaturated_is_the_normalised_pseudo_inverse() -> None:
    a = allocate(0.5, (0.1, 0.0, 0.0))
    d = 0.1 / math.sqrt(2)  # PX4's roll column is ±1/√2 for the square quad-X
    assert a.motors == pytest.approx((0.5 - d, 0.5 + d, 0.5 + d, 0.5 - d), abs=1e-12)
    assert a.unallocated_torque == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
    roll, pitch, yaw, total = _achieved(a.motors)
    assert (roll, pitch, yaw, total) == pytest.approx((4 * d, 0.0, 0.0, 10.0), abs=1e-12)


def test_mixer_gives_up_yaw_first() -> None:
    # u = 0.5 ± 0.212 (roll) ± 0.8 (yaw): yaw is cut by 0.512 (rotor 4 to 0, rotor 2 to 1.0),
    # roll untouched (hand-worked through PX4's desaturation): rotor 2 at 0.5 + 0.3/√2 has
    # 0.5 − 0.3/√2 of room, so 0.8 − (0.5 − 0.3/√2) = 0.5121320 of the yaw is not given
    a = allocate(0.5, (0.3, 0.0, 0.8))
    assert all(0.0 <= m <= 1.0 for m in a.motors)
    assert a.unallocated_torque[0] == pytest.approx(0.0, abs=1e-9)  # exact: rounding only
    assert a.unallocated_torque[2] == pytest.approx(0.8 - (0.5 - 0.3 / math.sqrt(2)), abs=1e-12)
    assert _achieved(a.motors)[0] == pytest.approx(0.3 * 4 / math.sqrt(2), rel=1e-9)


def test_mixer_lowers_but_never_raises_the_collective() -> None:
    a = allocate(0.95, (0.2, 0.0, 0.0))  # 0.95 + 0.141 > 1: the collective comes down
    assert max(a.motors) == pytest.approx(1.0, abs=1e-12)
    assert sum(a.motors) / 4 == pytest.approx(0.95 - 0.2 / math.sqrt(2) + 0.05, abs=1e-9)
    assert a.unallocated_torque[0] == pytest.approx(0.0, abs=1e-9)
    a = allocate(0.05, (0.2, 0.0, 0.0))  # 0.05 − 0.141 < 0: roll is cut, thrust is kept
    assert sum(a.motors) / 4 == pytest.approx(0.05, abs=1e-9)
    assert min(a.motors) == pytest.approx(0.0, abs=1e-12)
    assert a.unallocated_torque[0] == pytest.approx(0.2 - 0.05 * math.sqrt(2), abs=1e-9)


H = math.sqrt(0.5)  # cos 45° = sin 45°
HAND_Q = [
    # (roll, pitch, yaw) → q_wxyz by hand, and R_ned_frd's columns: where FRD x, y, z point
    # yaw 90°: q = (cos 45°, 0, 0, sin 45°); forward → east, right → south, down → down
    ((0.0, 0.0, math.pi / 2), (H, 0.0, 0.0, H), ((0, 1, 0), (-1, 0, 0), (0, 0, 1))),
    # roll 90° right: q = (cos 45°, sin 45°, 0, 0); forward → north, right → down, down → west
    ((math.pi / 2, 0.0, 0.0), (H, H, 0.0, 0.0), ((1, 0, 0), (0, 0, 1), (0, -1, 0))),
    # pitch 30° up: q = (cos 15°, 0, sin 15°, 0); forward → (cos 30°, 0, −sin 30°): north and up
    (
        (0.0, math.pi / 6, 0.0),
        (math.cos(math.pi / 12), 0.0, math.sin(math.pi / 12), 0.0),
        ((math.sqrt(3) / 2, 0, -0.5), (0, 1, 0), (0.5, 0, math.sqrt(3) / 2)),
    ),
    # yaw 90° then roll 90° (ZYX): (H,0,0,H) ⊗ (H,H,0,0) = (½, ½, ½, ½) (Hamilton product);
    # facing east, rolled right: forward → east, right → down, down → north (thrust, up the
    # body, points south: to the right of a vehicle facing east)
    ((math.pi / 2, 0.0, math.pi / 2), (0.5, 0.5, 0.5, 0.5), ((0, 1, 0), (0, 0, 1), (1, 0, 0))),
]


@pytest.mark.parametrize(("euler", "q_hand", "axes"), HAND_Q)
def test_euler_quaternion_and_rotation_hand_worked(
    euler: tuple[float, float, float],
    q_hand: tuple[float, ...],
    axes: tuple[tuple[float, ...], ...],
) -> None:
    assert q_from_euler(*euler) == pytest.approx(q_hand, abs=1e-12)
    assert euler_from_q(q_hand) == pytest.approx(euler, abs=1e-12)  # 2e-16 seen: rounding
    R = rotation_ned_frd(q_hand)
    for j, axis in enumerate(axes):  # column j of R: body axis j in NED, component by component
        assert [R[i][j] for i in range(3)] == pytest.approx(list(axis), abs=1e-12)


def test_body_rates_turn_the_body_about_its_own_axes() -> None:
    """A constant roll rate about a principal axis, torque-free, from a 90° yaw: the attitude
    after π/2 s at 1 rad/s is the ZYX product worked by hand above, q = (½, ½, ½, ½): the roll is
    about the body's own x axis (now east), not the world's north. A yaw spin from level gives
    q(t) = (cos(r t/2), 0, 0, sin(r t/2))."""
    q = _airborne(IDEAL, z=-1e4)
    q.set_pose((0.0, 0.0, -1e4), (H, 0.0, 0.0, H))
    q.set_rates((1.0, 0.0, 0.0))
    steps = 2000
    for _ in range(steps):
        q.step(math.pi / 2 / steps, (0.0, 0.0, 0.0, 0.0))
    assert q.state().rates_frd == pytest.approx((1.0, 0.0, 0.0), abs=1e-12)
    # RK4 on q̇ = ½ q ⊗ Ω at ½ Ω h = 3.9e-4 errs by its (½ Ω h)⁵/120 per step, 1e-16 over the
    # 2000 steps: rounding dominates (2.4e-15 seen)
    assert q.state().q_wxyz == pytest.approx((0.5, 0.5, 0.5, 0.5), abs=1e-12)
    q = _airborne(IDEAL, z=-1e4)
    q.set_rates((0.0, 0.0, 0.4))
    for _ in range(1000):
        q.step(0.001, (0.0, 0.0, 0.0, 0.0))
    # (3.6e-16 seen: rounding, as above)
    assert q.state().q_wxyz == pytest.approx((math.cos(0.2), 0.0, 0.0, math.sin(0.2)), abs=1e-12)


def test_vehicle_file_and_its_errors(tmp_path) -> None:  # type: ignore[no-untyped-def]
    f = tmp_path / "v.toml"
    f.write_text("[vehicle]\nmass_kg = 1.5\ninertia_kg_m2 = [0.03, 0.03, 0.05]\n")
    v = VehicleParams.from_file(f)
    assert v.mass_kg == 1.5
    assert v.hover_thrust == pytest.approx(1.5 * GRAVITY / 20, rel=1e-15)  # one division
    f.write_text("mass_kg = 1.5\nwings = 2\n")
    with pytest.raises(VehicleConfigError, match="unknown vehicle parameters"):
        VehicleParams.from_file(f)
    with pytest.raises(VehicleConfigError, match="cannot hover"):
        VehicleParams(mass_kg=3.0)
