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
from tests.numerics import reference_law as ref
from vt_offboard.control import (
    AxisGains,
    BarrierVTheta,
    LinearVTheta,
    SaturatedPD,
    VectorThrustController,
    paper_controller,
)
from vt_offboard.control.vector_thrust import _BLOCK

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
    """A random state (nᵀω = 0) with g in the box, inside the admissible set (bounded search)."""
    for _ in range(1000):
        p, v = rng.normal(scale=1.5, size=3), rng.normal(scale=1.5, size=3)
        n = unit(random_unit_in_cone(rng, 1.2))
        w = random_tangent(rng, n, 1.0)
        g = random_g_in_box(rng, ctrl.g, *ctrl.g_box)
        gd, gdd = rng.normal(scale=2.0, size=3), rng.normal(scale=2.0, size=3)
        try:
            out = ctrl.evaluate(p, v, n, w, g, gd, gdd)
        except ValueError:
            continue
        return p, v, n, w, g, gd, gdd, out
    raise AssertionError("no admissible state in 1000 draws")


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
    # the regression anchors are not the code's own output: T^cl(0) = 9.81 − u_z with
    # u_z = −0.5 σ(−1; 0.5) = 0.5 · 0.5/√1.25 = 0.2236068 gives 10.0336068 by hand, and the
    # independent reference (numerical (30)) gives the same τ^cl(0) and V_x(0)
    assert 9.81 + 0.25 / math.sqrt(1.25) == pytest.approx(10.033607, abs=1e-6)
    state = ([0, 0, -1.0], [-2.0, 0, 0], [0, 0, 1.0], [0, 0, 0.0], g, gd, gdd)
    x0 = tuple(np.array(x, dtype=float) for x in state)
    ctrl = paper_controller()
    assert_close(ref.tau_cl(ctrl, x0), [-1.773614, 4.442249, 0.0], 0, 1e-6, "reference τ^cl(0)")
    V0 = ref.reference(ctrl, *x0[:6]).V
    assert abs(V0 - 112.768442) < 1e-6
    assert math.degrees(paper_controller().alpha_star) == pytest.approx(24.5, abs=0.01)


@pytest.mark.parametrize("name", CONTROLLERS)
def test_law_matches_an_independent_reference_at_random_states(name: str) -> None:
    """Every output against tests/numerics/reference_law.py: (13)–(32) in matrix form from
    equations.md, with τ_ω_cl (30) by numerical differentiation, not the controller's closed
    forms."""
    ctrl = CONTROLLERS[name]
    rng = np.random.default_rng(10)
    for _ in range(20):
        p, v, n, w, g, gd, gdd, out = _random_state(rng, ctrl)
        r = ref.reference(ctrl, p, v, n, w, g, gd)
        for field in ("thrust", "xi", "V", "W"):
            got, want = getattr(out, field), getattr(r, field)
            assert got == pytest.approx(want, rel=1e-10, abs=1e-12), f"{name}: {field}"
        for field in ("n_cl", "omega_n_cl", "omega_cl", "e_omega", "n_star", "omega_star"):
            assert_close(getattr(out, field), getattr(r, field), 1e-10, 1e-12, f"{name}: {field}")
        tau = ref.tau_cl(ctrl, (p, v, n, w, g, gd, gdd))
        assert_close(out.tau, tau, 1e-6, 1e-7, f"{name}: τ^cl (31) with a numerical (30)")


@pytest.mark.parametrize("name", CONTROLLERS)
def test_eq30_tau_omega_cl_is_the_time_derivative_of_omega_cl(name: str) -> None:
    """τ_ω_cl against the central difference of the reference ω^cl (25) along the flow of (1)
    with the reference T^cl (19): the actual ω enters through ṅ = S(ω) n."""
    ctrl = CONTROLLERS[name]
    rng = np.random.default_rng(11)
    for _ in range(25):
        p, v, n, w, g, gd, gdd, out = _random_state(rng, ctrl)
        num = ref.tau_omega_cl(ctrl, (p, v, n, w, g, gd, gdd))
        assert_close(out.tau_omega_cl, num, 1e-6, 1e-7, f"{name}: τ_ω_cl (30)")


@pytest.mark.parametrize("name", CONTROLLERS)
def test_eq17_omega_n_cl_is_the_angular_velocity_of_n_cl(name: str) -> None:
    """ṅ_cl = S(ω_n_cl) n_cl, with n_cl = (g + u)/‖g + u‖ formed here from the law's u alone and
    differentiated numerically along the flow of (1) (T = nᵀ(g + u) formed here too)."""
    ctrl = CONTROLLERS[name]
    rng = np.random.default_rng(12)

    def n_cl(p: np.ndarray, v: np.ndarray, g: np.ndarray) -> np.ndarray:
        return unit(g + np.array(ctrl.law.jet(tuple(p), tuple(v)).u))

    for _ in range(20):
        p, v, n, _, g, gd, _, out = _random_state(rng, ctrl)
        T = n @ (g + np.array(ctrl.law.jet(tuple(p), tuple(v)).u))
        a = T * n - g
        num = central_diff(
            lambda h, p=p, v=v, g=g, a=a, gd=gd: n_cl(p + h * v, v + h * a, g + h * gd)
        )
        assert_close(num, np.cross(out.omega_n_cl, out.n_cl), 1e-6, 1e-8, f"{name}: ṅ_cl (17)")


