"""Proposition 2, Corollary 8 and the input validation, as properties over random states."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from vt_offboard.control import (
    AxisGains,
    BarrierVTheta,
    LinearVTheta,
    SaturatedPD,
    VectorThrustController,
    paper_controller,
)
from vt_offboard.errors import ConfigError, InvalidStateError

finite = st.floats(-50, 50, allow_nan=False)
vec3 = st.tuples(finite, finite, finite).map(np.array)
unit01 = st.floats(0, 1)
box = st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1))


def _g_in_box(ctrl: VectorThrustController, b: tuple[float, float, float]) -> np.ndarray:
    r_xy, r_z = ctrl.g_box
    return np.array([b[0] * r_xy, b[1] * r_xy, ctrl.g + b[2] * r_z])


def _tilted(tilt: float, az: float) -> np.ndarray:
    return np.array([math.sin(tilt) * math.cos(az), math.sin(tilt) * math.sin(az), math.cos(tilt)])


# Proposition 2 by hand: cos α⋆ = a / √(a² + 2 b²), a = g − r_z − u∞_z, b = r_xy + u∞_xy, with
# u∞ = k_p σ_p + k_v σ_v per axis group.
# paper: u∞ = 0.5 · 0.5 + 0.5 · 0.5 = 0.5 everywhere, r = (2.5, 0): a = 9.81 − 0.5 = 9.31,
#   b = 2.5 + 0.5 = 3, cos α⋆ = 9.31/√(86.6761 + 18) = 9.31/10.231134 = 0.909967 (α⋆ = 24.50°)
# second: u∞_xy = 2 · 0.7 + 1 · 1 = 2.4, u∞_z = 1 · 1 + 2 · 1 = 3, r = (1, 3): a = 9.81 − 3 − 3
#   = 3.81, b = 1 + 2.4 = 3.4, cos α⋆ = 3.81/√(14.5161 + 23.12) = 3.81/6.134827 = 0.621044
GAIN_SETS = {
    "paper": (paper_controller(), 9.31 / math.sqrt(9.31**2 + 2 * 3.0**2)),
    "second": (
        VectorThrustController(
            law=SaturatedPD(xy=AxisGains(2.0, 1.0, 0.7, 1.0), z=AxisGains(1.0, 2.0, 1.0, 1.0)),
            g_box=(1.0, 3.0),
        ),
        3.81 / math.sqrt(3.81**2 + 2 * 3.4**2),
    ),
}
COS_ALPHA_PAPER = GAIN_SETS["paper"][1]


@pytest.mark.parametrize("name", list(GAIN_SETS))
def test_prop2_alpha_star_is_the_hand_value(name: str) -> None:
    ctrl, cos_alpha = GAIN_SETS[name]
    assert math.cos(ctrl.alpha_star) == pytest.approx(cos_alpha, abs=1e-12)
    assert cos_alpha == pytest.approx({"paper": 0.909967, "second": 0.621044}[name], abs=1e-6)


@pytest.mark.parametrize("name", list(GAIN_SETS))
@given(p=vec3, v=vec3, b=box)
def test_prop2_n_cl_stays_in_the_cone(name: str, p: np.ndarray, v: np.ndarray, b: tuple) -> None:
    ctrl, cos_alpha = GAIN_SETS[name]
    z = np.zeros(3)
    out = ctrl.evaluate(p, v, [0, 0, 1.0], z, _g_in_box(ctrl, b), z, z)
    assert out.n_cl[2] >= cos_alpha - 1e-12


@pytest.mark.parametrize("name", list(GAIN_SETS))
@pytest.mark.parametrize("sx", [1.0, -1.0])
@pytest.mark.parametrize("sy", [1.0, -1.0])
def test_prop2_cone_is_reached_at_the_worst_corner(name: str, sx: float, sy: float) -> None:
    """The bound is tight: g at a lower corner of the box and u saturated against it
    (p, v far on the other side) put n_cl on the cone, to the saturation's 1e-9."""
    ctrl, cos_alpha = GAIN_SETS[name]
    r_xy, r_z = ctrl.g_box
    g = np.array([-sx * r_xy, -sy * r_xy, ctrl.g - r_z])
    far = np.array([sx, sy, 1.0]) * 1e5
    z = np.zeros(3)
    out = ctrl.evaluate(far, far, [0, 0, 1.0], z, g, z, z)
    assert out.n_cl[2] == pytest.approx(cos_alpha, abs=1e-6)
    assert out.n_cl[2] >= cos_alpha - 1e-12


@given(
    eps=st.floats(1.01, 2.0),
    frac=unit01,
    az=st.floats(0, 2 * math.pi),
    p=vec3,
    v=vec3,
    b=box,
)
def test_cor8_cone_of_initial_thrust_axes_is_admissible(
    eps: float, frac: float, az: float, p: np.ndarray, v: np.ndarray, b: tuple
) -> None:
    """For ε ∈ (1, 2], every n(0) in C(arccos(1 − ε) − α⋆, e3) gives ξ(0) < ε."""
    ctrl = VectorThrustController(v_theta=BarrierVTheta(k=1.0, eps=eps))  # the paper's law, box
    half = math.acos(1 - eps) - math.acos(COS_ALPHA_PAPER)
    n = _tilted(frac * half * (1 - 1e-9), az)
    z = np.zeros(3)
    g = _g_in_box(ctrl, b)
    out = ctrl.evaluate(p, v, n, z, g, z, z)
    n_cl = g + np.array(ctrl.law.jet(tuple(p), tuple(v)).u)  # (13), (14) formed here
    xi = 1 - n @ n_cl / np.linalg.norm(n_cl)  # (22)
    assert xi < eps
    assert out.xi == pytest.approx(xi, abs=1e-12)


