"""``evaluate_batch``'s and ``evaluate``'s refusals, by hand (issue 23 item 6: mutants that
survived): each names the input or the quantity at fault, and a masked batch stays quiet.

Hand-worked: at ``p = v = 0`` the saturated PD gives ``u = 0``, so with ``g = 9.81 e3`` the
closed-loop axis is ``n_cl = e3`` and ``T^cl = nᵀ g`` (19); ``n = e1`` then has ``ξ = 1`` (22).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from tests.helpers import assert_close
from tests.numerics import reference_law as ref
from vt_offboard import _jit
from vt_offboard.config import build_controller
from vt_offboard.control import LawInput, LinearVTheta, SaturatedPD, VectorThrustController, batch
from vt_offboard.control.law_core import law_params, law_scalar
from vt_offboard.errors import ConfigError, InvalidStateError

G = 9.81
ZERO = (0.0, 0.0, 0.0)
ON_ITS_SIDE = LawInput(ZERO, ZERO, (1.0, 0.0, 0.0), ZERO, (0.0, 0.0, G), ZERO, ZERO)  # ξ = 1


def _rows(count: int) -> list[np.ndarray]:
    """``count`` hover states as the seven (N, 3) inputs."""
    z = np.zeros((count, 3))
    up = np.tile([0.0, 0.0, 1.0], (count, 1))
    g = np.tile([0.0, 0.0, G], (count, 1))
    return [z, z.copy(), up, z.copy(), g, z.copy(), z.copy()]


def test_beyond_eps_both_single_paths_name_xi() -> None:
    """ξ = 1 > ε = 0.5, not on the edge (no division by zero): the ξ check of (22) itself."""
    ctrl = build_controller(v_theta="barrier", eps=0.5, g=G)
    for call in (lambda: ctrl.evaluate(*ON_ITS_SIDE), lambda: ctrl.evaluate_unchecked(ON_ITS_SIDE)):
        with pytest.raises(InvalidStateError, match=r"ξ = 1 − nᵀn_cl = 1 ≥ ε = 0.5 \(22\)"):
            call()


@pytest.mark.parametrize(("index", "name"), [(0, "p"), (1, "v"), (6, "g_ddot")])
def test_a_batch_input_of_the_wrong_shape_is_named(index: int, name: str) -> None:
    ctrl = build_controller(g=G)
    for bad in (np.zeros((2, 4)), np.zeros(3)):
        rows = _rows(2)
        rows[index] = bad
        with pytest.raises(InvalidStateError, match=rf"^{name} must have shape \(N, 3\), got"):
            ctrl.evaluate_batch(*rows)
    rows = _rows(2)
    rows[index] = [["a", "b", "c"], ["d", "e", "f"]]
    with pytest.raises(InvalidStateError, match=rf"^{name} must be an \(N, 3\) array of numbers"):
        ctrl.evaluate_batch(*rows)


def test_batch_inputs_of_different_lengths_are_refused_with_the_lengths() -> None:
    ctrl = build_controller(g=G)
    rows = _rows(2)
    rows[3] = np.zeros((3, 3))
    with pytest.raises(InvalidStateError, match=r"^batch inputs have different lengths: \[2, 3\]$"):
        ctrl.evaluate_batch(*rows)


def test_a_masked_batch_divides_by_zero_and_overflows_quietly() -> None:
    """Row 0 hovers (T = 9.81), row 1 sits on the barrier's edge ξ = ε = 1 (its 1/(ε − ξ) divides
    by zero), row 2 has p_z = 1e200 (p² overflows): no RuntimeWarning reaches the caller, the
    edge row is masked, the others valid."""
    ctrl = build_controller(v_theta="barrier", eps=1.0, g=G)
    rows = _rows(3)
    rows[2][1] = (1.0, 0.0, 0.0)
    rows[0][2] = (0.0, 0.0, 1e200)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out = ctrl.evaluate_batch(*rows, invalid="mask")
    assert out.valid.tolist() == [True, False, True]
    assert out.thrust[0] == G
    assert np.isnan(out.thrust[1])


def test_xi_exactly_at_eps_is_refused_where_the_barrier_does_not_divide_by_zero() -> None:
    """α = 1.5, ε = 0.375: in floats ε^α − ε · ε^(α−1) = 2.8e-17, not 0, so V_θ(ε) comes out
    finite (about 1e16) instead of dividing by zero; the state is still outside (22). Hand-worked
    ξ = ε exactly: g = 8 e3 (so 1/‖g‖ = 0.125 and n_cl = e3 exactly), p = v = 0, n_z = 0.625:
    ξ = 1 − 0.625 = 0.375."""
    assert 0.375**1.5 - 0.375 * 0.375**0.5 != 0.0  # the premise, in this machine's floats
    ctrl = build_controller(v_theta="barrier", eps=0.375, alpha=1.5, g=G)
    n = ((1.0 - 0.625**2) ** 0.5, 0.0, 0.625)
    x = LawInput(ZERO, ZERO, n, ZERO, (0.0, 0.0, 8.0), ZERO, ZERO)
    with pytest.raises(InvalidStateError, match=r"ξ = 1 − nᵀn_cl = 0.375 ≥ ε = 0.375 \(22\)"):
        ctrl.evaluate(*x)
    with pytest.raises(InvalidStateError, match=r"≥ ε = 0.375 \(22\)"):
        ctrl.evaluate_unchecked(x)


def test_the_kernel_marks_xi_exactly_at_eps_invalid() -> None:
    """The state of the test above through the kernel itself (law_core.law_scalar, no check of
    the controller after it): ``valid`` False and NaN outputs at ξ = ε, even where V_θ(ε) is
    finite."""
    ctrl = build_controller(v_theta="barrier", eps=0.375, alpha=1.5, g=G)
    n = ((1.0 - 0.625**2) ** 0.5, 0.0, 0.625)
    comps = (*ZERO, *ZERO, *n, *ZERO, 0.0, 0.0, 8.0, *ZERO, *ZERO)
    r = law_scalar(*comps, law_params(ctrl))
    assert not r.valid
    assert all(math.isnan(c) for c in r[:-1])


def test_laws_the_kernel_does_not_cover_are_named_with_their_type() -> None:
    class OtherPD(SaturatedPD):
        pass

    class OtherLinear(LinearVTheta):
        pass

    with pytest.raises(ConfigError, match=r"saturated PD only, not <class '.*OtherPD'>$"):
        law_params(VectorThrustController(law=OtherPD()))
    with pytest.raises(ConfigError, match=r"linear and barrier V_θ, not <class '.*OtherLinear'>$"):
        law_params(VectorThrustController(v_theta=OtherLinear()))


def test_the_batch_g_check_takes_every_component_and_any_g_above_zero() -> None:
    """Rows with g along y (n along it: ξ = 0, T = nᵀ g = 9.81) and a small g = 0.5 e3
    (T = 0.5) are states, not refused; a row with g = 0 is refused by its index, as a bad input
    rather than an admissible-set fault."""
    ctrl = build_controller(g=G)
    rows = _rows(3)
    rows[2][1], rows[4][1] = (0.0, 1.0, 0.0), (0.0, G, 0.0)
    rows[4][2] = (0.0, 0.0, 0.5)
    out = ctrl.evaluate_batch(*rows)
    assert out.thrust.tolist() == [G, G, 0.5]
    assert out.xi.tolist() == [0.0, 0.0, 0.0]
    rows[4][1] = ZERO
    with pytest.raises(InvalidStateError, match=r"^state 1 is invalid \(non-finite input"):
        ctrl.evaluate_batch(*rows)


def test_a_masked_row_leaves_the_valid_rows_their_own_values() -> None:
    """Row 0 tilted, n = (0.6, 0, 0.8) at p = v = 0: T = 0.8 · 9.81 = 7.848 and ξ = 0.2 by hand;
    row 1 has a NaN (masked). Row 0 keeps its numbers, not the masked rows' stand-in's."""
    ctrl = build_controller(g=G)
    rows = _rows(2)
    rows[2][0] = (0.6, 0.0, 0.8)
    rows[0][1] = (math.nan, 0.0, 0.0)
    out = ctrl.evaluate_batch(*rows, invalid="mask")
    assert out.valid.tolist() == [True, False]
    assert out.thrust[0] == pytest.approx(7.848, abs=1e-12)
    assert out.xi[0] == pytest.approx(0.2, abs=1e-15)


@pytest.fixture
def compiled_wrapper(monkeypatch: pytest.MonkeyPatch) -> None:
    """``_batch_compiled`` taken for any batch size: numba imported (``VT_PURE=1`` leaves the
    kernels plain Python, the same rows, slowly) and ``ENABLED`` set, so the wrapper's own
    logic (row status, masking, the errors) runs with or without compilation."""
    pytest.importorskip("numba")
    monkeypatch.setattr(_jit, "ENABLED", True)


def _mixed_rows() -> list[np.ndarray]:
    """Four rows: a hover, a NaN ω, n = e1 (ξ = 1, outside ε = 0.5) and a tracking state."""
    rows = _rows(4)
    rows[3][1] = (math.nan, 0.0, 0.0)  # ω of row 1
    rows[2][2] = (1.0, 0.0, 0.0)  # n of row 2: on its side
    rows[0][3] = (0.3, -0.2, 0.1)  # p, v and ω of row 3
    rows[1][3] = (0.1, 0.2, -0.1)
    rows[3][3] = (0.05, -0.02, 0.0)
    return rows


def test_the_compiled_wrapper_masks_and_names_rows(compiled_wrapper: None) -> None:
    """(22), (19), (14) by hand on the hover row; the tracking row against the independent
    reference law; the bad row and the outside row NaN and not valid, or each named."""
    ctrl = build_controller(v_theta="barrier", eps=0.5, g=G)
    rows = _mixed_rows()
    rows[4] = np.broadcast_to(np.array([0.0, 0.0, G]), (4, 3))  # read-only: copied, not refused
    out = batch._batch_compiled(ctrl._lp, ctrl.evaluate, rows, 4, "mask")
    assert out is not None
    assert out.valid.tolist() == [True, False, False, True]
    assert out.thrust[0] == G and out.n_cl[0].tolist() == [0.0, 0.0, 1.0] and out.xi[0] == 0.0
    assert all(np.isnan(out.thrust[1:3])) and np.isnan(out.tau[1:3]).all()
    want = ref.reference(ctrl, *(np.asarray(r[3]) for r in rows[:6]))
    assert_close(out.thrust[3], want.thrust, 1e-12, 1e-12, "T^cl (19)")
    assert_close(out.omega_cl[3], want.omega_cl, 1e-10, 1e-12, "ω^cl (25)")
    assert_close(out.V[3], want.V, 1e-10, 1e-12, "V (32)")
    with pytest.raises(InvalidStateError, match=r"^state 1 is invalid \(non-finite input"):
        batch._batch_compiled(ctrl._lp, ctrl.evaluate, rows, 4, "raise")
    rows[3][1] = (0.0, 0.0, 0.0)
    with pytest.raises(InvalidStateError, match=r"ξ = 1 − nᵀn_cl = 1 ≥ ε = 0.5 \(22\)"):
        batch._batch_compiled(ctrl._lp, ctrl.evaluate, rows, 4, "raise")


def test_the_compiled_wrapper_declines_what_it_does_not_cover(compiled_wrapper: None) -> None:
    """No compiled path for a law the kernel does not cover (``lp`` None), nor without numba."""
    ctrl = build_controller(g=G)
    assert batch._batch_compiled(None, ctrl.evaluate, _rows(2), 2, "raise") is None
    _jit.ENABLED = False  # restored by the fixture's monkeypatch
    assert batch._batch_compiled(ctrl._lp, ctrl.evaluate, _rows(2), 2, "raise") is None
