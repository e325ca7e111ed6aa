"""Closed-loop runs of system (1): Theorem 7, Remark 9 and identity (32) along trajectories."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.helpers import assert_close
from tests.numerics import reference_law as ref
from vt_offboard.control import BarrierVTheta, VectorThrustController, paper_controller
from vt_offboard.simulate import InitialState, simulate
from vt_offboard.trajectory import Setpoint, circle, paper_trajectory


def test_eq32_dVdt_equals_minus_W_along_the_paper_run() -> None:
    """Along the simulated run, dV_x/dt (finite differences in time) equals −W_x, with V_x and
    W_x from the independent reference (tests/numerics/reference_law.py), not the run's own."""
    ctrl = paper_controller()
    run = simulate(ctrl, paper_trajectory(), 4.0, dt_s=0.001, output_dt_s=0.001)
    rows = zip(run.p, run.v, run.n, run.omega, run.g, run.g_dot, strict=True)
    refs = [ref.reference(ctrl, *row) for row in rows]
    V = np.array([r.V for r in refs])
    W = np.array([r.W for r in refs])
    np.testing.assert_allclose(run.V, V, rtol=1e-10)  # the run's columns are the law's
    dV = np.gradient(V, run.t, edge_order=2)[2:-2]
    W = W[2:-2]
    rel = np.abs(dV + W) / (np.abs(W) + 1e-6)
    assert np.max(rel) < 1e-3, f"max relative error of dV/dt + W: {np.max(rel):.2e}"
    assert np.all(np.diff(V) <= 0), "V_x must be non-increasing"


def test_section5_paper_run_converges() -> None:
    """Fig. 2: p → 0 within ~20 s, n → n⋆, T ≈ g, τ small, V_x decreasing."""
    ctrl = paper_controller()
    run = simulate(ctrl, paper_trajectory(), 20.0)
    assert np.linalg.norm(run.p[-1]) < 0.03
    assert np.linalg.norm(run.p[0]) == pytest.approx(1.0)
    last = run.t > 15
    assert np.max(np.linalg.norm(run.n[last] - run.n_star[last], axis=1)) < 0.01
    assert np.max(np.linalg.norm(run.omega[last] - run.omega_star[last], axis=1)) < 0.02
    assert np.all(np.abs(run.T[last] - 9.81) < 0.3)
    assert np.max(np.abs(run.tau[last])) < 0.2
    assert run.V[-1] < 1e-3 * run.V[0]


def test_simulation_matches_an_independent_integration_of_system_1() -> None:
    """simulate() against scipy's DOP853 (rtol 1e-11) of system (1) written here from
    equations.md: ṗ = v, v̇ = T n − g(t), ṅ = ω × n, ω̇ = Π(n) τ, with the law through its public
    evaluate(), g(t) = g e3 + p̈_d(t), and the paper's start p(0) = −p_d(0) = (0, 0, −1),
    v(0) = −ṗ_d(0) = (−2, 0, 0), n(0) = e3, ω(0) = 0."""
    from scipy.integrate import solve_ivp

    ctrl, traj = paper_controller(), paper_trajectory()

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        p, v, n, w = x[0:3], x[3:6], x[6:9], x[9:12]
        r = traj.sample(t)
        g = r.acceleration + np.array([0.0, 0.0, ctrl.g])
        out = ctrl.evaluate(p, v, n / np.linalg.norm(n), w, g, r.jerk, r.snap)
        tau = out.tau
        return np.concatenate([v, out.thrust * n - g, np.cross(w, n), tau - n * (n @ tau)])

    x0 = np.array([0, 0, -1.0, -2.0, 0, 0, 0, 0, 1.0, 0, 0, 0])
    t_out = np.linspace(0.0, 6.0, 61)
    sol = solve_ivp(rhs, (0.0, 6.0), x0, method="DOP853", t_eval=t_out, rtol=1e-11, atol=1e-12)
    assert sol.success
    run = simulate(ctrl, traj, 6.0, output_dt_s=0.1)
    assert_close(run.t, t_out, 0, 1e-12, "output times")
    for name, sl in (
        ("p", slice(0, 3)),
        ("v", slice(3, 6)),
        ("n", slice(6, 9)),
        ("omega", slice(9, 12)),
    ):
        err = np.max(np.abs(getattr(run, name) - sol.y[sl].T))
        assert err < 1e-7, f"{name}: simulate vs DOP853 differ by {err:.2e}"
    assert_close(run.position, run.p + traj.sample(t_out).position, 0, 1e-15, "p_Q = p + p_d")


def _random_initial(rng: np.random.Generator, max_tilt: float) -> InitialState:
    th, az = rng.uniform(0, max_tilt), rng.uniform(0, 2 * math.pi)
    n = (math.sin(th) * math.cos(az), math.sin(th) * math.sin(az), math.cos(th))
    return InitialState(
        position=tuple(rng.uniform(-3, 3, size=3)),  # type: ignore[arg-type]
        velocity=tuple(rng.uniform(-2, 2, size=3)),  # type: ignore[arg-type]
        n=n,
        omega=tuple(rng.uniform(-1, 1, size=3)),  # type: ignore[arg-type]
    )


