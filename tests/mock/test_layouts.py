"""The kernels' flat buffers, named once per module (``POS``, ``ST_RATE``, ``G_HOVER_THRUST``,
``B_GPS_PERIOD``, …; issue 22): each named place holds what its name says, judged against
something independent of the names: free-fall physics for the rigid body's state, the
dataclass fields the gain buffers are built from, the estimator's configuration."""

from __future__ import annotations

import math

from sitl_mock import dynamics, estimator, flight_control, rate_loop
from sitl_mock.dynamics import Quadrotor
from sitl_mock.estimator import Estimator, EstimatorConfig
from sitl_mock.flight_control import PositionController
from sitl_mock.rate_loop import RateController, RateGains
from sitl_mock.vehicle import GRAVITY, VehicleParams


def test_the_rigid_body_state_falls_freely_where_its_names_say() -> None:
    """Rotors off, no drag, at rest 50 m up, level and yawed: one RK4 step is free fall
    (v_z = g dt, z = z0 + ½ g dt², exact for constant acceleration), the attitude and the rates
    stay, the accelerometer reads zero (free fall) and the rotors stay off."""
    quad = Quadrotor(VehicleParams.ideal())
    yaw = 0.7
    q0 = dynamics.q_from_euler(0.0, 0.0, yaw)
    quad.set_pose((1.0, -2.0, -50.0), q0)
    dt = 0.01
    quad.step(dt, (0.0, 0.0, 0.0, 0.0))
    s = quad.state()
    assert s.position_ned[:2] == (1.0, -2.0)
    # RK4 is exact for a constant acceleration and rotation-free: the tolerances below are
    # rounding (0 seen), far below any other buffer place's value
    assert math.isclose(s.position_ned[2], -50.0 + 0.5 * GRAVITY * dt * dt, rel_tol=1e-12)
    assert s.velocity_ned[:2] == (0.0, 0.0)
    assert math.isclose(s.velocity_ned[2], GRAVITY * dt, rel_tol=1e-12)
    assert all(math.isclose(a, b, abs_tol=1e-12) for a, b in zip(s.q_wxyz, q0, strict=True))
    assert s.rates_frd == (0.0, 0.0, 0.0)
    assert s.rotor_speed == (0.0, 0.0, 0.0, 0.0)
    assert all(abs(a) < 1e-9 for a in s.accel_frd), s.accel_frd  # 0 against g = 9.8: rounding
    assert not s.on_ground
    assert dynamics.N_STATE == dynamics.ROTOR_STATE + 4 == dynamics.ACCEL
    assert dynamics.N_BUFFER == dynamics.ACCEL + 3


def test_a_spin_keeps_its_rates_and_turns_the_attitude_about_body_z() -> None:
    """Torque-free about a principal axis, rotors off: the yaw rate stays, and after dt the
    heading has turned by r dt (the rates' place and the quaternion's place both named)."""
    quad = Quadrotor(VehicleParams.ideal())
    quad.set_pose((0.0, 0.0, -50.0), (1.0, 0.0, 0.0, 0.0))
    quad.set_rates((0.0, 0.0, 0.5))
    quad.step(0.01, (0.0, 0.0, 0.0, 0.0))
    s = quad.state()
    assert math.isclose(s.rates_frd[2], 0.5, rel_tol=1e-12)  # torque-free: exact
    # RK4's truncation of the half-angle turn, 2 (½ r dt)⁵/120 = 1.6e-15 rad (seen): 3e-13
    # relative; rel 1e-11 is far below a wrong place's value
    assert math.isclose(dynamics.euler_from_q(s.q_wxyz)[2], 0.5 * 0.01, rel_tol=1e-11)


