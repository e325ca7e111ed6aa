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

    # the walk (0.2 m) dominates the smoothed GPS noise: total std √(0.2² + small²)
    assert std(ex) == pytest.approx(cfg.position_walk_xy_m, rel=0.3)
    assert std(evx) == pytest.approx(cfg.velocity_walk_m_s, rel=0.2)
    # the tilt error wanders about the fixed start-up offset of 1.5°
    median_tilt = sorted(tilt)[len(tilt) // 2]
    assert math.degrees(median_tilt) == pytest.approx(cfg.attitude_offset_deg, abs=0.3)
    assert sum(ex) / len(ex) == pytest.approx(0.0, abs=0.1), "a walk about the truth, no bias"


def test_gps_fixes_come_in_smoothed_not_as_steps() -> None:
    est = Estimator(EstimatorConfig(), 5)
    xs = [est.estimate(k * 0.0025, TRUTH).position_ned[0] for k in range(int(60.0 / 0.0025))]
    # a fix's 3 cm noise arriving as a step would jump ~4 cm; smoothed over 0.3 s it moves
    # < 1 mm per 2.5 ms step
    assert max(abs(b - a) for a, b in itertools.pairwise(xs)) < 0.003


def test_sih_like_defaults_over_udp_report_an_estimate_and_mpc_thr_hover_half() -> None:
    with make_mock(ideal=False) as mock:
        c = Client(mock.address)
        try:
            wait_ready(mock)
            assert mock.config.vehicle.hover_thrust == pytest.approx(0.4903325)
            t0 = time.monotonic()
            c.conn.mav.param_request_read_send(1, 1, b"MPC_THR_HOVER", -1)
            pv = c.wait_for("PARAM_VALUE", lambda m: m.param_id == "MPC_THR_HOVER", since=t0)
            assert pv.param_value == pytest.approx(0.5, abs=1e-7), "PX4's default, not 0.4903"
            t0 = time.monotonic()
            wait_sim(mock, 1.0)
            ofs = mock.config.local_origin_offset_ned
            err = [
                math.dist((m.x, m.y, m.z), ofs)  # the vehicle sits at the true origin
                for m in c.of_type("LOCAL_POSITION_NED", since=t0)
            ]
            assert len(err) > 10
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
            assert pv.param_value == pytest.approx(0.4903325, abs=1e-6)
            t0 = time.monotonic()
            wait_sim(mock, 0.5)
            ofs = mock.config.local_origin_offset_ned
            msgs = c.of_type("LOCAL_POSITION_NED", since=t0)
            assert msgs
            assert all(math.dist((m.x, m.y, m.z), ofs) < 1e-6 for m in msgs)
        finally:
            c.close()