@pytest.mark.parametrize("name", CONTROLLERS)
def test_eq32_dVdt_equals_minus_W_at_random_states(name: str) -> None:
    """V̇_x along the closed loop (T^cl, the controller's τ^cl) equals −W_x, and W_x ≥ 0; V_x and
    W_x are the reference's (23), (24), (32), not the controller's."""
    ctrl = CONTROLLERS[name]
    rng = np.random.default_rng(13)
    for _ in range(25):
        p, v, n, w, g, gd, gdd, out = _random_state(rng, ctrl)
        at = ref.flow(ctrl, (p, v, n, w, g, gd, gdd), tau=out.tau)
        dV = ref.central(lambda h, at=at: ref.reference(ctrl, *at(h)).V)
        W = ref.reference(ctrl, p, v, n, w, g, gd).W
        assert W >= 0
        assert_close(dV, -W, 1e-6, 1e-8 * (1 + W), f"{name}: dV_x/dt = −W_x (32)")


def test_hand_worked_state_off_the_reference() -> None:
    """The paper controller 1 m east of a hovering reference, at rest, level (n = e3, ω = 0,
    g = 9.81 e3, ġ = g̈ = 0), worked by hand from equations.md:

    σ(1; 0.5) = 0.5/√1.25 = 0.4472136, so u = (−0.5 · 0.4472136, 0, 0) = (−0.2236068, 0, 0)
    Tcl = (−0.2236068, 0, 9.81), ‖Tcl‖ = √(96.2361 + 0.05) = 9.8125481; T^cl = e3ᵀTcl = 9.81
    ξ = 1 − 9.81/9.8125481 = 0.0025481/9.8125481 = 2.59677e-4; V_θ = 5 ξ, V_θ' = 5
    ω_n_cl = 0: ġ = 0, v = 0 and u − Π(e3) Tcl = (−0.2236, 0, 0) − (−0.2236, 0, 0) = 0
    S(ncl) e3 = (ncl_y, −ncl_x, 0) = (0, 0.2236068/9.8125481, 0) = (0, 0.0227878, 0)
    ∂V_di/∂v (version A, β = 1/(2 k_p) = 1, h2 = 0, h2' = k_v) = β h1 k_v = 0.2236068 · 0.5 on x
      = (0.1118034, 0, 0); S(e3) of it = (0, 0.1118034, 0)
    ω^cl = −2 (0, 0.0227878, 0) − (9.8125481/5) (0, 0.1118034, 0)
         = (0, −0.0455757 − 0.2194152, 0) = (0, −0.2649909, 0)
      (ṅ = ω^cl × e3 = (−0.265, 0, 0): the thrust tilts west, back toward the reference)
    H1 = k_p σ_p (√(σ_p² + 1) − σ_p) = 0.25 (1.1180340 − 0.5) = 0.1545085
    V_di = (1 + β k_v²) H1 = 1.25 · 0.1545085 = 0.1931356
    W_di = −∂V/∂v · u = −0.1118034 · (−0.2236068) = 0.025 (v = 0)
    ‖S(e3) ncl‖² = ncl_x² = 0.0227878² = 5.19286e-4; W_x̄ = 0.025 + 2 · 5 · 5.19286e-4 = 0.0301929
    e_ω = S(e3)(0 − ω^cl) = −(e3 × (0, −0.2649909, 0)) = (−0.2649909, 0, 0)
    V_x = 0.1931356 + 5 · 2.59677e-4 + ½ · 10 · 0.2649909² = 0.1931356 + 0.0012984 + 0.3511010
    W_x = 0.0301929 + 2 · 10 · 0.2649909² = 0.0301929 + 1.4044039
    """
    z = np.zeros(3)
    out = paper_controller().evaluate([1.0, 0, 0], z, [0, 0, 1.0], z, [0, 0, 9.81], z, z)
    N = math.sqrt(9.81**2 + 0.05)
    assert pytest.approx(9.8125481, abs=1e-7) == N
    assert out.thrust == pytest.approx(9.81, abs=1e-12)
    assert_close(out.n_cl, [-0.2236068 / N, 0, 9.81 / N], 0, 1e-7, "n_cl")
    assert out.xi == pytest.approx(2.59677e-4, abs=1e-9)
    assert_close(out.omega_n_cl, z, 0, 1e-12, "ω_n_cl")
    assert_close(out.omega_cl, [0, -0.2649909, 0], 0, 1e-7, "ω^cl")
    assert_close(out.e_omega, [-0.2649909, 0, 0], 0, 1e-7, "e_ω")
    assert pytest.approx(0.1931356 + 0.0012984 + 0.3511010, abs=2e-7) == out.V
    assert pytest.approx(0.0301929 + 1.4044039, abs=2e-7) == out.W