def test_the_rate_gains_sit_where_the_rate_loop_reads_them() -> None:
    params = VehicleParams()
    gains = RateGains(
        p=(0.11, 0.12, 0.13),
        i=(0.21, 0.22, 0.23),
        d=(0.031, 0.032, 0.033),
        k=(1.1, 1.2, 1.3),
        ff=(0.01, 0.02, 0.03),
        i_limit=(0.31, 0.32, 0.33),
    )
    rc = RateController(params, gains)
    rc.update(0.0025, (0.0, 0.0, 0.0), 0.5, (0.0, 0.0, 0.0))  # builds the gain buffer
    g = rc._g
    for start, values in (
        (rate_loop.G_K, gains.k),
        (rate_loop.G_P, gains.p),
        (rate_loop.G_I, gains.i),
        (rate_loop.G_D, gains.d),
        (rate_loop.G_FF, gains.ff),
        (rate_loop.G_I_LIMIT, gains.i_limit),
    ):
        assert tuple(g[start : start + 3]) == values
    assert g[rate_loop.G_RATE_LIMIT] == params.max_rate_rad_s
    assert len(g) == rate_loop.G_RATE_LIMIT + 1
    alpha = 1.0 - math.exp(-2.0 * math.pi * gains.gyro_cutoff_hz * 0.0025)
    assert math.isclose(g[rate_loop.G_ALPHA_GYRO], alpha, rel_tol=1e-15)  # the same formula
    # the state: the filters start on the first sample, then the gyro's place holds it
    assert len(rc._st) == rate_loop.N_ST
    rc.update(0.0025, (0.0, 0.0, 0.0), 0.5, (0.4, -0.2, 0.1))
    gyro = rc._st[rate_loop.ST_GYRO_PREV : rate_loop.ST_GYRO_PREV + 3]
    assert tuple(gyro) == (0.4, -0.2, 0.1)
    assert rc._st[rate_loop.ST_UNSTARTED] == 0.0


def test_the_position_gains_sit_where_the_cascade_reads_them() -> None:
    pc = PositionController(hover_thrust=0.42, max_tilt_rad=0.5)
    g = pc._g
    assert tuple(g[flight_control.G_KP_POS : flight_control.G_KP_POS + 3]) == pc.kp_pos
    assert tuple(g[flight_control.G_KP_VEL : flight_control.G_KP_VEL + 3]) == pc.kp_vel
    assert tuple(g[flight_control.G_KI_VEL : flight_control.G_KI_VEL + 3]) == pc.ki_vel
    assert g[flight_control.G_MAX_VEL_XY] == pc.max_vel_xy_m_s
    assert g[flight_control.G_MAX_VEL_UP] == pc.max_vel_up_m_s
    assert g[flight_control.G_MAX_VEL_DOWN] == pc.max_vel_down_m_s
    assert g[flight_control.G_MAX_TILT] == 0.5
    assert g[flight_control.G_HOVER_THRUST] == 0.42
    assert len(g) == flight_control.N_G


def test_the_estimator_buffer_holds_its_configuration_where_named() -> None:
    cfg = EstimatorConfig(gps_rate_hz=5.0, fix_smoothing_s=0.25, attitude_offset_deg=2.0)
    est = Estimator(cfg, seed=3)
    b = est._buf
    assert len(b) == estimator.N_B
    assert b[estimator.B_GPS_PERIOD] == 1.0 / 5.0
    assert b[estimator.B_FIX_SMOOTHING] == 0.25
    assert b[estimator.B_RATES_NOISE] == cfg.rates_noise_rad_s
    assert b[estimator.B_ACCEL_NOISE] == cfg.accel_noise_m_s2
    tilt = math.hypot(b[estimator.B_TILT0], b[estimator.B_TILT0 + 1])
    assert math.isclose(tilt, math.radians(2.0), rel_tol=1e-12)  # hypot(r cos φ, r sin φ) = r
    # made, the slow processes have been stepped once: their values are tick 1's sample
    nxt = estimator.B_SLOW_NEXT
    assert b[nxt + estimator.SLOW_YAW] == est._yaw_walk.x
    pos = b[nxt + estimator.SLOW_POS : nxt + estimator.SLOW_POS + 3]
    assert tuple(pos) == tuple(p.x for p in est._pos_walk)
    # just before tick 1 the errors have been interpolated almost all the way to that sample:
    # the heading error is the yaw walk's, the velocity error the velocity walk's, the tilt
    # error the start-up tilt plus the tilt walk
    yaw_x, vel_x, tilt_x = est._yaw_walk.x, [v.x for v in est._vel_walk], est._tilt_walk[0].x
    # 1e-12 of a tick short of tick 1, each is off by 1e-12 of its change over a tick (≤ 3e-12
    # relative seen); a wrong place reads another process, off by the whole value
    _, e_v, e_a = est.errors(0.2 * (1.0 - 1e-12))
    assert math.isclose(e_a[2], yaw_x, rel_tol=1e-9, abs_tol=1e-12)
    for got, want in zip(e_v, vel_x, strict=True):
        assert math.isclose(got, want, rel_tol=1e-9, abs_tol=1e-12)
    tilt0 = b[estimator.B_TILT0]
    assert math.isclose(e_a[0], tilt0 + tilt_x, rel_tol=1e-9, abs_tol=1e-12)
