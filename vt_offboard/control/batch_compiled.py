"""The law over N states, compiled: the fast path of
:meth:`~vt_offboard.control.vector_thrust.VectorThrustController.evaluate_batch`.

With numba installed (the extra ``fast``; :mod:`vt_offboard._jit`), :func:`law_rows` runs
:func:`~vt_offboard.control.kernel_scalar.law_scalar` row by row in compiled code, with the
input checks of the numpy path (finite, ``|‖n‖ − 1| ≤ UNIT_TOL``, ``g ≠ 0``) on the same row.
Without numba (or with ``VT_PURE=1``) ``evaluate_batch`` keeps its numpy path, which runs the
same plain function on (N,) arrays; both paths are checked against the single-state
``evaluate`` and an independent reference (``tests/numerics/test_law.py``, its
``batch_path`` fixture).

Frame and units as the law's: the paper's z-up frame, SI; inputs are (N, 3) arrays.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from vt_offboard._jit import ENABLED, jit
from vt_offboard.control.kernel_scalar import LawParams, law_scalar

#: Whether :func:`law_rows` is compiled (else ``evaluate_batch`` takes its numpy path).
COMPILED = ENABLED

Array = NDArray[np.float64]

#: ``input_ok`` codes of :func:`law_rows`
ROW_OK, ROW_BAD_INPUT, ROW_OUTSIDE = 0, 1, 2


@jit
def _row_finite(a: Array, i: int) -> bool:
    """Row ``i`` of an (N, 3) array is finite."""
    return math.isfinite(a[i, 0]) and math.isfinite(a[i, 1]) and math.isfinite(a[i, 2])


@jit
def law_rows(
    p: Array,
    v: Array,
    n: Array,
    w: Array,
    g: Array,
    gd: Array,
    gdd: Array,
    lp: LawParams,
    unit_tol: float,
    out: Array,
    status: NDArray[np.int8],
) -> None:
    """The law at rows ``i`` of seven (N, 3) inputs into ``out[:, i]`` (28 rows, in
    :class:`~vt_offboard.control.vector_thrust.LawOutput`'s order, vectors as 3 rows).

    ``status[i]``: :data:`ROW_OK`, :data:`ROW_BAD_INPUT` (non-finite, ``n`` not unit or
    ``g = 0``: no evaluation) or :data:`ROW_OUTSIDE` (``ξ ≥ ε`` (22)); both leave NaN rows.
    """
    nan = math.nan
    for i in range(p.shape[0]):
        n0, n1, n2 = n[i, 0], n[i, 1], n[i, 2]
        g0, g1, g2 = g[i, 0], g[i, 1], g[i, 2]
        total = (
            p[i, 0] + p[i, 1] + p[i, 2] + v[i, 0] + v[i, 1] + v[i, 2] + n0 + n1 + n2
            + w[i, 0] + w[i, 1] + w[i, 2] + g0 + g1 + g2 + gd[i, 0] + gd[i, 1] + gd[i, 2]
            + gdd[i, 0] + gdd[i, 1] + gdd[i, 2]
        )  # fmt: skip
        # a NaN or inf anywhere makes the sum non-finite, as the numpy path's isfinite
        # (an overflow of finite inputs too, which that path accepts: both are refused here,
        # checked one by one below so that only a real non-finite input is)
        bad = not math.isfinite(total)
        if bad:
            bad = not (
                _row_finite(p, i) and _row_finite(v, i) and _row_finite(n, i)
                and _row_finite(w, i) and _row_finite(g, i) and _row_finite(gd, i)
                and _row_finite(gdd, i)
            )  # fmt: skip
        if not bad:
            bad = not abs(math.sqrt(n0 * n0 + n1 * n1 + n2 * n2) - 1.0) <= unit_tol
        if not bad:
            bad = not g0 * g0 + g1 * g1 + g2 * g2 > 0.0
        if bad:
            status[i] = ROW_BAD_INPUT
            for k in range(28):
                out[k, i] = nan
            continue
        r = law_scalar(
            p[i, 0], p[i, 1], p[i, 2], v[i, 0], v[i, 1], v[i, 2], n0, n1, n2,
            w[i, 0], w[i, 1], w[i, 2], g0, g1, g2, gd[i, 0], gd[i, 1], gd[i, 2],
            gdd[i, 0], gdd[i, 1], gdd[i, 2], lp,
        )  # fmt: skip
        status[i] = ROW_OK if r.valid else ROW_OUTSIDE
        out[0, i] = r.thrust
        out[1, i] = r.omega_cl_x
        out[2, i] = r.omega_cl_y
        out[3, i] = r.omega_cl_z
        out[4, i] = r.tau_x
        out[5, i] = r.tau_y
        out[6, i] = r.tau_z
        out[7, i] = r.V
        out[8, i] = r.W
        out[9, i] = r.xi
        out[10, i] = r.n_cl_x
        out[11, i] = r.n_cl_y
        out[12, i] = r.n_cl_z
        out[13, i] = r.n_star_x
        out[14, i] = r.n_star_y
        out[15, i] = r.n_star_z
        out[16, i] = r.omega_star_x
        out[17, i] = r.omega_star_y
        out[18, i] = r.omega_star_z
        out[19, i] = r.omega_n_cl_x
        out[20, i] = r.omega_n_cl_y
        out[21, i] = r.omega_n_cl_z
        out[22, i] = r.e_omega_x
        out[23, i] = r.e_omega_y
        out[24, i] = r.e_omega_z
        out[25, i] = r.tau_omega_cl_x
        out[26, i] = r.tau_omega_cl_y
        out[27, i] = r.tau_omega_cl_z
