"""The law (13)–(32): reference values, τ_ω_cl (30) against numerical differentiation, the
Lyapunov identity (32) at random states, and the vectorised form against the single one."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.helpers import (
    assert_close,
    central_diff,
    random_g_in_box,
    random_tangent,
    random_unit_in_cone,
    unit,
)
from vt_offboard.control import (
    AxisGains,
    BarrierVTheta,
    LinearVTheta,
    SaturatedPD,
    VectorThrustController,
    paper_controller,
)

CONTROLLERS = {
    "paper-A": paper_controller(),
    "paper-B": paper_controller(lyapunov="B"),
    "barrier-A": VectorThrustController(
        law=SaturatedPD(xy=AxisGains(1.0, 1.2, 0.4, 0.6), z=AxisGains(0.8, 1.5, 0.5, 0.5)),
        v_theta=BarrierVTheta(k=1.5, eps=1.5, alpha=2.0),
        k_theta=3.0,
        v_omega=4.0,
        k_omega=5.0,
    ),
    "barrier-B": VectorThrustController(
        law=SaturatedPD(lyapunov="B"),
        v_theta=BarrierVTheta(k=1.0, eps=0.8),
        k_theta=1.0,
        v_omega=2.0,
    ),
}


def _random_state(rng: np.random.Generator, ctrl: VectorThrustController):  # type: ignore[no-untyped-def]
    """A random state (nᵀω = 0) with g in the box, inside the admissible set."""
    while True:
        p, v = rng.normal(scale=1.5, size=3), rng.normal(scale=1.5, size=3)
        n = random_unit_in_cone(rng, 1.2)
        w = random_tangent(rng, n, 1.0)
        g = random_g_in_box(rng, ctrl.g, *ctrl.g_box)
        gd, gdd = rng.normal(scale=2.0, size=3), rng.normal(scale=2.0, size=3)
        out = (
            ctrl.evaluate(p, v, unit(n), w, g, gd, gdd)
            if _admissible(ctrl, p, v, n, w, g, gd, gdd)
            else None
        )
        if out is not None:
            return p, v, unit(n), w, g, gd, gdd, out


def _admissible(ctrl, *args) -> bool:  # type: ignore[no-untyped-def]
    try:
        ctrl.evaluate(*args)
    except ValueError:
        return False
    return True


def test_reference_values_of_the_paper_run() -> None:
    """equations.md, 'Reference values': T^cl(0), τ^cl(0), V_x(0)."""
    pi = math.pi
    g = np.array([-2.0, pi / 4, 9.81])
    gd = np.array([2 - 3 * pi**2 / 8, -3 * pi / 8, 0.0])
    gdd = np.array([-2 + 3 * pi**2 / 4, pi * (16 - pi**2) / 32, 0.0])
    out = paper_controller().evaluate(
        [0, 0, -1.0], [-2.0, 0, 0], [0, 0, 1.0], [0, 0, 0.0], g, gd, gdd
    )
    assert out.thrust == pytest.approx(10.033607, abs=1e-6)
    assert_close(out.tau, [-1.773614, 4.442249, 0.0], 0, 1e-6, "τ^cl(0)")
    assert pytest.approx(112.768442, abs=1e-6) == out.V
    assert math.degrees(paper_controller().alpha_star) == pytest.approx(24.5, abs=0.01)


def _flow(ctrl: VectorThrustController, p, v, n, w, g, gd, gdd, h: float, tau=None):  # type: ignore[no-untyped-def]
    """The state advanced by h along the tangent of system (1) with T = T^cl."""
    T = ctrl.evaluate(p, v, n, w, g, gd, gdd).thrust
    a = T * n - g
    wd = np.zeros(3) if tau is None else tau - n * (n @ tau)
    return (p + h * v, v + h * a, n + h * np.cross(w, n), w + h * wd, g + h * gd, gd + h * gdd, gdd)


@pytest.mark.parametrize("name", CONTROLLERS)
def test_eq30_tau_omega_cl_is_the_time_derivative_of_omega_cl(name: str) -> None:
    ctrl = CONTROLLERS[name]
    rng = np.random.default_rng(11)
    for _ in range(25):
        p, v, n, w, g, gd, gdd, out = _random_state(rng, ctrl)

        def omega_cl(h: float, s=(p, v, n, w, g, gd, gdd)) -> np.ndarray:
            x = _flow(ctrl, *s, h)
            return ctrl._kernel(*(tuple(c.tolist()) for c in x))[1]  # type: ignore[return-value]

        num = central_diff(lambda h: np.array(omega_cl(h)), 1e-5)
        assert_close(out.tau_omega_cl, num, 1e-6, 1e-7, f"{name}: τ_ω_cl (30)")


@pytest.mark.parametrize("name", CONTROLLERS)
def test_eq17_omega_n_cl_is_the_angular_velocity_of_n_cl(name: str) -> None:
    ctrl = CONTROLLERS[name]
    rng = np.random.default_rng(12)
    for _ in range(20):
        p, v, n, w, g, gd, gdd, out = _random_state(rng, ctrl)
        num = central_diff(
            lambda h, s=(p, v, n, w, g, gd, gdd): (
                ctrl.evaluate(*_flow(ctrl, *s, h)[:3], w, *_flow(ctrl, *s, h)[4:]).n_cl
            )
        )
        assert_close(
            np.cross(out.omega_n_cl, out.n_cl), num, 1e-6, 1e-8, f"{name}: ṅ_cl = S(ω_n_cl) n_cl"
        )


@pytest.mark.parametrize("name", CONTROLLERS)
def test_eq32_dVdt_equals_minus_W_at_random_states(name: str) -> None:
    """V̇_x along the closed loop (T^cl, τ^cl) equals −W_x, and W_x ≥ 0."""
    ctrl = CONTROLLERS[name]
    rng = np.random.default_rng(13)
    for _ in range(25):
        p, v, n, w, g, gd, gdd, out = _random_state(rng, ctrl)

        def V(h: float, s=(p, v, n, w, g, gd, gdd), tau=out.tau) -> np.ndarray:
            x = _flow(ctrl, *s, h, tau=tau)
            return np.array(ctrl._kernel(*(tuple(c.tolist()) for c in x))[3])

        dV = central_diff(V, 1e-5)
        assert out.W >= 0
        assert_close(dV, -out.W, 1e-6, 1e-8 * (1 + out.W), f"{name}: dV_x/dt = −W_x (32)")


@pytest.mark.parametrize("name", CONTROLLERS)
def test_vectorised_form_gives_the_same_numbers(name: str) -> None:
    ctrl = CONTROLLERS[name]
    rng = np.random.default_rng(14)
    states = [_random_state(rng, ctrl) for _ in range(40)]
    cols = [np.array([s[i] for s in states]) for i in range(7)]
    batch = ctrl.evaluate_batch(*cols)
    assert batch.valid.all()
    for i, s in enumerate(states):
        single = s[7]
        for field in single._fields:
            assert_close(getattr(batch, field)[i], getattr(single, field), 1e-13, 1e-13, field)


def test_batch_masks_invalid_rows_and_keeps_the_rest() -> None:
    ctrl = paper_controller()
    N = 5
    p = np.zeros((N, 3))
    n = np.tile([0.0, 0.0, 1.0], (N, 1))
    g = np.tile([0.0, 0.0, 9.81], (N, 1))
    p[1, 0] = np.nan
    n[3] = [0.0, 0.0, 1.1]
    out = ctrl.evaluate_batch(p, p, n, p, g, p, p, invalid="mask")
    assert out.valid.tolist() == [True, False, True, False, True]
    assert np.isnan(out.tau[1]).all() and np.isnan(out.thrust[3])
    assert out.thrust[0] == pytest.approx(9.81)
    with pytest.raises(ValueError, match="state 1 is invalid"):
        ctrl.evaluate_batch(p, p, n, p, g, p, p)


def test_hover_at_the_reference_is_an_equilibrium() -> None:
    ctrl = paper_controller()
    z = np.zeros(3)
    out = ctrl.evaluate(z, z, [0, 0, 1.0], z, [0, 0, 9.81], z, z)
    assert out.thrust == pytest.approx(9.81, abs=1e-12)
    assert_close(out.tau, z, 0, 1e-12, "τ at hover")
    assert_close(out.omega_cl, z, 0, 1e-12, "ω^cl at hover")
    assert out.V == 0.0 and out.W == 0.0 and out.xi == 0.0


def test_linear_vtheta_controller_accepts_any_tilt() -> None:
    ctrl = VectorThrustController(v_theta=LinearVTheta(k=2.0, eps=3.0))
    z = np.zeros(3)
    out = ctrl.evaluate(z, z, [0, 0, -1.0], z, [0, 0, 9.81], z, z)  # upside down: ξ = 2 < ε
    assert out.xi == pytest.approx(2.0)
    assert out.thrust < 0
