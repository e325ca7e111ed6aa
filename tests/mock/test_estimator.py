"""The mock's estimator model (sitl_mock.estimator) and the realistic defaults over UDP."""

from __future__ import annotations

import itertools
import math
import time

import pytest

from sitl_mock.dynamics import BodyState, q_from_euler, rotation_ned_frd
from sitl_mock.endpoint import MockConfig
from sitl_mock.estimator import Estimator, EstimatorConfig
from tests.mock.client import Client
from tests.mock.conftest import make_mock, wait_ready, wait_sim

TRUTH = BodyState(
    (1.0, -2.0, -3.0),
    (0.5, 0.0, -0.2),
    q_from_euler(0.1, -0.05, 0.7),
    (0.01, 0.02, 0.03),
    (0.5, 0.5, 0.5, 0.5),
    (0.0, 0.0, -9.8),
    False,
)


def _tilt_error_rad(est: BodyState) -> float:
    """Angle between the estimated and the true body z axes."""
    a, b = rotation_ned_frd(est.q_wxyz), rotation_ned_frd(TRUTH.q_wxyz)
    dot = sum(a[i][2] * b[i][2] for i in range(3))
    return math.acos(max(-1.0, min(1.0, dot)))


def test_the_estimate_is_a_function_of_seed_and_time_not_of_how_often_it_is_asked() -> None:
    dense, sparse = Estimator(EstimatorConfig(), 7), Estimator(EstimatorConfig(), 7)
    times = [k * 0.0025 for k in range(int(22.0 / 0.0025))]
    got_dense = [dense.estimate(t, TRUTH) for t in times]  # every physics step
    for i in range(0, len(times), 148):  # every 0.37 s only
        assert sparse.estimate(times[i], TRUTH) == got_dense[i]
    other = Estimator(EstimatorConfig(), 8)
    assert other.estimate(5.0, TRUTH) != Estimator(EstimatorConfig(), 7).estimate(5.0, TRUTH)


def test_time_going_back_restarts_the_processes_as_after_a_reboot() -> None:
    est = Estimator(EstimatorConfig(), 3)
    first = [est.estimate(0.1 * k, TRUTH) for k in range(50)]
    again = [est.estimate(0.1 * k, TRUTH) for k in range(50)]
    assert first == again


def test_off_reports_the_truth_exactly() -> None:
    est = Estimator(EstimatorConfig.off(), 3)
    assert all(est.estimate(0.01 * k, TRUTH) is TRUTH for k in range(100))