@pytest.fixture(params=["compiled", "numpy"])
def batch_path(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> str:
    """``evaluate_batch`` by the compiled kernel (numba) or by numpy: both checked against the
    single-state law (``_jit.ENABLED`` is read at each call)."""
    from vt_offboard import _jit

    if request.param == "compiled" and not _jit.ENABLED:
        pytest.skip("numba not installed (or VT_PURE=1): no compiled path")
    monkeypatch.setattr(_jit, "ENABLED", request.param == "compiled")
    return str(request.param)


@pytest.mark.parametrize("name", CONTROLLERS)
def test_vectorised_form_gives_the_same_numbers(name: str, batch_path: str) -> None:
    ctrl = CONTROLLERS[name]
    rng = np.random.default_rng(14)
    states = [_random_state(rng, ctrl) for _ in range(40)]
    states += states[:3] * (_BLOCK // 2)  # 1.5 blocks of the vectorised loop, and a part
    cols = [np.array([s[i] for s in states]) for i in range(7)]
    batch = ctrl.evaluate_batch(*cols)
    assert batch.valid.all()
    for field in states[0][7]._fields:
        single = np.array([getattr(s[7], field) for s in states])
        assert_close(getattr(batch, field), single, 1e-13, 1e-13, field)


@pytest.mark.parametrize("N", [5, 2 * _BLOCK + 5], ids=["one-block", "three-blocks"])
def test_batch_masks_invalid_rows_and_keeps_the_rest(N: int, batch_path: str) -> None:
    ctrl = paper_controller()
    p = np.zeros((N, 3))
    n = np.tile([0.0, 0.0, 1.0], (N, 1))
    g = np.tile([0.0, 0.0, 9.81], (N, 1))
    bad_p, bad_n = N - 4, N - 2  # in the last block
    p[bad_p, 0] = np.nan
    n[bad_n] = [0.0, 0.0, 1.1]
    out = ctrl.evaluate_batch(p, p, n, p, g, p, p, invalid="mask")
    assert np.flatnonzero(~out.valid).tolist() == [bad_p, bad_n]
    assert np.isnan(out.tau[bad_p]).all() and np.isnan(out.thrust[bad_n])
    assert out.thrust[0] == pytest.approx(9.81)
    assert out.thrust[N - 1] == pytest.approx(9.81)
    with pytest.raises(ValueError, match=f"state {bad_p} is invalid"):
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
    # p = v = 0: u = 0, Tcl = g e3, so ξ = 1 − (−e3)ᵀe3 = 2 and T^cl = (−e3)ᵀ(9.81 e3) = −9.81
    assert out.xi == pytest.approx(2.0)
    assert out.thrust == pytest.approx(-9.81, abs=1e-12)


def test_batch_outside_the_admissible_set_is_masked_or_named(batch_path: str) -> None:
    """An upside-down row under a barrier ``V_θ`` (ε = 1.5): ξ ≈ 2 ≥ ε (22) is no state of the
    law. Masked, it is NaN with the rest intact; raised, the message gives its ξ and ε."""
    ctrl = CONTROLLERS["barrier-A"]
    N = 7
    z = np.zeros((N, 3))
    n = np.tile([0.0, 0.0, 1.0], (N, 1))
    n[3] = [0.0, 0.0, -1.0]
    g = np.tile([0.0, 0.0, 9.81], (N, 1))
    out = ctrl.evaluate_batch(z, z, n, z, g, z, z, invalid="mask")
    assert np.flatnonzero(~out.valid).tolist() == [3]
    assert np.isnan(out.xi[3]) and np.isnan(out.tau[3]).all()
    assert out.thrust[2] == pytest.approx(9.81, abs=1e-12)
    with pytest.raises(ValueError, match=r"ξ = 1 − nᵀn_cl = 2 ≥ ε = 1.5"):
        ctrl.evaluate_batch(z, z, n, z, g, z, z)


def test_batch_takes_read_only_and_strided_inputs(batch_path: str) -> None:
    """Broadcast (read-only) and column-sliced (strided) inputs, as the campaign's numpy path
    passes them, give the numbers of the same inputs made contiguous."""
    ctrl = paper_controller()
    rng = np.random.default_rng(21)
    N = 50
    wide = rng.normal(size=(N, 6)) * 0.3
    p = wide[:, ::2]  # strided
    n = rng.normal(size=(N, 3)) * 0.1 + [0.0, 0.0, 1.0]
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    g = np.broadcast_to(np.array([0.2, -0.1, 9.81]), (N, 3))  # read-only
    z = np.broadcast_to(np.zeros(3), (N, 3))
    got = ctrl.evaluate_batch(p, p, n, z, g, z, z)
    want = [ctrl.evaluate(p[i], p[i], n[i], z[i], g[i], z[i], z[i]) for i in range(N)]
    assert_close(got.tau, [w.tau for w in want], 1e-13, 1e-13, "tau")
    assert_close(got.thrust, [w.thrust for w in want], 1e-13, 1e-13, "thrust")