@pytest.mark.parametrize("seed", range(6))
def test_thm7_position_converges_from_random_initial_conditions(seed: int) -> None:
    rng = np.random.default_rng(seed)
    init = _random_initial(rng, math.radians(60))
    run = simulate(
        paper_controller(), paper_trajectory(), 60.0, dt_s=0.01, output_dt_s=0.1, initial=init
    )
    assert np.linalg.norm(run.p[-1]) < 0.02, f"|p(60)| = {np.linalg.norm(run.p[-1])}"
    assert np.all(np.diff(run.V) <= 1e-9 * run.V[0])


@pytest.mark.parametrize("seed", range(4))
def test_thm7_with_barrier_n_converges_to_n_star(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    eps = 1.6
    ctrl = VectorThrustController(v_theta=BarrierVTheta(k=2.0, eps=eps))
    half = math.acos(1 - eps) - ctrl.alpha_star  # Corollary 8: admissible initial cone
    init = _random_initial(rng, 0.95 * half)
    run = simulate(
        ctrl, circle(radius_m=1.0, period_s=12.0), 40.0, dt_s=0.01, output_dt_s=0.1, initial=init
    )
    assert np.all(run.xi < eps), "the state left the admissible set"
    assert np.linalg.norm(run.p[-1]) < 0.02
    assert np.linalg.norm(run.n[-1] - run.n_star[-1]) < 1e-3


@pytest.mark.parametrize("eps", [0.3, 0.6, 1.0])
@pytest.mark.parametrize("side", [1.0, -1.0])
def test_remark9_tilt_stays_within_the_bound_from_a_start_near_it(eps: float, side: float) -> None:
    """Remark 9: with ε ≤ 1, ``n`` stays within ``arccos(1 − ε) + α⋆`` of ``e3`` for all time.
    The start is put near that bound, where the remark has something to say: the position and
    velocity errors saturate the law, so ``n_cl(0)`` leans as far as the hover's box lets it
    (α⋆), and ``n(0)`` leans a further ``arccos(1 − 0.97 ε)`` beyond ``n_cl(0)``, away from
    ``e3`` (``ξ(0) = 0.97 ε``: admissible, within 3 % of the boundary)."""
    ctrl = VectorThrustController(v_theta=BarrierVTheta(k=1.0, eps=eps))
    # α⋆ of this run by hand (Proposition 2): a hover has g = g e3 exactly, so the box is the
    # law's own bound u∞ = 0.5 per axis: a = 9.81 − 0.5 below, b = 0.5 on each horizontal axis
    alpha = math.acos(9.31 / math.sqrt(9.31**2 + 2 * 0.5**2))
    bound = math.acos(1 - eps) + alpha
    # far from the set point and moving away from it: u saturates at (−0.5, −0.5, −0.5)·side
    p0 = (side * 20.0, side * 20.0, 1.0 + 20.0)
    v0 = (side * 8.0, side * 8.0, 8.0)
    g = np.array([0.0, 0.0, ctrl.g])
    n_cl = ref.reference(
        ctrl, np.array(p0), np.array(v0), np.array([0, 0, 1.0]), np.zeros(3), g, np.zeros(3)
    ).n_cl
    # rotate n_cl about the horizontal axis e3 × n_cl by θ0, away from e3
    theta0 = math.acos(1 - 0.97 * eps)
    axis = np.cross([0.0, 0.0, 1.0], n_cl)
    axis /= np.linalg.norm(axis)
    n0 = n_cl * math.cos(theta0) + np.cross(axis, n_cl) * math.sin(theta0)
    # the law is saturated (n_cl at α⋆) and n(0) is θ0 beyond it: near the bound
    assert math.acos(n_cl[2]) == pytest.approx(alpha, abs=1e-4)
    assert math.acos(n0[2]) == pytest.approx(math.acos(n_cl[2]) + theta0, abs=1e-9)
    init = InitialState(position=p0, velocity=v0, n=tuple(float(x) for x in n0))
    target = Setpoint((0.0, 0.0, 1.0))
    run = simulate(ctrl, target, 20.0, dt_s=0.002, output_dt_s=0.002, initial=init)
    tilt = np.arccos(np.clip(run.n[:, 2], -1, 1))
    assert tilt.max() <= bound, f"tilt {math.degrees(tilt.max()):.3f}° > {math.degrees(bound):.3f}°"
    assert np.all(run.xi < eps), "the state left the admissible set"
    assert run.xi[0] == pytest.approx(
        0.97 * eps, rel=1e-6
    )  # the start meant (to 1e-6: a check of intent)
