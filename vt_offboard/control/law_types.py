"""The law's inputs and outputs, declared once, and the checks of an input.

Frame: the paper's inertial frame, **z-up**; SI (units as :mod:`vt_offboard.control.vector_thrust`).
:class:`LawInput` is the state ``x = (p, v, n, ω)`` and the reference ``(g, ġ, g̈)`` of system (1);
:class:`LawOutput` the law (13)–(32) at one state, :class:`LawOutputBatch` over N states.
:func:`checked_values` is the per-state input check of
:meth:`~vt_offboard.control.vector_thrust.VectorThrustController.evaluate` (finite,
``|‖n‖ − 1| ≤ UNIT_TOL``, ``g ≠ 0``), :func:`check_admissible` the admissible-set check (22)
every path ends with. Pure: no I/O, no clock, no global state.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vt_offboard.control.geometry import Scalar, Vec
from vt_offboard.errors import InvalidStateError

#: Tolerance on ``|‖n‖ − 1|`` for a state to be accepted.
UNIT_TOL = 1e-6

Array = NDArray[np.float64]


class LawInput(NamedTuple):
    """The law's inputs at one instant: the state ``x = (p, v, n, ω)`` and the reference
    ``(g, ġ, g̈)`` of system (1), paper frame (z-up), SI.

    ``p`` m and ``v`` m/s (tracking errors ``p_Q − p_d``, ``v_Q − ṗ_d`` in Section V), ``n`` the
    unit thrust axis, ``omega`` rad/s, ``g`` m/s², ``g_dot`` m/s³, ``g_ddot`` m/s⁴. Each field is
    a 3-vector of components: floats for one state, (N,) arrays for N states (the convention of
    :mod:`vt_offboard.control.geometry`). The one declaration of the law's input list: the
    keyword names of ``VectorThrustController.evaluate`` and of ``evaluate_batch``, and the
    flight log's ``p_x`` … ``g_ddot_z`` columns, are these fields.

    :meth:`checked` builds one from anything array-like and validates it (finite, ``|‖n‖ − 1| ≤
    1e-6``, ``g ≠ 0``); ``VectorThrustController.evaluate`` validates the same way.
    A NamedTuple: immutable, slotted, and ``ctrl.evaluate(*x)`` passes it on.
    """

    p: Vec
    v: Vec
    n: Vec
    omega: Vec
    g: Vec
    g_dot: Vec
    g_ddot: Vec

    @classmethod
    def checked(
        cls,
        p: ArrayLike,
        v: ArrayLike,
        n: ArrayLike,
        omega: ArrayLike,
        g: ArrayLike,
        g_dot: ArrayLike,
        g_ddot: ArrayLike,
    ) -> LawInput:
        """One state as float 3-tuples, validated; :class:`InvalidStateError` names the fault."""
        return validated(p, v, n, omega, g, g_dot, g_ddot)


class LawOutput(NamedTuple):
    """The law at one state, paper frame (z-up): floats, vectors as float 3-tuples.

    ``thrust`` is ``T^cl`` (19) in m/s²; ``omega_cl`` is ``ω^cl`` (25) and ``tau`` is ``τ^cl`` (31);
    ``V``/``W`` are ``V_x``/``W_x`` (32); ``xi`` is ``ξ`` (22); ``n_cl`` (14), ``n_star`` (15),
    ``omega_star`` (18), ``omega_n_cl`` (17), ``e_omega`` (28), ``tau_omega_cl`` (30).
    Immutable, and no numpy on the scalar path (a numpy (3,) array costs more to build than a
    term of the law to compute): ``np.asarray(out.tau)`` where an array is wanted; numpy
    operators take the tuples as they are (``out.tau - n * (n @ out.tau)`` with an array ``n``).
    The kernel fills the same fields with (N,) component arrays on the vectorised path.
    """

    thrust: Scalar
    omega_cl: Vec
    tau: Vec
    V: Scalar
    W: Scalar
    xi: Scalar
    n_cl: Vec
    n_star: Vec
    omega_star: Vec
    omega_n_cl: Vec
    e_omega: Vec
    tau_omega_cl: Vec


@dataclass(frozen=True, slots=True)
class LawOutputBatch:
    """The law over N states: the fields of :class:`LawOutput`, shapes (N,) or (N, 3).

    ``valid`` marks the rows computed; rows of an invalid state are NaN (only with
    ``invalid="mask"``; the default raises).
    """

    thrust: Array
    omega_cl: Array
    tau: Array
    V: Array
    W: Array
    xi: Array
    n_cl: Array
    n_star: Array
    omega_star: Array
    omega_n_cl: Array
    e_omega: Array
    tau_omega_cl: Array
    valid: NDArray[np.bool_]


#: The fields of :class:`LawOutput` and of :class:`LawInput`, in order.
FIELDS = LawOutput._fields
INPUTS = LawInput._fields
_N, _G = INPUTS.index("n"), INPUTS.index("g")
#: ``LawOutput`` from a 12-tuple, as ``LawOutput._make`` builds it but without its checks
new_output = functools.partial(tuple.__new__, LawOutput)
new_input = functools.partial(tuple.__new__, LawInput)


def check_admissible(xi: float, N_ok: bool, eps: float) -> None:
    """Raise :class:`InvalidStateError` for a state outside the admissible set: ``‖g + u‖ = 0``
    (``N_ok`` False: no thrust direction, (2)) or ``ξ ≥ ε`` (22)."""
    if not N_ok:
        raise InvalidStateError("‖g + u‖ is zero: g(t) is outside every admissible box (2)")
    if not xi < eps:
        raise InvalidStateError(
            f"state outside the admissible set: ξ = 1 − nᵀn_cl = {xi:.6g} ≥ ε = {eps:.6g} (22)"
        )


def as3(name: str, x: ArrayLike) -> Vec:
    """A (3,) input as three floats, or a clear error."""
    if type(x) is np.ndarray and x.shape == (3,) and x.dtype == np.float64:
        return tuple(x.tolist())
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError, OverflowError) as exc:  # an int beyond any float overflows
        raise InvalidStateError(f"{name} must be a 3-vector of numbers: {exc}") from exc
    if arr.shape != (3,):
        raise InvalidStateError(f"{name} must have shape (3,), got {arr.shape}")
    return tuple(arr.tolist())


def validated(*args: ArrayLike) -> LawInput:
    """The seven inputs of ``VectorThrustController.evaluate`` as float 3-tuples, checked
    (:func:`checked_values` as a :class:`LawInput`; its fast path lets a list or an int
    through, which the kernel takes as they are, but a :class:`LawInput` is floats)."""
    return new_input([tuple(map(float, x)) for x in checked_values(*args)])


def checked_values(*args: ArrayLike) -> list[Any]:
    """The seven inputs as float 3-vectors (lists or tuples), checked: the list of them.

    The per-cycle case first: (3,) float arrays (as lists) or float 3-tuples/lists, read
    without numpy; anything else (or anything wrong) goes through :func:`as3`, which converts
    or names the fault."""
    vals: list[Any]
    first: Any = args[0]
    if type(first) is tuple:  # the bridge's cycle passes float 3-tuples: taken as they are
        vals = list(args)
    else:
        try:  # all arrays (the common case): one tolist each, no type test
            vals = [x.tolist() for x in args]  # type: ignore[union-attr]
        except AttributeError:
            vals = [x.tolist() if type(x) is np.ndarray else x for x in args]
    try:
        # unpacking checks the lengths, and one sum the rest: it is a float only when every
        # component is a number (a nested list or an array component is not), and it catches
        # any NaN or inf (they propagate)
        (
            (p0, p1, p2),
            (v0, v1, v2),
            (n0, n1, n2),
            (w0, w1, w2),
            (g0, g1, g2),
            (d0, d1, d2),
            (e0, e1, e2),
        ) = vals
        total = (
            p0 + p1 + p2 + v0 + v1 + v2 + n0 + n1 + n2 + w0 + w1 + w2
            + g0 + g1 + g2 + d0 + d1 + d2 + e0 + e1 + e2
        )  # fmt: skip
        if type(total) is not float:
            raise TypeError  # ints, numpy scalars or worse: the careful path converts them
    except (TypeError, ValueError, OverflowError):  # OverflowError: an int beyond any float
        vals = [as3(name, x) for name, x in zip(INPUTS, args, strict=True)]
        total = sum(sum(x) for x in vals)
    finite = math.isfinite(total)
    n, g = vals[_N], vals[_G]
    if not finite:  # the slow path only names the culprit
        bad = [n for n, x in zip(INPUTS, vals, strict=True) if not all(map(math.isfinite, x))]
        raise InvalidStateError(f"non-finite input to the law: {', '.join(bad) or 'overflow'}")
    nn = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]) ** 0.5
    if not -UNIT_TOL <= nn - 1.0 <= UNIT_TOL:
        raise InvalidStateError(
            f"n must be a unit vector (|‖n‖ − 1| ≤ {UNIT_TOL:g}), got ‖n‖ = {nn!r}"
        )
    if g[0] * g[0] + g[1] * g[1] + g[2] * g[2] == 0.0:  # also an underflowing ‖g‖
        raise InvalidStateError("g(t) is zero: no reference gravity")
    return vals


def as_n3(name: str, x: ArrayLike) -> Array:
    """An (N, 3) input as a float array (not copied when it is one), or a clear error."""
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidStateError(f"{name} must be an (N, 3) array of numbers: {exc}") from exc
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise InvalidStateError(f"{name} must have shape (N, 3), got {arr.shape}")
    return arr


__all__ = [
    "FIELDS",
    "INPUTS",
    "UNIT_TOL",
    "LawInput",
    "LawOutput",
    "LawOutputBatch",
    "as3",
    "as_n3",
    "check_admissible",
    "checked_values",
    "new_input",
    "new_output",
    "validated",
]
