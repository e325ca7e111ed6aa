"""Closed-loop runs of system (1): Theorem 7, Remark 9 and identity (32) along trajectories."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vt_offboard.control import BarrierVTheta, VectorThrustController, paper_controller
from vt_offboard.simulate import InitialState, simulate
from vt_offboard.trajectory import Setpoint, circle, paper_trajectory


def test_eq32_dVdt_equals_minus_W_along_the_paper_run() -> None:
    run = simulate(paper_controller(), paper_trajectory(), 4.0, dt_s=0.001, output_dt_s=0.001)
    dV = np.gradient(run.V, run.t, edge_order=2)[2:-2]
    W = run.W[2:-2]
    rel = np.abs(dV + W) / (np.abs(W) + 1e-6)
    assert np.max(rel) < 1e-3, f"max relative error of dV/dt + W: {np.max(rel):.2e}"
    assert np.all(np.diff(run.V) <= 0), "V_x must be non-increasing"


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


def test_simulation_is_converged_in_the_step() -> None:
    """The default step is accurate far below the 1e-4 agreement asked of a reference run."""
    ctrl, traj = paper_controller(), paper_trajectory()
    coarse = simulate(ctrl, traj, 20.0)
    fine = simulate(ctrl, traj, 20.0, dt_s=0.001)
    for f in ("p", "v", "n", "omega", "tau"):
        assert np.max(np.abs(getattr(coarse, f) - getattr(fine, f))) < 1e-6, f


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
def test_remark9_tilt_stays_within_the_bound(eps: float) -> None:
    """With ε ≤ 1, n stays within arccos(1 − ε) + α⋆ of e3 for all time."""
    ctrl = VectorThrustController(v_theta=BarrierVTheta(k=1.0, eps=eps))
    bound = math.acos(1 - eps) + ctrl.alpha_star
    rng = np.random.default_rng(int(eps * 10))
    for _ in range(3):
        init = _random_initial(rng, 0.0)
        init = InitialState(position=init.position, velocity=init.velocity)  # n(0) = e3: ξ(0) small
        run = simulate(
            ctrl, Setpoint((0.0, 0.0, 1.0)), 15.0, dt_s=0.005, output_dt_s=0.05, initial=init
        )
        tilt = np.arccos(np.clip(run.n[:, 2], -1, 1))
        assert tilt.max() <= bound
        assert np.all(run.xi < eps)
