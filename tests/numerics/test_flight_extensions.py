"""The flight extensions of ``g(t)`` (vt_offboard/flight/): off, the paper's inputs exactly;
on, ``g``, ``ġ``, ``g̈`` still one signal and its derivatives (numerical differentiation).

Deviation from the paper under test: ``g(t) = g e3 + p̈_d + k_d ṗ_d − ŵ`` with the drag
feed-forward along the reference and the disturbance observer's estimate.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from vt_offboard.control import paper_controller
from vt_offboard.errors import ConfigError
from vt_offboard.flight import (
    DisturbanceObserver,
    DragEstimator,
    FlightConfig,
    FlightLaw,
    HoverThrustKF,
)
from vt_offboard.frames import enu_to_ned
from vt_offboard.trajectory import lissajous, paper_trajectory

Q_LEVEL = np.array([1.0, 0.0, 0.0, 0.0])  # FRD = NED axes: thrust axis n = e3 (z-up)
PI = math.pi


def _law(**kw: float) -> FlightLaw:
    cfg = FlightConfig(frame="local", takeoff_s=1.0, ramp_s=0.0, estimate_hover=False, **kw)  # type: ignore[arg-type]
    law = FlightLaw(paper_controller(), paper_trajectory(), cfg)
    law.start(0.0, np.zeros(3), Q_LEVEL)
    return law


def test_extensions_off_give_the_papers_g_and_law_at_the_reference_start() -> None:
    """Hand-worked (equations.md, "Reference values"): at the route's start the paper's run has
    ``p̈_d(0) = [−2, π/4, 0]``, ``p_d⁽³⁾(0) = [2 − 3π²/8, −3π/8, 0]``,
    ``p_d⁽⁴⁾(0) = [−2 + 3π²/4, π(16 − π²)/32, 0]``; from the origin at rest, level:
    ``p = [0, 0, −1]``, ``v = [−2, 0, 0]``, ``T^cl = 10.033607``,
    ``τ^cl = [−1.773614, 4.442249, 0]``."""
    law = _law()
    cyc = law.step(1.0, np.zeros(3), np.zeros(3), Q_LEVEL, np.zeros(3), None, True)
    np.testing.assert_allclose(cyc.g, [-2.0, PI / 4, 9.81], atol=1e-12)
    np.testing.assert_allclose(cyc.g_dot, [2 - 3 * PI**2 / 8, -3 * PI / 8, 0.0], atol=1e-12)
    np.testing.assert_allclose(
        cyc.g_ddot, [-2 + 3 * PI**2 / 4, PI * (16 - PI**2) / 32, 0.0], atol=1e-12
    )
    np.testing.assert_allclose(cyc.p, [0.0, 0.0, -1.0], atol=1e-12)
    np.testing.assert_allclose(cyc.v, [-2.0, 0.0, 0.0], atol=1e-12)
    assert cyc.law.thrust == pytest.approx(10.033607, abs=1e-6)
    np.testing.assert_allclose(cyc.law.tau, [-1.773614, 4.442249, 0.0], atol=1e-6)
    np.testing.assert_array_equal(cyc.w_hat, np.zeros(3))


def test_drag_feed_forward_adds_k_d_times_the_reference_and_its_derivatives() -> None:
    """``k_d ṗ_d``, ``k_d p̈_d``, ``k_d p_d⁽³⁾`` on top of the paper's (hand-worked at t = 0)."""
    kd = 0.7
    cyc = _law(drag_per_mass=kd).step(1.0, np.zeros(3), np.zeros(3), Q_LEVEL, np.zeros(3))
    np.testing.assert_allclose(cyc.g, [-2.0 + kd * 2.0, PI / 4, 9.81], atol=1e-12)
    np.testing.assert_allclose(
        cyc.g_dot, [2 - 3 * PI**2 / 8 + kd * -2.0, -3 * PI / 8 + kd * PI / 4, 0.0], atol=1e-12
    )
    np.testing.assert_allclose(
        cyc.g_ddot,
        [
            -2 + 3 * PI**2 / 4 + kd * (2 - 3 * PI**2 / 8),
            PI * (16 - PI**2) / 32 - kd * 3 * PI / 8,
            0,
        ],
        atol=1e-12,
    )


