"""The law over N states: the batch paths of
:meth:`~vt_offboard.control.vector_thrust.VectorThrustController.evaluate_batch`.

Frame: the paper's z-up frame, SI; inputs are (N, 3) arrays, outputs (N,) or (N, 3)
(:class:`~vt_offboard.control.law_types.LawOutputBatch`). No second writing of the law: the
numpy path runs the controller's per-state kernel (``VectorThrustController._kernel``, i.e.
:func:`~vt_offboard.control.law_core.law_terms` for the laws it covers) on (N,) component
arrays block by block; the compiled path (numba, :mod:`vt_offboard.control.batch_compiled`) is
:func:`~vt_offboard.control.kernel_scalar.law_scalar` row by row. Both check each row's input
as :func:`~vt_offboard.control.law_types.checked_values` does, and the admissible set (22).
Pure: no I/O, no clock, no global state.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vt_offboard.control.law_core import LawParams
from vt_offboard.control.law_types import (
    FIELDS,
    INPUTS,
    UNIT_TOL,
    LawInput,
    LawOutput,
    LawOutputBatch,
    as_n3,
    check_admissible,
)
from vt_offboard.errors import InvalidStateError

#: Rows per block in the vectorised evaluation: keeps each temporary inside the CPU cache.
BLOCK = 8192
#: Below this many states ``evaluate_batch`` does not load numba for its compiled path.
COMPILED_MIN_ROWS = 100_000

Array = NDArray[np.float64]
#: The law at one state or at (N,) component arrays (the controller's ``_kernel``).
Kernel = Callable[[LawInput], LawOutput]

_SCALARS = frozenset({"thrust", "V", "W", "xi"})


def _out_slices() -> tuple[tuple[int, int], ...]:
    """Rows ``[r0, r1)`` of each LawOutput field in the batch path's (28, N) output array."""
    rows, r = [], 0
    for name in FIELDS:
        w = 1 if name in _SCALARS else 3
        rows.append((r, r + w))
        r += w
    return tuple(rows)


OUT_SLICES = _out_slices()
OUT_ROWS = OUT_SLICES[-1][1]
#: The row of ``ξ`` (22) in the (28, N) output array.
_XI_ROW = OUT_SLICES[FIELDS.index("xi")][0]
#: The first rows of ``n`` and ``g`` in a block's (21, B) input buffer (3 rows a field).
_N_ROW, _G_ROW = 3 * INPUTS.index("n"), 3 * INPUTS.index("g")


def safe_inputs(g: float) -> tuple[tuple[float, float, float], ...]:
    """A harmless state (hover at the origin) that stands in for masked rows."""
    z = (0.0, 0.0, 0.0)
    return (z, z, (0.0, 0.0, 1.0), z, (0.0, 0.0, g), z, z)


def _batch_output(O: Array, ok: NDArray[np.bool_]) -> LawOutputBatch:
    """The (28, N) output array as its named fields (views, no copy)."""
    out = {
        name: O[r0] if r1 - r0 == 1 else O[r0:r1].T
        for name, (r0, r1) in zip(FIELDS, OUT_SLICES, strict=True)
    }
    return LawOutputBatch(**out, valid=ok)


