"""The scalar law kernel (``control/kernel_scalar.py``, ``law_core.law_terms`` compiled: the
saturated PD's diagonal jet fed to the law's stages) against the independent reference of
``tests/numerics/reference_law.py`` ((13)–(32) in matrix form, ``τ_ω_cl`` (30) by numerical
differentiation), over random states including near-singular tilts and every law setting the
campaigns vary; the general form (``law_general``: the same stages fed through the
``DIJet``/``VTheta`` objects) against the kernel, which checks the jet's plumbing; and the
compiled kernel against its plain Python."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.helpers import assert_close
from tests.numerics import reference_law as ref
from vt_offboard.config import build_controller
from vt_offboard.control import kernel_scalar
from vt_offboard.control.barrier import BarrierVTheta
from vt_offboard.control.double_integrator import AxisGains, SaturatedPD
from vt_offboard.control.kernel_scalar import ScalarLawOutput, law_params, law_scalar
from vt_offboard.control.law_core import outside
from vt_offboard.control.presets import PRESETS
from vt_offboard.control.vector_thrust import LawInput, VectorThrustController
from vt_offboard.errors import ConfigError, InvalidStateError

#: Settings the campaigns vary: presets, Lyapunov versions, gains, V_θ families, ε and α.
LAWS: dict[str, dict[str, object]] = {
    "paper": dict(PRESETS["paper"]),
    "paper-B": dict(PRESETS["paper"]) | {"lyapunov": "B"},
    "flight": dict(PRESETS["flight"]),
    "flight-barrier": dict(PRESETS["flight"])
    | {"v_theta": "barrier", "v_theta_k": 10.0, "eps": 1.9},
    "barrier-alpha2": dict(PRESETS["flight"]) | {"v_theta": "barrier", "eps": 1.2, "alpha": 2.0},
    "gains-B-linear-eps": {
        "gains_xy": [1.3, 0.7, 0.8, 1.6],
        "gains_z": [0.9, 1.1, 0.4, 0.3],
        "lyapunov": "B",
        "v_theta": "linear",
        "v_theta_k": 12.0,
        "eps": 2.5,
        "k_theta": 3.5,
        "v_omega": 4.0,
        "k_omega": 1.5,
        "g_box": [2.0, 1.0],
    },
}


def _controller(name: str) -> VectorThrustController:
    kw = dict(LAWS[name])
    kw["g_box"] = tuple(kw["g_box"])  # type: ignore[arg-type]
    return build_controller(**kw)  # type: ignore[arg-type]


def _fields(r: ScalarLawOutput) -> dict[str, tuple[float, ...]]:
    """The kernel's named floats regrouped as LawOutput's fields."""
    out: dict[str, tuple[float, ...]] = {}
    for name in ("thrust", "V", "W", "xi"):
        out[name] = (getattr(r, name),)
    for name in ("omega_cl", "tau", "n_cl", "n_star", "omega_star", "omega_n_cl", "e_omega",
                 "tau_omega_cl"):  # fmt: skip
        out[name] = tuple(getattr(r, f"{name}_{ax}") for ax in "xyz")
    return out


def _states(rng: np.random.Generator, count: int) -> list[tuple[np.ndarray, ...]]:
    """Random states: positions to 5 m, velocities to 3 m/s, any tilt, rates to 3 rad/s, a
    moving reference (g within its box, ġ, g̈ nonzero); a third of them near-singular tilts
    (n within 1e-6..1e-2 rad of −n_cl, or ξ within 0.1–3 % of a barrier's ε), set up by the
    caller. Closer to ε the law itself is ill-conditioned (V_θ' ∝ (ε − ξ)⁻²): one ulp of ξ
    moves V by more than 1e-12 relative, in either implementation."""
    out = []
    for _ in range(count):
        p = rng.uniform(-5, 5, 3)
        v = rng.uniform(-3, 3, 3)
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        w = rng.uniform(-3, 3, 3)
        g = np.array(
            [rng.uniform(-1.5, 1.5), rng.uniform(-1.5, 1.5), 9.81 + rng.uniform(-0.5, 0.5)]
        )
        gd = rng.uniform(-1, 1, 3)
        gdd = rng.uniform(-1, 1, 3)
        out.append((p, v, n, w, g, gd, gdd))
    return out


def _near_singular(
    ctrl: VectorThrustController, x: tuple[np.ndarray, ...], rng: np.random.Generator
) -> np.ndarray:
    """A unit ``n`` a small angle from ``−n_cl`` (ξ ≈ 2 − δ²/2: S(n_cl) n ≈ 0, the law's
    direction ill-defined) or, for a barrier, just inside ξ = ε."""
    n_cl = np.asarray(ctrl.evaluate(*x).n_cl)
    perp = np.cross(n_cl, rng.normal(size=3))
    perp /= np.linalg.norm(perp)
    eps = ctrl.v_theta.eps
    if math.isfinite(eps) and eps <= 2.0:
        xi = eps * (1.0 - 10.0 ** rng.uniform(-3, -1.5))  # ξ = 1 − cos θ just below ε
        theta = math.acos(1.0 - xi)
    else:
        theta = math.pi - 10.0 ** rng.uniform(-6, -2)
    n = math.cos(theta) * n_cl + math.sin(theta) * perp
    return n / np.linalg.norm(n)


def _agree(kernel: ScalarLawOutput, ref: object, tol: float) -> None:
    for name, vals in _fields(kernel).items():
        want = np.atleast_1d(np.asarray(getattr(ref, name), dtype=float))
        got = np.asarray(vals)
        scale = np.maximum(1.0, np.abs(want))
        assert np.all(np.abs(got - want) <= tol * scale), (name, got, want)


def _agree_with_reference(
    kernel: ScalarLawOutput,
    ctrl: VectorThrustController,
    x: tuple[np.ndarray, ...],
    with_tau: bool,
) -> None:
    """Every output against the reference: the algebraic ones to 1e-9 relative; ``τ_ω_cl``
    (30) and ``τ^cl`` (31) against the reference's numerical derivative (``with_tau``)."""
    r = ref.reference(ctrl, *x[:6])
    got = _fields(kernel)
    for name in ("thrust", "xi", "V", "W", "n_cl", "omega_n_cl", "omega_cl", "e_omega",
                 "n_star", "omega_star"):  # fmt: skip
        want = np.atleast_1d(np.asarray(getattr(r, name), dtype=float))
        scale = np.maximum(1.0, np.abs(want))
        assert np.all(np.abs(np.asarray(got[name]) - want) <= 1e-9 * scale), (name, got, want)
    if with_tau:
        assert_close(got["tau_omega_cl"], ref.tau_omega_cl(ctrl, x), 1e-6, 1e-7, "τ_ω_cl (30)")
        assert_close(got["tau"], ref.tau_cl(ctrl, x), 1e-6, 1e-7, "τ^cl (31)")


@pytest.mark.parametrize("law", sorted(LAWS))
def test_kernel_matches_the_reference_over_random_and_near_singular_states(law: str) -> None:
    """The kernel against the independent reference (``τ`` by numerical differentiation at
    the regular states: near a singular tilt a finite difference is not accurate to 1e-6),
    and the general form ``law_general`` (the stages through the objects' jet) against the
    kernel to 1e-12 at every state."""
    ctrl = _controller(law)
    lp = law_params(ctrl)
    rng = np.random.default_rng(sum(map(ord, law)))
    checked = singular = 0
    for i, x0 in enumerate(_states(rng, 300)):
        x = x0
        near = i % 3 == 0
        if near:
            try:
                x = (x0[0], x0[1], _near_singular(ctrl, x0, rng), *x0[3:])
            except InvalidStateError:
                continue  # the start itself outside a barrier's set: drawn again next time
            singular += 1
        try:
            ctrl.evaluate(*x)  # its input checks: outside the admissible set it raises
        except InvalidStateError:
            got = law_scalar(*(float(c) for a in x for c in a), lp)
            assert not got.valid and math.isnan(got.thrust) and math.isnan(got.tau_x)
            continue
        got = law_scalar(*(float(c) for a in x for c in a), lp)
        assert got.valid
        _agree_with_reference(got, ctrl, x, with_tau=not near)
        general = ctrl._kernel_general(LawInput(*(tuple(float(c) for c in a) for a in x)))
        _agree(got, general, 1e-12)
        checked += 1
    assert checked >= 150 and singular >= 50  # a small ε leaves many random tilts outside


@pytest.mark.parametrize("law", ["flight-barrier", "barrier-alpha2", "paper"])
def test_compiled_kernel_equals_its_plain_python(law: str) -> None:
    """The numba-compiled kernel against its own source run as plain Python (``py_func``)."""
    py = getattr(law_scalar, "py_func", None)
    if py is None:
        pytest.skip("numba is not installed (or VT_PURE=1): the kernel is plain Python")
    ctrl = _controller(law)
    lp = law_params(ctrl)
    rng = np.random.default_rng(4)
    for x in _states(rng, 100):
        args = [float(c) for a in x for c in a]
        a, b = law_scalar(*args, lp), py(*args, lp)
        assert a.valid == b.valid
        if a.valid:
            for u, w in zip(a[:-1], b[:-1], strict=True):
                assert abs(u - w) <= 1e-12 * max(1.0, abs(w))


def test_outside_the_barrier_is_invalid_not_an_error() -> None:
    """ξ ≥ ε (22): evaluate raises; the kernel answers NaN with valid = False."""
    ctrl = _controller("flight-barrier")
    x = (np.zeros(3), np.zeros(3), np.array([0.0, 0.0, -1.0]), np.zeros(3),
         np.array([0.0, 0.0, 9.81]), np.zeros(3), np.zeros(3))  # fmt: skip
    with pytest.raises(InvalidStateError):
        ctrl.evaluate(*x)
    r = law_scalar(*(float(c) for a in x for c in a), law_params(ctrl))
    assert not r.valid
    assert all(math.isnan(v) for v in r[:-1])


def test_exactly_no_thrust_direction_is_the_clear_error() -> None:
    """g = −u(p, v) by hand (the saturated PD's own u at that state): ‖g + u‖ = 0, n_cl is
    undefined (13); evaluate names it (an InvalidStateError), never a ZeroDivisionError."""
    ctrl = build_controller()
    p, v = (0.3, -0.2, 0.1), (0.1, 0.2, -0.1)
    u = ctrl.law.jet(np.array(p), np.array(v)).u
    g = tuple(-float(c) for c in u)
    with pytest.raises(InvalidStateError, match="g \\+ u"):
        ctrl.evaluate(p, v, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), g, (0.0,) * 3, (0.0,) * 3)


def test_hover_at_rest_by_hand() -> None:
    """At the origin, level, at rest: T^cl = g (19), no torque, V = 0 (hand-worked)."""
    ctrl = _controller("flight")
    r = law_scalar(0, 0, 0, 0, 0, 0, 0, 0, 1.0, 0, 0, 0, 0, 0, 9.81, 0, 0, 0, 0, 0, 0,
                   law_params(ctrl))  # fmt: skip
    assert r.thrust == 9.81
    assert (r.tau_x, r.tau_y, r.tau_z) == (0.0, 0.0, 0.0)
    assert r.V == 0.0 and r.xi == 0.0


def test_laws_the_kernel_does_not_cover_are_refused() -> None:
    class OtherVTheta(BarrierVTheta):
        pass

    ctrl = VectorThrustController(
        law=SaturatedPD(xy=AxisGains(), z=AxisGains()), v_theta=OtherVTheta()
    )
    with pytest.raises(ConfigError, match="linear and barrier"):
        law_params(ctrl)


def test_the_compiled_form_of_outside_is_22_on_floats() -> None:
    """The compiled code's admissible-set test (registered for ``outside``, run only by numba):
    ``ξ ≥ ε`` (22) or a NaN ``ξ`` is outside, on both sides of the edge (binary-exact)."""
    eps = 0.375
    below = math.nextafter(eps, 0.0)
    cases = [(0.0, False), (below, False), (eps, True), (1.0, True), (math.nan, True)]
    for xi, want in cases:
        assert kernel_scalar._outside_compiled(xi, eps) is want, xi
        assert outside(xi, eps) is want, xi  # the plain form, the same answer
