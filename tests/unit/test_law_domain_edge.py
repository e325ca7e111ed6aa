"""The admissible set's edge, exactly: ``ξ = ε`` is outside (22), for every evaluation path.

Hand-worked: at ``p = v = 0`` the saturated PD gives ``u = 0``, so with ``g = g e3`` the
closed-loop thrust axis is ``n_cl = e3``; with ``n = e1`` (lying on its side) ``ξ = 1 − nᵀn_cl =
1`` exactly. A barrier ``V_θ`` with ``ε = 1`` is infinite there: the law must refuse the state,
not return what ``V_θ(ε)`` gives (issue 23 item 6: ``ξ < ε`` mutated to ``ξ ≤ ε`` survived).
"""

from __future__ import annotations

import pytest

from vt_offboard.config import build_controller
from vt_offboard.control import LawInput
from vt_offboard.errors import InvalidStateError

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
