"""The law's input paths and boundary errors, by hand (issue 23 item 6: mutants that survived).

Hand-worked states: at ``p = v = 0`` the saturated PD gives ``u = 0``, so ``T^cl = nᵀ g`` (19)
and ``n_cl = g / ‖g‖`` (14). Elsewhere ``u`` is the law's own, and ``g = −u`` puts the state
exactly where ``‖g + u‖ = 0`` (no thrust direction, (13)).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vt_offboard.config import build_controller
from vt_offboard.control import LawInput, paper_controller
from vt_offboard.control.law_types import as3
from vt_offboard.errors import InvalidStateError

G = 9.81
ZERO = (0.0, 0.0, 0.0)
UP = (0.0, 0.0, 1.0)


def test_law_input_checked_converts_each_field_in_its_place() -> None:
    """Lists, ints and arrays become float 3-tuples, each field where it was given."""
    x = LawInput.checked(
        [1, 2, 3],
        np.array([4.0, 5.0, 6.0]),
        (0, 0, 1),
        [7.0, 8.0, 9.0],
        np.array([0, 0, 10]),
        (11, 12, 13),
        [14, 15, 16],
    )
    assert x == LawInput(
        (1.0, 2.0, 3.0),
        (4.0, 5.0, 6.0),
        (0.0, 0.0, 1.0),
        (7.0, 8.0, 9.0),
        (0.0, 0.0, 10.0),
        (11.0, 12.0, 13.0),
        (14.0, 15.0, 16.0),
    )
    assert all(type(c) is float for field in x for c in field)
    with pytest.raises(InvalidStateError, match="n must be a unit vector"):
        LawInput.checked(ZERO, ZERO, (0.0, 0.0, 2.0), ZERO, (0.0, 0.0, G), ZERO, ZERO)


def test_a_float_array_beside_a_numpy_scalar_is_read_as_it_is() -> None:
    """A numpy scalar component sends every input through the careful conversion, where a
    (3,) float64 array is read without numpy's conversion: at hover, T^cl = nᵀ g = 9.81
    exactly (19)."""
    ctrl = build_controller(g=G)
    v = [np.float32(0.0), 0, 0]
    out = ctrl.evaluate(np.zeros(3), v, np.array(UP), ZERO, (0.0, 0.0, G), ZERO, ZERO)
    assert out.thrust == G
    assert out.n_cl == UP


def test_no_thrust_direction_is_named_whatever_component_of_u_vanishes() -> None:
    """g = −u(p, v) with every component of u non-zero and distinct (the state of
    test_kernel_scalar has u_y = u_z = 0): ‖g + u‖ = 0 exactly, named as such."""
    ctrl = build_controller(g=G)
    p, v = (0.3, -0.2, 0.1), (0.1, 0.4, 0.5)
    u = ctrl.law.jet(p, v).u
    assert len({abs(c) for c in u}) == 3 and min(abs(c) for c in u) > 0.05
    g = (-u[0], -u[1], -u[2])
    with pytest.raises(InvalidStateError, match=r"^‖g \+ u‖ is zero: g\(t\) is outside"):
        ctrl.evaluate(p, v, UP, ZERO, g, ZERO, ZERO)


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_xi_at_eps_with_a_small_g_is_named_as_xi_not_as_no_thrust(axis: int) -> None:
    """ξ = ε exactly (the barrier divides by zero there) with ‖g + u‖ = 0.5 < 1, g along each
    axis in turn: g = 0.5 e_i, p = v = 0 (u = 0), n ⟂ e_i, so n_cl = e_i and ξ = 1 − nᵀn_cl
    = 1 = ε (22)."""
    ctrl = build_controller(v_theta="barrier", eps=1.0, g=G)
    g = [0.0, 0.0, 0.0]
    g[axis] = 0.5
    n = [0.0, 0.0, 0.0]
    n[(axis + 1) % 3] = 1.0
    with pytest.raises(InvalidStateError, match=r"ξ = 1 − nᵀn_cl = 1 ≥ ε = 1 \(22\)"):
        ctrl.evaluate(ZERO, ZERO, n, ZERO, g, ZERO, ZERO)


@pytest.mark.parametrize("x", [[10**400, 0, 0], [10**400, 0, 0.0]])
def test_an_int_beyond_any_float_is_a_clear_error(x: list[float]) -> None:
    """10⁴⁰⁰ has no float: refused as input (not numpy's or float's OverflowError), whether
    the other components are ints (the careful path) or floats (the fast path's sum)."""
    ctrl = build_controller(g=G)
    with pytest.raises(InvalidStateError, match=r"^p must be a 3-vector of numbers"):
        ctrl.evaluate(x, ZERO, UP, ZERO, (0.0, 0.0, G), ZERO, ZERO)


def test_paper_controller_honours_its_version_and_gravity() -> None:
    """Version B by hand at p = (1, 0, 0), v = (0.5, 0, 0), gains 0.5 (σ(x) = 0.5 x/√(0.25 + x²)):
    β = half of k_v/(1 + k_v²/(4 k_p)) = 2/9, V = H1 + β σ(1) σ(0.5) + v²/2 with
    H1 = 0.25 (√1.25 − 0.5): 0.1545085 + (2/9)(0.4472136)(0.3535534) + 0.125 = 0.3146449.
    Gravity g = 1: Proposition 2's α⋆ = arccos(a/√(a² + 2 b²)) with a = g − r_z − u∞_z = 0.5
    and b = r_xy + u∞_xy = 3: arccos(0.5/√18.25) = 83.2786°."""
    jet = paper_controller(lyapunov="B").law.jet((1.0, 0.0, 0.0), (0.5, 0.0, 0.0))
    assert pytest.approx(0.3146449, abs=1e-7) == jet.V
    assert math.degrees(paper_controller(g=1.0).alpha_star) == pytest.approx(83.27863, abs=1e-5)


@pytest.mark.parametrize("field", range(7))
@pytest.mark.parametrize("shape", [(4,), (2,), (3, 1), (1, 3)])
def test_a_float_array_of_the_wrong_shape_is_named(field: int, shape: tuple[int, ...]) -> None:
    """A float64 array that is not (3,), in any of the seven places: refused with the field and
    its shape named (the fast path for (3,) float arrays must not take it)."""
    ctrl = build_controller(g=G)
    x: list[object] = [ZERO, ZERO, UP, ZERO, (0.0, 0.0, G), ZERO, ZERO]
    x[field] = np.full(shape, 0.5)
    name = LawInput._fields[field]
    with pytest.raises(InvalidStateError, match=rf"^{name} must have shape \(3,\), got"):
        ctrl.evaluate(*x)
    with pytest.raises(InvalidStateError, match=rf"^{name} must have shape \(3,\), got"):
        as3(name, x[field])  # type: ignore[arg-type]


def test_as3_gives_three_floats_from_any_numeric_array() -> None:
    """Ints, float32 and float64 arrays become three Python floats, by hand."""
    for arr in (np.array([1, 2, 3]), np.array([1.0, 2.0, 3.0], np.float32), np.arange(1.0, 4.0)):
        got = as3("p", arr)
        assert got == (1.0, 2.0, 3.0)
        assert all(type(c) is float for c in got), arr.dtype


def _state(**fields: tuple[float, float, float]) -> list[tuple[float, float, float]]:
    """A valid hover input (float 3-tuples), with some fields replaced."""
    x = dict(zip(LawInput._fields, (ZERO, ZERO, UP, ZERO, (0.0, 0.0, G), ZERO, ZERO), strict=True))
    x.update(fields)
    return list(x.values())


def test_every_non_finite_field_is_named_and_g_zero_is_said() -> None:
    ctrl = build_controller(g=G)
    nan = (math.nan, 0.0, 0.0)
    with pytest.raises(InvalidStateError, match=r"^non-finite input to the law: p, g, g_ddot$"):
        ctrl.evaluate(*_state(p=nan, g=(0.0, math.inf, G), g_ddot=nan))
    with pytest.raises(InvalidStateError, match=r"^g\(t\) is zero: no reference gravity$"):
        ctrl.evaluate(*_state(g=ZERO))


#: The 21 components in the law's input order, as (field, index).
_COMPONENTS = [(name, i) for name in LawInput._fields for i in range(3)]


@pytest.mark.parametrize("k", range(1, 21))
def test_two_components_near_the_float_maximum_are_refused(k: int) -> None:
    """``p_x`` and any later component at −1e308 (finite, but their sum is −inf and the law's
    own ``p²`` overflows): refused as an overflow, never evaluated (hand-worked: −2e308 is beyond
    the largest float, 1.8e308), whichever component it is."""
    x = [list(c) for c in _state()]
    x[0][0] = -1e308
    name, i = _COMPONENTS[k]
    field = LawInput._fields.index(name)
    x[field][i] = -1e308
    ctrl = build_controller(g=G)
    with pytest.raises(InvalidStateError, match=r"^non-finite input to the law: overflow$"):
        ctrl.evaluate(*(tuple(c) for c in x))