def law_batch(
    kernel: Kernel,
    lp: LawParams | None,
    g: float,
    eps: float,
    single: Callable[..., LawOutput],
    inputs: tuple[ArrayLike, ...],
    invalid: Literal["raise", "mask"],
) -> LawOutputBatch:
    """The law at N states, ``inputs`` the seven (N, 3) fields of :class:`LawInput` in order.

    ``kernel`` is the controller's per-state kernel, ``lp`` its :class:`LawParams` (None: a
    law the compiled path does not cover), ``g`` its gravity (m/s², for the masked rows'
    stand-in), ``eps`` the ``ε`` of (22), ``single`` its checked ``evaluate`` (to name the
    fault of one state). ``invalid``: as ``evaluate_batch``'s.
    """
    cols = [as_n3(name, x) for name, x in zip(INPUTS, inputs, strict=True)]
    N = {c.shape[0] for c in cols}
    if len(N) != 1:
        raise InvalidStateError(f"batch inputs have different lengths: {sorted(N)}")
    count = N.pop()
    compiled = _batch_compiled(lp, single, cols, count, invalid)
    if compiled is not None:
        return compiled
    # Block by block, start to end: each block's inputs are gathered component-major into
    # one (21, B) buffer that stays in cache (each component a contiguous row for the
    # kernel; strided views cost it ~10 %), and its outputs go straight to their rows of
    # one (28, N) array. Transposing whole (N, 3) inputs first cost as much as the kernel.
    O = np.empty((OUT_ROWS, count))
    ok = np.empty(count, dtype=bool)
    X = np.empty((21, min(BLOCK, count)))
    safe = np.concatenate(safe_inputs(g))[:, None]
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        for lo in range(0, count, BLOCK):
            hi = min(lo + BLOCK, count)
            B = X[:, : hi - lo]
            for i, c in enumerate(cols):
                B[3 * i : 3 * i + 3] = c[lo:hi].T
            good = np.isfinite(B).all(axis=0)
            nx, ny, nz = B[_N_ROW], B[_N_ROW + 1], B[_N_ROW + 2]
            gx, gy, gz = B[_G_ROW], B[_G_ROW + 1], B[_G_ROW + 2]
            good &= np.abs(np.sqrt(nx * nx + ny * ny + nz * nz) - 1.0) <= UNIT_TOL
            good &= gx * gx + gy * gy + gz * gz > 0.0
            if not good.all():
                if invalid == "raise":
                    i = lo + int(np.flatnonzero(~good)[0])
                    raise InvalidStateError(
                        f"state {i} is invalid (non-finite input, |n| ≠ 1 or g = 0)"
                    )
                B[:, ~good] = safe  # a harmless state in the invalid rows (B is a copy)
            res = kernel(LawInput(*((B[k], B[k + 1], B[k + 2]) for k in range(0, 21, 3))))
            for (r0, r1), val in zip(OUT_SLICES, res, strict=True):
                if r1 - r0 == 1:
                    O[r0, lo:hi] = val
                else:
                    O[r0, lo:hi], O[r0 + 1, lo:hi], O[r0 + 2, lo:hi] = val
            xi = O[_XI_ROW, lo:hi]
            inside = xi < eps  # false for NaN
            if invalid == "raise" and not inside.all():
                i = int(np.flatnonzero(~inside)[0])
                check_admissible(float(xi[i]), bool(np.isfinite(xi[i])), eps)
            ok[lo:hi] = good & inside
    if not ok.all():
        O[:, ~ok] = np.nan
    return _batch_output(O, ok)


def _batch_compiled(
    lp: LawParams | None,
    single: Callable[..., LawOutput],
    cols: list[Array],
    count: int,
    invalid: Literal["raise", "mask"],
) -> LawOutputBatch | None:
    """:func:`law_batch` by the compiled kernel; None when numba is absent (or
    ``VT_PURE=1``), the law is one the scalar kernel does not cover, or the batch is small
    and numba not loaded yet (importing it and loading the kernel, ~1 s, costs more than
    numpy takes for :data:`COMPILED_MIN_ROWS` states: a replay of a short log)."""
    if count < COMPILED_MIN_ROWS and "numba" not in sys.modules:
        return None
    from vt_offboard._jit import ENABLED  # noqa: PLC0415 (numba loads on first use)

    if not ENABLED or lp is None:
        return None
    from vt_offboard.control import batch_compiled as bc  # noqa: PLC0415

    O = np.empty((OUT_ROWS, count))
    status = np.empty(count, dtype=np.int8)
    # one array type for the compiled loop (C order, writable: a read-only view, such as a
    # broadcast, is copied), so it is compiled once, not once per kind of input
    c = [np.require(x, dtype=np.float64, requirements=["C", "W"]) for x in cols]
    cp, cv, cn, cw, cg, cgd, cgdd = c
    bc.law_rows(cp, cv, cn, cw, cg, cgd, cgdd, lp, UNIT_TOL, O, status)
    ok = status == bc.ROW_OK
    if invalid == "raise" and not ok.all():
        i = int(np.flatnonzero(~ok)[0])
        if status[i] == bc.ROW_BAD_INPUT:
            raise InvalidStateError(f"state {i} is invalid (non-finite input, |n| ≠ 1 or g = 0)")
        single(*(x[i] for x in c))  # raises with this state's ξ (22)
        raise InvalidStateError(f"state {i} is outside the admissible set (22)")
    return _batch_output(O, ok)


__all__ = ["BLOCK", "COMPILED_MIN_ROWS", "OUT_ROWS", "OUT_SLICES", "law_batch", "safe_inputs"]
