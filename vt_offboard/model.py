"""System (1) with the campaign's vehicle options: the closed loop's right-hand side, once.

Frame: the paper's z-up inertial frame, SI. The state is the tracking error
``x = (p, v, n, ω)`` of :mod:`vt_offboard.simulate` (12 components). :func:`rhs` gives ``ẋ`` for
the law's commands; with every :class:`VehicleFlags` off it is the paper's model (1):
``ṗ = v``, ``v̇ = T n − g``, ``ṅ = S(ω) n``, ``ω̇ = Π(n) τ``. The options (each a deviation
from the paper's model, off by default) are specified in :mod:`vt_offboard.campaign.sim`'s
docstring.

Its components may be floats (one run: :func:`vt_offboard.simulate.simulate`, and the
campaign's per-run loop :mod:`vt_offboard.campaign.loop`, which compiles it with numba) or
(M,) numpy arrays (the campaign's numpy path, M runs at once): written once for all three.
This module imports no numba (the loop registers it).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

#: The state ``x = (p, v, n, ω)``: the first component of each triple (``x[X_N + 2]`` is
#: ``n_z``), each triple's slice, and the state's length.
X_P, X_V, X_N, X_W = 0, 3, 6, 9
S_P, S_V, S_N, S_W = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12)
X_DIM = 12
#: Columns of the per-run parameter row ``pr`` (and of the campaign's (N, P_COLS) matrix).
P_INV_MASS, P_TMAX, P_KQ, P_DRAG, P_WIND = 0, 1, 2, 3, 4  # wind: 4..6
P_GUST_STD, P_INV_LAG, P_MAX_RATE, P_INV_INERTIA, P_NOISE = 7, 8, 9, 10, 11  # noise: 11..14
P_COLS = 15


class VehicleFlags(NamedTuple):
    """Which vehicle options are on for a batch (all False: the paper's model (1))."""

    thrust_on: bool
    limited: bool
    drag_on: bool
    wind_on: bool
    gust_on: bool
    rate_mode: bool
    rate_limited: bool
    inertia_on: bool
    noisy: bool
    noise_p: bool
    noise_v: bool
    noise_n: bool
    noise_w: bool


#: The paper's model (1): every option off.
NOMINAL = VehicleFlags(*(False,) * 13)


def clip01(u: Any) -> Any:
    """``u`` clipped to [0, 1] (a NaN stays NaN), float or array (numpy's ``clip``)."""
    return np.clip(u, 0.0, 1.0)


def rate_factor(max_rate: Any, mag: Any) -> Any:
    """``min(1, max_rate / max(mag, 1e-300))``: the factor that limits ``‖ω^cl‖`` to
    ``max_rate`` (a NaN stays NaN), float or array."""
    return np.minimum(1.0, max_rate / np.maximum(mag, 1e-300))


def rhs(x: Any, c: Any, g: Any, vref: Any, gust: Any, pr: Sequence[Any], vf: VehicleFlags) -> Any:
    """``ẋ`` (12 components) at the state ``x`` for the law's commands ``c`` — ``T^cl`` (19),
    ``τ^cl`` (31) and ``ω^cl`` (25) as ``c[0]``, ``c[1:4]``, ``c[4:7]`` — at the reference
    ``g`` (m/s²) and ``ṗ_d`` ``vref`` (m/s), with the gust (m/s) and the run's parameters
    ``pr`` (indexed by the ``P_`` columns; read only for the options on)."""
    T = c[0]
    n0, n1, n2 = x[6], x[7], x[8]
    inv = 1.0 / (n0 * n0 + n1 * n1 + n2 * n2) ** 0.5
    nu0, nu1, nu2 = n0 * inv, n1 * inv, n2 * inv
    if vf.thrust_on:
        if vf.limited:
            tmax = pr[P_TMAX]
            u = clip01(T / tmax)
            kq = pr[P_KQ]
            T = tmax * ((1.0 - kq) * u + kq * u * u)
        T = T * pr[P_INV_MASS]
    a0 = T * nu0 - g[0]  # v̇ = T n − g   (1)
    a1 = T * nu1 - g[1]
    a2 = T * nu2 - g[2]
    if vf.drag_on:
        va0, va1, va2 = x[3] + vref[0], x[4] + vref[1], x[5] + vref[2]
        if vf.wind_on:
            va0, va1, va2 = va0 - pr[P_WIND], va1 - pr[P_WIND + 1], va2 - pr[P_WIND + 2]
            if vf.gust_on:
                va0, va1, va2 = va0 - gust[0], va1 - gust[1], va2 - gust[2]
        dc = pr[P_DRAG]
        a0, a1, a2 = a0 - dc * va0, a1 - dc * va1, a2 - dc * va2
    w0, w1, w2 = x[9], x[10], x[11]
    if vf.rate_mode:
        sp0, sp1, sp2 = c[4], c[5], c[6]
        if vf.rate_limited:
            f = rate_factor(pr[P_MAX_RATE], (sp0 * sp0 + sp1 * sp1 + sp2 * sp2) ** 0.5)
            sp0, sp1, sp2 = sp0 * f, sp1 * f, sp2 * f
        il = pr[P_INV_LAG]
        b0, b1, b2 = (sp0 - w0) * il, (sp1 - w1) * il, (sp2 - w2) * il
    elif vf.inertia_on:
        ii = pr[P_INV_INERTIA]
        b0, b1, b2 = c[1] * ii, c[2] * ii, c[3] * ii
    else:
        b0, b1, b2 = c[1], c[2], c[3]
    da = b0 * nu0 + b1 * nu1 + b2 * nu2
    return (
        x[3], x[4], x[5], a0, a1, a2,
        w1 * n2 - w2 * n1, w2 * n0 - w0 * n2, w0 * n1 - w1 * n0,  # ṅ = S(ω) n   (1)
        b0 - da * nu0, b1 - da * nu1, b2 - da * nu2,  # ω̇ = Π(n) τ   (1)
    )  # fmt: skip


def hover_g(g: Any, vref: Any, pr: Sequence[Any], vf: VehicleFlags) -> Any:
    """The thrust (m/s², 3 components) that holds the vehicle on the reference, zero error:
    ``T n = g + k_d (ṗ_d − w̄)`` by (1) with the drag on the mean wind ``w̄`` (gusts average
    out); ``g`` itself on the paper's model. Its direction is the attitude a converged run
    has: ``n⋆`` (15) of the paper's ``g`` when there is no drag (deviation from the paper:
    with drag in a wind the vehicle must lean into it, and a run that hovers on the point
    tilted so is converged)."""
    if not vf.drag_on:
        return g
    d = pr[P_DRAG]
    a0, a1, a2 = vref[0], vref[1], vref[2]
    if vf.wind_on:
        a0, a1, a2 = a0 - pr[P_WIND], a1 - pr[P_WIND + 1], a2 - pr[P_WIND + 2]
    return (g[0] + d * a0, g[1] + d * a1, g[2] + d * a2)


__all__ = ["NOMINAL", "P_COLS", "VehicleFlags", "clip01", "hover_g", "rate_factor", "rhs"]
