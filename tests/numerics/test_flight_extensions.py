"""The flight extensions of ``g(t)`` (vt_offboard/flight.py): off, the paper's inputs exactly;
on, ``g``, ``ġ``, ``g̈`` still one signal and its derivatives (numerical differentiation).

Deviation from the paper under test: ``g(t) = g e3 + p̈_d + k_d ṗ_d − ŵ`` with the drag
feed-forward along the reference and the disturbance observer's estimate.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vt_offboard.control import paper_controller
from vt_offboard.flight import DisturbanceObserver, FlightConfig, FlightLaw, HoverThrustKF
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


def _run(law: FlightLaw, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fly a synthetic vehicle 0.3 m off the reference with a slowly varying push, through the
    law's own step (the observer integrates along); return g, ġ, g̈ at every step."""
    G, GD, GDD = [], [], []
    for ti in t:
        ref = law.reference(float(ti))
        off = np.array([0.3 * math.sin(0.7 * ti), 0.2, -0.1 * math.cos(1.3 * ti)])
        pos = enu_to_ned(ref.position + off)
        vel = enu_to_ned(ref.velocity)
        cyc = law.step(float(ti), pos, vel, Q_LEVEL, np.zeros(3), None, True)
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
    ],
    ids=["drag", "drag+observer", "fast-observer"],
)
def test_g_dot_and_g_ddot_are_the_derivatives_of_g_along_a_flight(
    settings: dict[str, float],
) -> None:
    """Central differences of the law's own ``g`` and ``ġ`` along a run (2 ms steps, through the
    transfer, the ramp and the route) against its ``ġ`` and ``g̈``. (The joins are C⁴: the 5th
    derivative jumps there, so a short transfer would show the differences' own O(h) error.)"""
    cfg = FlightConfig(frame="local", takeoff_s=4.0, ramp_s=3.0, estimate_hover=False, **settings)  # type: ignore[arg-type]
    law = FlightLaw(paper_controller(), lissajous((2.0, 1.0), 10.0), cfg)
    law.start(0.0, np.zeros(3), Q_LEVEL)
    h = 2e-3
    t = np.arange(0.0, 12.0, h)
    G, GD, GDD = _run(law, t)
    sl = slice(1, -1)
    dG = (G[2:] - G[:-2]) / (2 * h)
    dGD = (GD[2:] - GD[:-2]) / (2 * h)
    scale_d = np.abs(GD).max()
    scale_dd = np.abs(GDD).max()
    assert scale_d > 0.5
    assert scale_dd > 0.5  # the run exercises both
    np.testing.assert_allclose(dG, GD[sl], atol=2e-3 * scale_d)
    np.testing.assert_allclose(dGD, GDD[sl], atol=2e-3 * scale_dd)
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
