"""The admissible set's edge, exactly: ``ξ = ε`` is outside (22), for every evaluation path.

Hand-worked: at ``p = v = 0`` the saturated PD gives ``u = 0``, so with ``g = g e3`` the
closed-loop thrust axis is ``n_cl = e3``; with ``n = e1`` (lying on its side) ``ξ = 1 − nᵀn_cl =
1`` exactly. A barrier ``V_θ`` with ``ε = 1`` is infinite there: the law must refuse the state,
not return what ``V_θ(ε)`` gives (issue 23 item 6: ``ξ < ε`` mutated to ``ξ ≤ ε`` survived).
"""

from __future__ import annotations

import math

import pytest

from vt_offboard.config import build_controller
from vt_offboard.control import BarrierVTheta, LawInput
from vt_offboard.errors import ConfigError, InvalidStateError

G = 9.81
ZERO = (0.0, 0.0, 0.0)
ON_ITS_SIDE = LawInput(ZERO, ZERO, (1.0, 0.0, 0.0), ZERO, (0.0, 0.0, G), ZERO, ZERO)
TILTED = LawInput(ZERO, ZERO, (0.6, 0.0, 0.8), ZERO, (0.0, 0.0, G), ZERO, ZERO)  # ξ = 0.2


def _barrier(eps: float):  # type: ignore[no-untyped-def]
    return build_controller(v_theta="barrier", eps=eps, g=G)


def test_xi_exactly_at_eps_is_outside_the_admissible_set() -> None:
    ctrl = _barrier(1.0)
    with pytest.raises(InvalidStateError, match=r"ξ = 1 − nᵀn_cl = 1 ≥ ε = 1 \(22\)"):
        ctrl.evaluate(*ON_ITS_SIDE)
    with pytest.raises(InvalidStateError, match=r"≥ ε = 1 \(22\)"):
        ctrl.evaluate_unchecked(ON_ITS_SIDE)


def test_just_inside_the_edge_the_law_evaluates() -> None:
    """ε slightly above ξ = 1: inside, a finite law; and ξ = 0.2 by hand for n = (0.6, 0, 0.8)."""
    out = _barrier(1.0 + 1e-6).evaluate(*ON_ITS_SIDE)
    assert out.xi == 1.0
    assert _barrier(1.0).evaluate(*TILTED).xi == pytest.approx(0.2, abs=1e-15)


# -- the input checks' edges (issue 23 item 6) ----------------------------------------------------
@pytest.mark.parametrize(
    ("norm", "ok"),
    [(1 + 0.9e-6, True), (1 - 0.9e-6, True), (1 + 1.1e-6, False), (1 - 1.1e-6, False)],
)
def test_n_within_1e_6_of_unit_length_is_accepted_and_beyond_it_refused(
    norm: float, ok: bool
) -> None:
    """‖n‖ itself against the tolerance (not ‖n‖² or ‖n‖³: 1 + 0.9e-6 cubed is past it)."""
    ctrl = build_controller(g=G)
    x = LawInput(ZERO, ZERO, (0.0, 0.0, norm), ZERO, (0.0, 0.0, G), ZERO, ZERO)
    if ok:
        assert ctrl.evaluate(*x).thrust == pytest.approx(norm * G)  # T = nᵀ g at u = 0 (19)
    else:
        with pytest.raises(InvalidStateError, match="n must be a unit vector"):
            ctrl.evaluate(*x)


@pytest.mark.parametrize("g", [(0.0, 1.0, 1.0), (1.0, 1.0, 0.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0)])
def test_any_nonzero_g_is_a_g(g: tuple[float, float, float]) -> None:
    """g = 0 is refused; every g ≠ 0 is not, whichever components vanish or cancel in a wrong
    sum of squares. At p = v = 0 (u = 0) with n along g: ξ = 0 and T = nᵀ g = ‖g‖ (19)."""
    ctrl = build_controller(g=G)
    norm = math.sqrt(sum(c * c for c in g))
    n = (g[0] / norm, g[1] / norm, g[2] / norm)
    out = ctrl.evaluate(ZERO, ZERO, n, ZERO, g, ZERO, ZERO)
    assert out.xi == pytest.approx(0.0, abs=1e-15)
    assert out.thrust == pytest.approx(norm)
    with pytest.raises(InvalidStateError):
        ctrl.evaluate(ZERO, ZERO, (0.0, 0.0, 1.0), ZERO, ZERO, ZERO, ZERO)


@pytest.mark.parametrize(("kw", "name"), [({"k": 0.0}, "V_θ gain k"), ({"eps": 0.0}, "barrier ε")])
def test_a_barrier_with_a_non_positive_parameter_names_it(kw: dict[str, float], name: str) -> None:
    with pytest.raises(ConfigError, match=f"^{name} must be a finite number > 0"):
        BarrierVTheta(**kw)