def test_error_statistics_are_the_configured_ones() -> None:
    cfg = EstimatorConfig()
    est = Estimator(cfg, 11)
    ex, evx, tilt = [], [], []
    for k in range(int(3600.0 / 0.1)):  # one simulated hour sampled at 10 Hz
        e = est.estimate(0.1 * k, TRUTH)
        ex.append(e.position_ned[0] - TRUTH.position_ned[0])
        evx.append(e.velocity_ned[0] - TRUTH.velocity_ned[0])
        tilt.append(_tilt_error_rad(e))

    def std(xs: list[float]) -> float:
        m = sum(xs) / len(xs)
        return math.sqrt(sum((x - m) ** 2 for x in xs) / (len(xs) - 1))

    # The tolerances are the sampling error of one record of length T = 1 h: a Gauss–Markov
    # process of correlation time τ has a sample std with relative σ ½√(2τ/T) and a sample mean
    # with σ_x √(2τ/T) (300 seeds agree: 0.055, 0.021 and 0.021 below).
    # The walk (0.2 m) dominates the smoothed GPS noise: total std √(0.2² + small²), +1 %.
    # 4σ of the sample std for τ = 20 s: 4 · ½√(40 / 3600) = 0.21.
    assert std(ex) == pytest.approx(cfg.position_walk_xy_m, rel=0.22)
    # τ = 3 s: 4 · ½√(6 / 3600) = 0.082, plus the −0.7 % of the walk's linear interpolation
    # between 8 Hz ticks (a mid-tick sample has variance (1 + e^(−0.125/3)) / 2 of σ²)
    assert std(evx) == pytest.approx(cfg.velocity_walk_m_s, rel=0.09)
    # The tilt error wanders about the fixed start-up offset of 1.5°: the median of
    # |offset + 2-D walk (0.5° per axis)| (a Rice distribution) sits ~0.09° above the offset
    # and spreads by 0.045° from record to record (τ = 5 s; 300 seeds: +0.094 ± 0.045°), so
    # 0.3° is that bias plus 4.5σ.
    median_tilt = sorted(tilt)[len(tilt) // 2]
    assert math.degrees(median_tilt) == pytest.approx(cfg.attitude_offset_deg, abs=0.3)
    # the sample mean: σ = 0.2 m · √(40 / 3600) = 0.021 m; 0.1 m is 4.8σ
    assert sum(ex) / len(ex) == pytest.approx(0.0, abs=0.1), "a walk about the truth, no bias"


def test_gps_fixes_come_in_smoothed_not_as_steps() -> None:
    est = Estimator(EstimatorConfig(), 5)
    xs = [est.estimate(k * 0.0025, TRUTH).position_ned[0] for k in range(int(60.0 / 0.0025))]
    # A fix's 3 cm noise arriving as a step would jump by centimetres (12 cm at the worst of
    # this minute with fix_smoothing_s → 0). Smoothed, one 2.5 ms step moves by the walk's slope
    # between ticks (its 2.2 cm innovation per 0.125 s tick over 50 steps: 0.45 mm σ, ~1.5 mm at
    # the worst of 480 ticks) plus dt / 0.3 s of the fix's remaining 3.3 cm σ (0.3 mm σ): the
    # largest step is 1.7 mm here and at most 2.1 mm over seeds 0–39. 3 mm is that, and a
    # tenth of an unsmoothed fix's step.
    assert max(abs(b - a) for a, b in itertools.pairwise(xs)) < 0.003


def test_sih_like_defaults_over_udp_report_an_estimate_and_mpc_thr_hover_half() -> None:
    with make_mock(ideal=False) as mock:
        c = Client(mock.address)
        try:
            wait_ready(mock)
            # m g / (4 T_max) = 9.80665 / 20, one float64 division
            assert mock.config.vehicle.hover_thrust == pytest.approx(0.4903325, rel=1e-15)
            t0 = time.monotonic()
            c.conn.mav.param_request_read_send(1, 1, b"MPC_THR_HOVER", -1)
            pv = c.wait_for("PARAM_VALUE", lambda m: m.param_id == "MPC_THR_HOVER", since=t0)
            # 0.5 is exact in float32 (PARAM_VALUE's type): only the 0.4903 of a bug is far off
            assert pv.param_value == pytest.approx(0.5, abs=1e-7), "PX4's default, not 0.4903"
            t0 = time.monotonic()
            wait_sim(mock, 1.0)
            ofs = mock.config.local_origin_offset_ned
            err = [
                math.dist((m.x, m.y, m.z), ofs)  # the vehicle sits at the true origin
                for m in c.of_type("LOCAL_POSITION_NED", since=t0)
            ]
            assert len(err) > 10  # 29–31 at 30 Hz (35, 35, 30 ms on the 5 ms grain) in 1 s
            # Not the truth: every sample carries a fix's noise (3 cm xy, 6 cm z, σ) on top of
            # the walk, so a 3-D error under 1 mm has odds below (1 mm / 3 cm)³ per sample.
            assert min(err) > 1e-3, "the reported position is not the truth"
            # But an estimate of it: the walks are stationary with σ (xy, xy, z) and the fix
            # noise adds its own; 4 σ of their 3-D sum is exceeded with odds below 1e-3.
            e = mock.config.estimator
            sigma = math.hypot(
                e.position_walk_xy_m,
                e.position_walk_xy_m,
                e.position_walk_z_m,
                e.position_noise_xy_m,
                e.position_noise_xy_m,
                e.position_noise_z_m,
            )
            assert max(err) < 4 * sigma, f"but an estimate of it (4 σ = {4 * sigma:.2f} m)"
            assert mock.truth().position_ned == (0.0, 0.0, 0.0)
        finally:
            c.close()


def test_the_ideal_mock_reports_the_truth_and_the_true_hover() -> None:
    with make_mock() as mock:  # MockConfig.ideal
        c = Client(mock.address)
        try:
            wait_ready(mock)
            assert mock.config == MockConfig.ideal(
                bind=mock.config.bind, target=None, speedup=mock.config.speedup
            )
            t0 = time.monotonic()
            c.conn.mav.param_request_read_send(1, 1, b"MPC_THR_HOVER", -1)
            pv = c.wait_for("PARAM_VALUE", lambda m: m.param_id == "MPC_THR_HOVER", since=t0)
            # the true hover thrust rounded to PARAM_VALUE's float32: within 2⁻²⁴ relative
            assert pv.param_value == pytest.approx(0.4903325, rel=2**-24)
            t0 = time.monotonic()
            wait_sim(mock, 0.5)
            ofs = mock.config.local_origin_offset_ned
            msgs = c.of_type("LOCAL_POSITION_NED", since=t0)
            assert msgs
            # the truth (0, 0, 0) plus the origin offset (0, 0, −0.3), in LOCAL_POSITION_NED's
            # float32: −0.3 rounds by 2⁻²⁴ · 0.3 = 1.8e-8 m; 1e-6 m is far below any estimate
            # error (the SIH-like model's 3 cm fix noise)
            assert all(math.dist((m.x, m.y, m.z), ofs) < 1e-6 for m in msgs)
        finally:
            c.close()