def _run(
    law: FlightLaw, t: np.ndarray, imu_drag: float | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fly a synthetic vehicle 0.3 m off the reference with a slowly varying push, through the
    law's own step (the observer integrates along); return g, ġ, g̈ at every step. With
    ``imu_drag``, an IMU at 50 Hz reads the vehicle's drag across its (level) thrust axis:
    ``f_frd = (−k v_n, −k v_e, −g)`` (the drag estimator learns along)."""
    G, GD, GDD = [], [], []
    imu = None
    for i, ti in enumerate(t):
        ref = law.reference(float(ti))
        off = np.array([0.3 * math.sin(0.7 * ti), 0.2, -0.1 * math.cos(1.3 * ti)])
        pos = enu_to_ned(ref.position + off)
        vel = enu_to_ned(ref.velocity)
        if imu_drag is not None and i % 10 == 0:  # level: FRD axes are NED's
            imu = np.array([-imu_drag * vel[0], -imu_drag * vel[1], -9.81])
        cyc = law.step(float(ti), pos, vel, Q_LEVEL, np.zeros(3), imu, True)
        G.append(cyc.g)
        GD.append(cyc.g_dot)
        GDD.append(cyc.g_ddot)
    return np.array(G), np.array(GD), np.array(GDD)


@pytest.mark.parametrize(
    "settings",
    [
        {"drag_per_mass": 1.0},
        {"drag_per_mass": 1.0, "disturbance_bw": 1.5},
        {"disturbance_bw": 3.0, "disturbance_tau_s": 0.1},
        {"drag_per_mass": 1.0, "drag_max": 2.0},
        {"drag_per_mass": 1.0, "drag_max": 2.0, "disturbance_bw": 1.5},
    ],
    ids=["drag", "drag+observer", "fast-observer", "drag-estimate", "drag-estimate+observer"],
)
def test_g_dot_and_g_ddot_are_the_derivatives_of_g_along_a_flight(
    settings: dict[str, float],
) -> None:
    """Central differences of the law's own ``g`` and ``ġ`` along a run (2 ms steps, through the
    transfer, the ramp and the route) against its ``ġ`` and ``g̈``. (The joins are C⁴: the 5th
    derivative jumps there, so a short transfer would show the differences' own O(h) error.)
    With the drag estimated, the vehicle's drag is 0.3 /s, not the 1 /s it starts from: ``g``
    carries ``k̂_d ṗ_d`` while k̂_d moves, and its rate terms ``k̂̇_d ṗ_d`` and
    ``2 k̂̇_d p̈_d + k̂̈_d ṗ_d`` in ġ and g̈; the differences are taken away from the IMU's
    samples (every 20 ms), where k̂_d⁽³⁾, and so g⁽³⁾, jumps (g is C², as the paper needs)."""
    cfg = FlightConfig(frame="local", takeoff_s=4.0, ramp_s=3.0, estimate_hover=False, **settings)  # type: ignore[arg-type]
    law = FlightLaw(paper_controller(), lissajous((2.0, 1.0), 10.0), cfg)
    law.start(0.0, np.zeros(3), Q_LEVEL)
    h = 2e-3
    t = np.arange(0.0, 12.0, h)
    estimating = settings.get("drag_max", 0.0) > 0
    G, GD, GDD = _run(law, t, imu_drag=0.3 if estimating else None)
    sl = slice(1, -1)
    dG = (G[2:] - G[:-2]) / (2 * h)
    dGD = (GD[2:] - GD[:-2]) / (2 * h)
    scale_d = np.abs(GD).max()
    scale_dd = np.abs(GDD).max()
    assert scale_d > 0.5
    assert scale_dd > 0.5  # the run exercises both
    keep = np.ones(t.size - 2, dtype=bool)
    if estimating:
        # the IMU sample at step 10 j enters at that step: the differences centred on 10 j ± 1
        # straddle it
        keep = np.abs(((np.arange(1, t.size - 1) + 5) % 10) - 5) > 1
        assert law.drag_per_mass == pytest.approx(0.3, abs=0.05)  # it did learn the drag
    np.testing.assert_allclose(dG[keep], GD[sl][keep], atol=2e-3 * scale_d)
    np.testing.assert_allclose(dGD[keep], GDD[sl][keep], atol=2e-3 * scale_dd)
    if settings.get("disturbance_bw"):
        # the observer did estimate something (the synthetic vehicle is pushed off the model)
        ref = law.reference(float(t[-1]))
        w = (
            G[-1]
            - ref.acceleration
            - [0, 0, 9.81]
            - settings.get("drag_per_mass", 0.0) * ref.velocity
        )
        assert np.abs(w).max() > 0.01


def test_observer_derivatives_are_those_of_its_estimate() -> None:
    """ŵ̇ and ŵ̈ against central differences of ŵ over 20 steps (not one Euler step)."""
    obs = DisturbanceObserver(2.0, 0.15, (5.0, 5.0), drag_per_mass=0.5)
    h, n = 1e-3, 6000
    W, WD, WDD = [], [], []
    obs.reset(np.zeros(3), np.zeros(3))
    for k in range(n):
        t = k * h
        p = np.array([math.sin(t), 0.5 * math.sin(2.3 * t), 0.2 * t * t])
        obs.update(h, p, np.array([0.0, 0.0, 9.81 + 0.3 * math.cos(t)]), 9.81)
        w, wd, wdd = obs.value()
        W.append(w)
        WD.append(wd)
        WDD.append(wdd)
    W_, WD_, WDD_ = np.array(W), np.array(WD), np.array(WDD)
    m = 20
    dW = (W_[2 * m :] - W_[: -2 * m]) / (2 * m * h)
    dWD = (WD_[2 * m :] - WD_[: -2 * m]) / (2 * m * h)
    np.testing.assert_allclose(dW, WD_[m:-m], atol=2e-3 * np.abs(WD_).max())
    np.testing.assert_allclose(dWD, WDD_[m:-m], atol=5e-3 * np.abs(WDD_).max())


def test_observer_finds_a_constant_push_and_the_velocity() -> None:
    """A vehicle pushed by a constant 0.8 m/s² along x that the model does not know: after a few
    time constants ``ŵ`` is the push and ``v̂`` the true velocity (exact kinematics)."""
    obs = DisturbanceObserver(1.5, 0.2, (3.0, 3.0), drag_per_mass=1.0)
    h, push = 0.01, np.array([0.8, 0.0, 0.0])
    p, v = np.zeros(3), np.zeros(3)
    obs.reset(p, v)
    for _ in range(2000):
        a = push - 1.0 * v  # thrust balances gravity; drag on the true velocity
        obs.update(h, p, np.array([0.0, 0.0, 9.81]), 9.81)
        p, v = p + h * v + 0.5 * h * h * a, v + h * a
    np.testing.assert_allclose(obs.value()[0], push, atol=0.02)
    np.testing.assert_allclose(obs.v_hat, v, atol=0.02)


def test_hover_kf_converges_to_the_thrust_model_from_noisy_samples() -> None:
    """IMU samples ``f = θ u + noise`` (1 m/s², 50 Hz) at a varying thrust: from 0.5 (a wrong
    MPC_THR_HOVER) to the true hover thrust 0.4903 within 1 % in 30 s (3σ of its noise)."""
    rng = np.random.default_rng(1)
    g = 9.80665
    theta = 4 * 5.0 / 1.0  # SIH: 4 rotors of 5 N on 1 kg → 20 m/s² per unit thrust
    kf = HoverThrustKF(0.5, g, drift_per_s=0.001, noise_m_s2=1.0)
    for k in range(50 * 30):
        u = 0.49 + 0.03 * math.sin(0.5 * k / 50)
        kf.update(0.02, u, theta * u + 1.0 * rng.standard_normal())
    assert kf.hover == pytest.approx(g / theta, rel=1e-2)
    assert kf.rejected == 0


def test_hover_kf_ignores_an_outlier() -> None:
    """A bump (f 30 m/s² off) is gated, not learnt."""
    kf = HoverThrustKF(0.49, 9.80665, 0.001, 1.0)
    before = kf.hover
    kf.update(0.02, 0.49, 40.0)
    assert kf.rejected == 1
    assert kf.hover == before


# -- the drag estimate (DragEstimator; FlightConfig.drag_max > 0) ---------------------------------


def _drag_samples(
    est: DragEstimator,
    k_true: float,
    bias: tuple[float, float],
    seconds: float,
    noise: float = 1.0,
    seed: int = 2,
    hover_s: float = 5.0,
) -> None:
    """IMU samples at 50 Hz across the thrust axis of a vehicle that hovers ``hover_s`` (as in
    fly's transfer to the route's start) then flies an ellipse (1.2 × 0.6 m/s, 0.8 rad/s, in
    body axes) for ``seconds``: ``f = −k v + c + noise`` (``noise`` m/s² per sample; the
    filter's R is 1)."""
    rng = np.random.default_rng(seed)
    h = 0.02
    for _ in range(int(hover_s / h)):
        f0 = (bias[0] + noise * rng.standard_normal(), bias[1] + noise * rng.standard_normal())
        est.update(h, f0, (0.0, 0.0))
        est.advance(h)
    for k in range(int(seconds / h)):
        t = k * h
        v = (1.2 * math.sin(0.8 * t), 0.6 * math.cos(0.8 * t))
        f = (
            -k_true * v[0] + bias[0] + noise * rng.standard_normal(),
            -k_true * v[1] + bias[1] + noise * rng.standard_normal(),
        )
        est.update(h, f, v)
        est.advance(h)


def test_drag_estimate_converges_to_the_vehicles_drag_despite_a_bias() -> None:
    """From the preset's k_d = 1 (PX4 SIH's) to a vehicle's 0.3 /s with an accelerometer bias of
    (0.2, −0.1) m/s²: within 0.04 /s after 30 s of simulated flight, the bias within 0.05 m/s²,
    the smoothed k̂_d within 0.02 of the filter's; nothing gated. (With the filter's drift of
    0.01 /s per √s it remembers ~sqrt(R / (q · 50 Hz · v²)) ≈ 25 s of samples: its σ is
    ~0.04 · noise, 0.012 /s here with an IMU of 0.3 m/s²; 0.04 is 3σ.)"""
    est = DragEstimator(1.0, 2.0, 0.3, 0.01, 1.0)
    _drag_samples(est, 0.3, (0.2, -0.1), 30.0, noise=0.3)
    assert est.k_filter == pytest.approx(0.3, abs=0.04)
    np.testing.assert_allclose(est.theta[1:], [0.2, -0.1], atol=0.05)
    assert est.value()[0] == pytest.approx(est.k_filter, abs=0.02)
    assert est.rejected == 0


def test_drag_estimate_converges_within_seconds_of_moving() -> None:
    """The route's first seconds decide its error: after the transfer's hover (where the bias is
    learnt: motion alone cannot tell it from drag at first), 3 s of motion bring the smoothed
    k̂_d from 1.0 to within 0.05 of 0.1 (ArduCopter SITL's quadratic drag is ~0.07 /s on the
    paper's route), with an IMU of 0.3 m/s² (the simulators' are quieter than the filter's
    1 m/s²): the filter's σ after 150 samples of ~0.9 m/s is ~0.3/√135 ≈ 0.03, and the three
    0.3 s stages have closed all but a few % of the gap by then."""
    est = DragEstimator(1.0, 2.0, 0.3, 0.01, 1.0)
    _drag_samples(est, 0.1, (0.0, 0.0), 3.0, noise=0.3)
    assert est.value()[0] == pytest.approx(0.1, abs=0.05)


@pytest.mark.parametrize(("k_true", "bound"), [(-0.8, 0.0), (5.0, 2.0)])
def test_drag_estimate_is_projected_onto_its_bounds(k_true: float, bound: float) -> None:
    """A push along the velocity (negative drag) or a drag beyond ``k_max``: the filter's value
    and the smoothed one never leave the bounds, at any step, and end at the bound (within the
    one sample's move off it that the noise gives after each projection: ~σ/√n)."""
    est = DragEstimator(1.0, 2.0, 0.3, 0.01, 1.0)
    rng = np.random.default_rng(3)
    for k in range(1500):
        t = 0.02 * k
        v = (1.2 * math.sin(0.8 * t), 0.6 * math.cos(0.8 * t))
        f = (-k_true * v[0] + rng.standard_normal(), -k_true * v[1] + rng.standard_normal())
        est.update(0.02, f, v)
        est.advance(0.02)
        assert 0.0 <= est.k_filter <= 2.0
        assert 0.0 <= est.value()[0] <= 2.0
    assert est.k_filter == pytest.approx(bound, abs=0.02)
    assert est.value()[0] == pytest.approx(bound, abs=0.02)


def test_drag_estimate_holds_in_a_hover() -> None:
    """Learnt on the move, then 200 s of hover (v = 0: nothing to learn of k_d): the estimate
    stays (within 0.02 /s) and its variance grows back no further than the prior's."""
    est = DragEstimator(1.0, 2.0, 0.3, 0.01, 1.0)
    _drag_samples(est, 0.4, (0.0, 0.0), 20.0)
    learnt = est.k_filter
    rng = np.random.default_rng(4)
    for _ in range(10_000):
        est.update(0.02, (rng.standard_normal(), rng.standard_normal()), (0.0, 0.0))
        est.advance(0.02)
    assert est.k_filter == pytest.approx(learnt, abs=0.02)
    assert est.P[0][0] <= (0.5 * 2.0) ** 2 + 1e-12
    assert est.P[0][0] > 0.01**2 * 100  # it did grow: the drift allowed over 200 s


def test_drag_estimate_learns_only_the_bias_while_the_reference_is_still() -> None:
    """``moving`` False: velocity errors of 0.2 m/s (EKF2's in SIH, a hover's whole motion)
    with the IMU reading only a bias leave k_d where it was (they would pull a regression on
    them towards 0) while the bias is learnt."""
    est = DragEstimator(1.0, 2.0, 0.3, 0.01, 1.0)
    rng = np.random.default_rng(6)
    for _ in range(3000):
        v = (0.2 * rng.standard_normal(), 0.2 * rng.standard_normal())
        f = (0.1 + 0.3 * rng.standard_normal(), -0.2 + 0.3 * rng.standard_normal())
        est.update(0.02, f, v, moving=False)
        est.advance(0.02)
    assert est.k_filter == 1.0  # no correlation was ever introduced: not one bit moved
    np.testing.assert_allclose(est.theta[1:], [0.1, -0.2], atol=0.03)


def test_drag_estimate_derivatives_are_those_of_its_value() -> None:
    """k̂̇_d and k̂̈_d against central differences of k̂_d and k̂̇_d over ±5 steps of 1 ms, while
    the filter moves (from 1.0 towards 0.2), at every step whose difference does not straddle
    an IMU sample: there the filter's value steps, so k̂_d⁽³⁾ jumps (k̂_d is C², and C^∞
    between samples), and a difference across the jump errs by O(h Δk⁽³⁾), not the law. From
    0.2 s on: the first samples move the filter by ~0.15 each, where k̂_d⁽³⁾ ≈ 40 /s⁴ makes the
    Euler stages' own O(h k̂_d⁽³⁾/2) ≈ 0.02 show."""
    est = DragEstimator(1.0, 2.0, 0.15, 0.01, 1.0)
    rng = np.random.default_rng(5)
    h, n = 1e-3, 4000
    K, KD, KDD = [], [], []
    for k in range(n):
        t = k * h
        if k % 20 == 0:  # a 50 Hz IMU; the smoothing stages move at every step
            v = (1.2 * math.sin(0.8 * t + 1.0), 0.6 * math.cos(0.8 * t))
            f = (-0.2 * v[0] + 0.3 * rng.standard_normal(), -0.2 * v[1])
            est.update(20 * h, f, v)
        est.advance(h)
        kv, kdv, kddv = est.value()
        K.append(kv)
        KD.append(kdv)
        KDD.append(kddv)
    K_, KD_, KDD_ = np.array(K), np.array(KD), np.array(KDD)
    assert np.abs(KD_).max() > 0.1  # the estimate did move
    m = 5
    dK = (K_[2 * m :] - K_[: -2 * m]) / (2 * m * h)
    dKD = (KD_[2 * m :] - KD_[: -2 * m]) / (2 * m * h)
    centre = np.arange(m, n - m)
    # ≥ m steps from a sample (every 20th), after the first 0.2 s
    smooth = (np.abs(((centre + 10) % 20) - 10) > m) & (centre >= 200)
    assert smooth.sum() > n / 3
    # (the observer's own test's tolerances: Euler stages of 1 ms against a central difference)
    np.testing.assert_allclose(dK[smooth], KD_[m:-m][smooth], atol=5e-3 * np.abs(KD_).max())
    np.testing.assert_allclose(dKD[smooth], KDD_[m:-m][smooth], atol=5e-3 * np.abs(KDD_).max())


@pytest.mark.parametrize(
    ("settings", "match"),
    [
        ({"drag_per_mass": 1.0, "drag_max": 0.5}, "within its bound"),
        # the bounds of their declarations (vt_offboard.settings.flight), named by the option
        ({"drag_max": math.nan}, r"--drag-max must be in \[0, 100\] 1/s, got nan"),
        ({"drag_max": -1.0}, r"--drag-max must be in \[0, 100\] 1/s, got -1"),
        ({"drag_max": 2.0, "drag_tau_s": 0.01}, r"--drag-tau-s must be in \[0.05, 10\] s"),
        ({"drag_max": 2.0, "drag_drift_per_s": 0.0}, r"--drag-drift-per-s must be in \(0, 10\]"),
    ],
)
def test_the_drag_estimates_settings_are_checked(settings: dict[str, float], match: str) -> None:
    """A start outside the bounds, a non-finite or negative bound, stages too fast for the
    10 ms Euler steps to stay convex, no drift: refused when the configuration is made."""
    with pytest.raises(ConfigError, match=match):
        FlightConfig(**settings)  # type: ignore[arg-type]


def test_with_the_estimate_off_the_drag_is_the_setting_at_every_step() -> None:
    """``drag_max = 0``: an IMU reading a drag of 0.3 /s changes nothing: ``k_d`` is the
    setting's 1.0 in every cycle, and ``g`` the one of the fixed feed-forward, to the bit."""
    cfg = FlightConfig(frame="local", takeoff_s=4.0, ramp_s=3.0, estimate_hover=False)
    fixed = replace(cfg, drag_per_mass=1.0)
    law_a = FlightLaw(paper_controller(), lissajous((2.0, 1.0), 10.0), fixed)
    law_b = FlightLaw(paper_controller(), lissajous((2.0, 1.0), 10.0), fixed)
    for law in (law_a, law_b):
        law.start(0.0, np.zeros(3), Q_LEVEL)
    t = np.arange(0.0, 9.0, 0.01)
    Ga = _run(law_a, t, imu_drag=0.3)
    Gb = _run(law_b, t)
    for a, b in zip(Ga, Gb, strict=True):
        np.testing.assert_array_equal(a, b)
    assert law_a.drag_per_mass == 1.0


def test_a_late_sample_after_a_timer_cycle_integrates_no_time_twice() -> None:
    """Late telemetry: the bridge's timer cycle (no sample within 1.2 periods, by its clock
    model) runs the law at an instant the next sample then turns out to precede. Measured on
    ArduCopter SITL at ``-s 4`` (issue 23): one 50 Hz sample in 8 came late, the timer cycle
    27 ms after the sample before it, the late one 20 ms after. The law's filters must integrate
    the elapsed time once: the same vehicle's samples, with and without those timer cycles in
    between (each on the previous sample brought forward by its velocity, as
    :meth:`Pilot.decide` hands it), give the same disturbance estimate ŵ and drag estimate.

    The tolerances: with the filters' clock set back at the late sample (the bug), the 6.9 ms
    between the late sample and the timer cycle was integrated twice, once every 8 samples:
    ŵ then differed by 0.07 m/s² RMS along the route and k̂_d by 0.014 /s (the drag estimate
    read 5 % high, as it did in ArduCopter's 7 cm flights); without it the extra cycles only
    split the observer's Euler steps differently and hold the thrust over other intervals,
    0.003 m/s² and 1e-5 /s. Guards 0.01 m/s² and 0.002 /s."""
    cfg = FlightConfig(
        frame="local",
        takeoff_s=1.0,
        ramp_s=0.0,
        estimate_hover=False,
        drag_per_mass=0.5,  # the flight preset's extensions (control/presets.py)
        drag_max=2.0,
        disturbance_bw=4.5,
    )
    clean, with_timer = (FlightLaw(paper_controller(), paper_trajectory(), cfg) for _ in "ab")
    for law in (clean, with_timer):
        law.start(0.0, np.zeros(3), Q_LEVEL)

    def sample(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The vehicle 5 cm off the reference, its IMU reading a drag of 0.3 /s (level)."""
        ref = clean.reference(t)
        pos = enu_to_ned(ref.position + np.array([0.05 * math.sin(0.7 * t), 0.02, 0.0]))
        vel = enu_to_ned(ref.velocity)
        return pos, vel, np.array([-0.3 * vel[0], -0.3 * vel[1], -9.81])

    period_s, ahead_s = 0.02, 0.0269
    w_clean, w_timer = [], []
    for i in range(1, 751):  # 15 s: the transfer and the route
        t = i * period_s
        if i % 8 == 0:
            p0, v0, imu0 = sample(t - period_s)
            t_timer = t - period_s + ahead_s
            with_timer.step(t_timer, p0 + v0 * ahead_s, v0, Q_LEVEL, np.zeros(3), imu0, True)
        pos, vel, imu = sample(t)
        w_clean.append(clean.step(t, pos, vel, Q_LEVEL, np.zeros(3), imu, True).w_hat)
        w_timer.append(with_timer.step(t, pos, vel, Q_LEVEL, np.zeros(3), imu, True).w_hat)
    diff = np.array(w_timer) - np.array(w_clean)
    assert np.abs(np.array(w_clean)).max() > 0.1  # the observer is estimating something
    assert np.sqrt(np.mean(np.sum(diff**2, axis=1))) < 0.01
    assert abs(with_timer.drag_per_mass - clean.drag_per_mass) < 0.002