def test_inadmissible_state_is_refused_with_the_reason() -> None:
    ctrl = VectorThrustController(v_theta=BarrierVTheta(k=1.0, eps=0.5))
    z = np.zeros(3)
    with pytest.raises(InvalidStateError, match=r"admissible set: ξ .* ≥ ε"):
        ctrl.evaluate(z, z, _tilted(1.2, 0.0), z, [0, 0, 9.81], z, z)


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("p", [np.nan, 0, 0], "non-finite input to the law: p"),
        ("omega", [0, np.inf, 0], "non-finite input to the law: omega"),
        ("g_ddot", [0, 0, -np.inf], "non-finite input to the law: g_ddot"),
        ("n", [0, 0, 1.01], "unit vector"),
        ("n", [0, 0, 0], "unit vector"),
        ("v", [0, 0], "shape"),
        ("g", "abc", "3-vector of numbers"),
        ("g", [0, 0, 0], "g\\(t\\) is zero"),
    ],
)
def test_bad_inputs_raise_clear_errors(field: str, value: object, message: str) -> None:
    args = {
        "p": [0.1, 0, 0],
        "v": [0, 0, 0],
        "n": [0, 0, 1.0],
        "omega": [0, 0, 0],
        "g": [0, 0, 9.81],
        "g_dot": [0, 0, 0],
        "g_ddot": [0, 0, 0],
    }
    args[field] = value
    with pytest.raises(InvalidStateError, match=message):
        paper_controller().evaluate(**args)  # type: ignore[arg-type]


@given(p=vec3, v=vec3, n=vec3, w=vec3, g=vec3)
def test_law_never_returns_nan(p, v, n, w, g) -> None:  # type: ignore[no-untyped-def]
    """Any finite input either raises a clear error or gives finite outputs."""
    nn = np.linalg.norm(n)
    n = n / nn if nn > 1e-3 else np.array([0.0, 0.0, 1.0])
    try:
        out = paper_controller().evaluate(p, v, n, w, g, w, p)
    except InvalidStateError:
        return
    for field in out._fields:
        assert np.all(np.isfinite(getattr(out, field))), field


@pytest.mark.parametrize(
    ("build", "message"),
    [
        (
            lambda: VectorThrustController(law=SaturatedPD(z=AxisGains(5.0, 5.0, 1.0, 1.0))),
            r"assumption \(9\)",
        ),
        (lambda: VectorThrustController(g_box=(2.5, 9.5)), r"assumption \(9\)"),
        (lambda: VectorThrustController(g_box=(2.5, 10.0)), r"assumption \(2\)"),
        (lambda: AxisGains(k_p=-1.0), "k_p must be a finite number > 0"),
        (lambda: AxisGains(sigma_v=math.nan), "sigma_v"),
        (lambda: LinearVTheta(eps=1.5), r"ε > 2"),
        (lambda: BarrierVTheta(eps=2.5), r"ε ≤ 2"),
        (lambda: BarrierVTheta(alpha=0.5), r"α must be ≥ 1"),
        (lambda: SaturatedPD(lyapunov="C"), "version must be"),  # type: ignore[arg-type]
        (lambda: SaturatedPD(lyapunov="B", beta_B=(10.0, 0.1)), "β_xy must lie"),
        (lambda: VectorThrustController(k_theta=0.0), "k_theta"),
    ],
)
def test_config_errors_name_the_assumption(build, message: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ConfigError, match=message):
        build()


def test_version_B_beta_bound_is_the_hand_value() -> None:
    """k_v/(1 + k_v²/(4 k_p)) with the paper's k_p = k_v = 0.5: 0.5/(1 + 0.25/2) = 0.5/1.125
    = 0.444444: β = 0.44 is a valid version-B pair, 0.45 is refused."""
    assert AxisGains().beta_B_max == pytest.approx(0.5 / 1.125, abs=1e-15)
    SaturatedPD(lyapunov="B", beta_B=(0.44, 0.44))
    with pytest.raises(ConfigError, match="β_xy must lie"):
        SaturatedPD(lyapunov="B", beta_B=(0.45, 0.2))
    with pytest.raises(ConfigError, match="β_z must lie"):
        SaturatedPD(lyapunov="B", beta_B=(0.2, 0.45))


@given(p=vec3, v=vec3)
def test_version_B_near_its_beta_bound_is_still_a_lyapunov_pair(
    p: np.ndarray, v: np.ndarray
) -> None:
    """(12) at β = 0.44, just inside the bound 0.444: V_di > 0 and W_di = −∂V/∂p·v − ∂V/∂v·u > 0
    away from the origin (formed here from the jet's gradients)."""
    jet = SaturatedPD(lyapunov="B", beta_B=(0.44, 0.44)).jet(tuple(p), tuple(v))
    if np.linalg.norm(np.concatenate([p, v])) > 1e-6:  # not at the origin (nor underflowing)
        W = -np.dot(jet.grad_p, v) - np.dot(jet.grad_v, jet.u)
        assert jet.V > 0
        assert W > 0
