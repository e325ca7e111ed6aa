"""The compiled closed loop: :func:`vt_offboard.campaign.sim.simulate_batch` one run at a time.

The same model, integrator and stop rules as the numpy path of :mod:`vt_offboard.campaign.sim`
(its module docstring is the specification), written once as plain Python over floats in
numba's subset and compiled by :func:`vt_offboard._jit.jit`: system (1) in the tracking error
``x = (p, v, n, ω)`` (z-up, SI) with ``T = T^cl`` (19), ``τ = τ^cl`` (31) or the rate loop on
``ω^cl`` (25) from :func:`vt_offboard.control.kernel_scalar.law_scalar`, the vehicle options,
fixed-step RK4, and each run's stop on convergence, divergence, leaving the admissible set
``ξ < ε`` (22) or settling. Runs are independent, so each is flown to its end on its own: no
masks, no compaction, the law once per stage of one run.

Per-run noise (the counter-based normals of ``sim.normals``) is computed here from the run's
seed and the step: splitmix64 as there, and the inverse normal CDF by two Halley steps on
``erfc`` (:func:`ndtri`, within a few ulp of scipy's ``ndtri``). Gusts rotate each sine's
``(sin, cos)`` by half a step as the numpy path does; their phases and step rotations come in
precomputed by numpy, so both paths start from the same numbers.

Used by ``simulate_batch`` when :data:`vt_offboard._jit.ENABLED` (numba present and
``VT_PURE`` unset); without numba the numpy path runs (this module, uncompiled, is a
per-run Python loop: right, but a thousand times slower).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from vt_offboard._jit import jit, jit_inline
from vt_offboard.control.kernel_scalar import LawParams, law_scalar

#: Columns of the per-run parameter matrix ``P`` (N, P_COLS).
P_INV_MASS, P_TMAX, P_KQ, P_DRAG, P_WIND = 0, 1, 2, 3, 4  # wind: 4..6
P_GUST_STD, P_INV_LAG, P_MAX_RATE, P_INV_INERTIA, P_NOISE = 7, 8, 9, 10, 11  # noise: 11..14
P_COLS = 15
#: Columns of the float outcome matrix (N, O_COLS).
O_T_END, O_T_NEAR, O_MIN_NZ, O_MAX_WW, O_V0, O_MAX_T, O_MAX_XI, O_X = 0, 1, 2, 3, 4, 5, 6, 7
O_COLS = 19  # the final state in 7..18
#: Status codes (as ``sim``'s).
_RUNNING, _CONVERGED, _DIVERGED, _INADMISSIBLE, _TIMEOUT, _SETTLED = 0, 1, 2, 3, 4, 5

_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_GOLD = np.uint64(0x9E3779B97F4A7C15)
_S30, _S27, _S31, _S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)
_SQRT2 = math.sqrt(2.0)
_SQRT2PI = math.sqrt(2.0 * math.pi)
_TWO_M53 = 1.0 / 2.0**53


class LoopSettings(NamedTuple):
    """The :class:`~vt_offboard.campaign.sim.SimSettings` of a batch as the loop reads them
    (squared thresholds precomputed; ``eps`` is the law's ε)."""

    h: float
    steps: int
    sampled: bool
    delay_steps: int
    stop: bool
    near2: float
    conv_v2: float
    conv_w2: float
    conv_xi: float
    div_p2: float
    div_v2: float
    div_w2: float
    settle_k: int
    settle_drop: float
    settle_p2: float
    settle_xi: float
    eps: float


class VehicleFlags(NamedTuple):
    """Which vehicle options are on for the batch (as ``sim._Vehicle``'s flags)."""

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


@jit
def ndtri(u: float) -> float:
    """The standard normal quantile Φ⁻¹(u) for u in (0, 1): Abramowitz–Stegun 26.2.23
    (|error| < 4.5e-4) refined by two Halley steps on ``Φ(x) − q`` with ``Φ`` from ``erfc``
    (the lower tail, ``q = min(u, 1 − u)``, exact in binary)."""
    q = u if u < 0.5 else 1.0 - u
    t = math.sqrt(-2.0 * math.log(q))
    x = -(
        t
        - (2.515517 + t * (0.802853 + t * 0.010328))
        / (1.0 + t * (1.432788 + t * (0.189269 + t * 0.001308)))
    )
    for _ in range(2):
        e = 0.5 * math.erfc(-x / _SQRT2) - q
        d = e * _SQRT2PI * math.exp(0.5 * x * x)
        x = x - d / (1.0 + 0.5 * x * d)
    return x if u < 0.5 else -x


@jit
def normal_at(seed: np.uint64, counter: int, m: int, j: int) -> float:
    """Row ``j`` of ``sim.normals(seed, counter, m)`` for one run (splitmix64, then
    :func:`ndtri` of the uniform in (0, 1))."""
    base = seed * _GOLD + np.uint64(counter * m) * _GOLD
    z = base + np.uint64(j + 1) * _GOLD
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    z = z ^ (z >> _S31)
    return ndtri((float(z >> _S11) + 0.5) * _TWO_M53)


#: A state ``(p, v, n, ω)`` as 12 floats, and the per-run parameters as P_COLS floats: the
#: helpers below take and return tuples of floats only. An array argument costs a reference
#: count update (an atomic) at every call of a function with branches, which measured 5-10x
#: the arithmetic of the vehicle model; tuples are passed in registers.
State = tuple[
    float, float, float, float, float, float, float, float, float, float, float, float
]
Vec3 = tuple[float, float, float]
LawCmd = tuple[float, float, float, float, float, float, float, float, float, bool]


@jit
def _law(x: State, g: Vec3, gd: Vec3, gdd: Vec3, lp: LawParams) -> LawCmd:
    """``(T^cl, τ^cl, ω^cl, V, ξ, ok)`` at the state ``x`` (``n`` normalised as ``sim``'s numpy
    path does) and the reference ``(g, ġ, g̈)``; NaN, ``ok = False`` for a non-finite state
    or ``ξ ≥ ε`` (22)."""
    inv = 1.0 / math.sqrt(x[6] * x[6] + x[7] * x[7] + x[8] * x[8])
    n0, n1, n2 = x[6] * inv, x[7] * inv, x[8] * inv
    tot = x[0] + x[1] + x[2] + x[3] + x[4] + x[5] + n0 + n1 + n2 + x[9] + x[10] + x[11]
    nan = math.nan
    if not math.isfinite(tot):
        return nan, nan, nan, nan, nan, nan, nan, nan, nan, False
    r = law_scalar(
        x[0], x[1], x[2], x[3], x[4], x[5], n0, n1, n2, x[9], x[10], x[11],
        g[0], g[1], g[2], gd[0], gd[1], gd[2], gdd[0], gdd[1], gdd[2], lp,
    )  # fmt: skip
    return (
        r.thrust, r.tau_x, r.tau_y, r.tau_z, r.omega_cl_x, r.omega_cl_y, r.omega_cl_z,
        r.V, r.xi, r.valid,
    )  # fmt: skip


@jit_inline
def _rhs(x: State, c: LawCmd, g: Vec3, vref: Vec3, gust: Vec3, pr: Any, vf: VehicleFlags) -> State:
    """``ẋ`` of the vehicle model at ``x`` for the law's commands ``c`` (:func:`_law`),
    reference ``g`` and ``ṗ_d`` and the gust (``sim._Vehicle.rhs``, one run)."""
    T = c[0]
    n0, n1, n2 = x[6], x[7], x[8]
    inv = 1.0 / math.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
    nu0, nu1, nu2 = n0 * inv, n1 * inv, n2 * inv
    if vf.thrust_on:
        if vf.limited:
            tmax = pr[P_TMAX]
            u = T / tmax
            if u < 0.0:  # np.clip: a NaN stays NaN
                u = 0.0
            elif u > 1.0:
                u = 1.0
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
            mag = math.sqrt(sp0 * sp0 + sp1 * sp1 + sp2 * sp2)
            f = pr[P_MAX_RATE] / (mag if mag > 1e-300 else 1e-300)
            if f > 1.0:
                f = 1.0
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


@jit_inline
def _axpy(x: State, c: float, k: State) -> State:
    """``x + c k`` (an RK4 stage)."""
    return (
        x[0] + c * k[0], x[1] + c * k[1], x[2] + c * k[2], x[3] + c * k[3],
        x[4] + c * k[4], x[5] + c * k[5], x[6] + c * k[6], x[7] + c * k[7],
        x[8] + c * k[8], x[9] + c * k[9], x[10] + c * k[10], x[11] + c * k[11],
    )  # fmt: skip


@jit_inline
def _rk4(x: State, h6: float, k1: State, k2: State, k3: State, k4: State) -> State:
    """``x + h/6 (k1 + 2 k2 + 2 k3 + k4)``, then ``n`` and ``ω`` back on their invariants
    (``n ← n/‖n‖``, ``ω ← Π(n) ω``, as ``sim._normalise``)."""
    return _normalise((
        x[0] + h6 * (((k1[0] + 2.0 * k2[0]) + 2.0 * k3[0]) + k4[0]),
        x[1] + h6 * (((k1[1] + 2.0 * k2[1]) + 2.0 * k3[1]) + k4[1]),
        x[2] + h6 * (((k1[2] + 2.0 * k2[2]) + 2.0 * k3[2]) + k4[2]),
        x[3] + h6 * (((k1[3] + 2.0 * k2[3]) + 2.0 * k3[3]) + k4[3]),
        x[4] + h6 * (((k1[4] + 2.0 * k2[4]) + 2.0 * k3[4]) + k4[4]),
        x[5] + h6 * (((k1[5] + 2.0 * k2[5]) + 2.0 * k3[5]) + k4[5]),
        x[6] + h6 * (((k1[6] + 2.0 * k2[6]) + 2.0 * k3[6]) + k4[6]),
        x[7] + h6 * (((k1[7] + 2.0 * k2[7]) + 2.0 * k3[7]) + k4[7]),
        x[8] + h6 * (((k1[8] + 2.0 * k2[8]) + 2.0 * k3[8]) + k4[8]),
        x[9] + h6 * (((k1[9] + 2.0 * k2[9]) + 2.0 * k3[9]) + k4[9]),
        x[10] + h6 * (((k1[10] + 2.0 * k2[10]) + 2.0 * k3[10]) + k4[10]),
        x[11] + h6 * (((k1[11] + 2.0 * k2[11]) + 2.0 * k3[11]) + k4[11]),
    ))  # fmt: skip


@jit_inline
def _normalise(x: State) -> State:
    """``n ← n/‖n‖`` and ``ω ← Π(n) ω`` (``sim._normalise``, one run)."""
    m = math.sqrt(x[6] * x[6] + x[7] * x[7] + x[8] * x[8])
    n0, n1, n2 = x[6] / m, x[7] / m, x[8] / m
    d = n0 * x[9] + n1 * x[10] + n2 * x[11]
    return (
        x[0], x[1], x[2], x[3], x[4], x[5], n0, n1, n2,
        x[9] - d * n0, x[10] - d * n1, x[11] - d * n2,
    )  # fmt: skip


@jit_inline
def _gust_of(S: NDArray[np.float64], amp: float) -> Vec3:
    """The gust ``amp Σ_j sin θ_aj`` per axis a (in order, as numpy sums the sines' axis)."""
    gx, gy, gz = S[0, 0], S[1, 0], S[2, 0]
    for j in range(1, S.shape[1]):
        gx += S[0, j]
        gy += S[1, j]
        gz += S[2, j]
    return amp * gx, amp * gy, amp * gz


@jit
def fly_runs(
    X0: NDArray[np.float64],
    P: NDArray[np.float64],
    gust: NDArray[np.float64],
    seed: NDArray[np.uint64],
    G: NDArray[np.float64],
    Gd: NDArray[np.float64],
    Gdd: NDArray[np.float64],
    VR: NDArray[np.float64],
    lp: LawParams,
    vf: VehicleFlags,
    st: LoopSettings,
    out: NDArray[np.float64],
    status: NDArray[np.int8],
    rose: NDArray[np.bool_],
) -> None:
    """Fly each run of ``X0`` (N, 12) to its stop; fill ``out`` (N, O_COLS), ``status`` and
    ``rose`` (N,). ``P`` (N, P_COLS) per-run parameters, ``gust`` (N, 4, 3, K) the sines'
    ``sin φ``, ``cos φ``, ``sin(f h/2)``, ``cos(f h/2)`` (one row of zeros without gusts);
    ``G``, ``Gd``, ``Gdd``, ``VR`` (2 steps + 1, 3) the reference ``g, ġ, g̈`` and ``ṗ_d`` at
    every half step."""
    N = X0.shape[0]
    h = st.h
    h2 = 0.5 * h
    h6 = h / 6.0
    nan = math.nan
    D = st.delay_steps + 1
    hist = np.empty((D, 12))
    K = gust.shape[3]
    S = np.empty((3, K))
    C = np.empty((3, K))
    amp_k = math.sqrt(2.0 / K)
    for r in range(N):
        x = (
            X0[r, 0], X0[r, 1], X0[r, 2], X0[r, 3], X0[r, 4], X0[r, 5],
            X0[r, 6], X0[r, 7], X0[r, 8], X0[r, 9], X0[r, 10], X0[r, 11],
        )  # fmt: skip
        pr = (
            P[r, 0], P[r, 1], P[r, 2], P[r, 3], P[r, 4], P[r, 5], P[r, 6], P[r, 7],
            P[r, 8], P[r, 9], P[r, 10], P[r, 11], P[r, 12], P[r, 13], P[r, 14],
        )  # fmt: skip
        amp = pr[P_GUST_STD] * amp_k
        rg = r if vf.gust_on else 0  # without gusts ``gust`` is one row of zeros
        gs = gm = ge = (0.0, 0.0, 0.0)
        if vf.gust_on:
            for a in range(3):
                for j in range(K):
                    S[a, j] = gust[rg, 0, a, j]
                    C[a, j] = gust[rg, 1, a, j]
            gs = _gust_of(S, amp)
        t_near = nan
        min_nz = 2.0
        max_ww = 0.0
        V0 = nan
        max_T = -math.inf
        max_xi = 0.0
        v_prev = math.inf
        v_min = math.inf
        v_ref = math.inf
        pr0 = pr1 = pr2 = 0.0
        code = _RUNNING
        t_end = st.steps * h
        slot = 0  # the history's slot of this step (a ring of D states)
        for k in range(st.steps + 1):
            t = k * h
            pp = x[0] * x[0] + x[1] * x[1] + x[2] * x[2]
            ww = x[9] * x[9] + x[10] * x[10] + x[11] * x[11]
            near = pp <= st.near2
            if near and t_near != t_near:
                t_near = t
            if min_nz == min_nz and (x[8] < min_nz or x[8] != x[8]):  # np.minimum: NaN wins
                min_nz = x[8]
            if max_ww == max_ww and (ww > max_ww or ww != ww):
                max_ww = ww
            i0, i1 = 2 * k, 2 * k + 1
            g1 = (G[i0, 0], G[i0, 1], G[i0, 2])
            if st.stop or k == st.steps:
                vv = x[3] * x[3] + x[4] * x[4] + x[5] * x[5]
                gn = 1.0 / math.sqrt(g1[0] * g1[0] + g1[1] * g1[1] + g1[2] * g1[2])
                xi_star = 1.0 - gn * (x[6] * g1[0] + x[7] * g1[1] + x[8] * g1[2])  # (15)
                finite = True
                for i in range(12):
                    if not math.isfinite(x[i]):
                        finite = False
                bad = (not finite) or pp > st.div_p2 or vv > st.div_v2 or ww > st.div_w2
                conv = (
                    (not bad)
                    and near
                    and vv <= st.conv_v2
                    and ww <= st.conv_w2
                    and xi_star <= st.conv_xi
                )
                if k == st.steps:
                    if conv:
                        code = _CONVERGED
                    elif bad and st.stop:
                        code = _DIVERGED
                    else:
                        code = _TIMEOUT
                    t_end = t
                    break
                if conv or bad:
                    code = _CONVERGED if conv else _DIVERGED
                    t_end = t
                    break
            gd1 = (Gd[i0, 0], Gd[i0, 1], Gd[i0, 2])
            gdd1 = (Gdd[i0, 0], Gdd[i0, 1], Gdd[i0, 2])
            # the law at the step's start: on the true state, or the (delayed, noisy) estimate
            if st.sampled:
                xe = x
                if D > 1:  # the state delay_steps steps ago (the first one before that)
                    for i in range(12):
                        hist[slot, i] = x[i]
                    j = slot + 1 if slot + 1 < D else 0  # the oldest slot
                    if k < D - 1:
                        j = 0
                    xe = (
                        hist[j, 0], hist[j, 1], hist[j, 2], hist[j, 3], hist[j, 4], hist[j, 5],
                        hist[j, 6], hist[j, 7], hist[j, 8], hist[j, 9], hist[j, 10], hist[j, 11],
                    )  # fmt: skip
                    slot = slot + 1 if slot + 1 < D else 0
                if vf.noisy:
                    xe = _estimate(xe, seed[r], k, pr, vf)
                c1 = _law(xe, g1, gd1, gdd1, lp)
            else:
                c1 = _law(x, g1, gd1, gdd1, lp)
            V1, xi1 = c1[7], c1[8]
            if k == 0:
                V0 = V1
                v_ref = V1
                pr0, pr1, pr2 = x[0], x[1], x[2]
            if c1[0] > max_T:  # np.fmax: a NaN (rejected) row keeps its extremum
                max_T = c1[0]
            if xi1 > max_xi:
                max_xi = xi1
            tol = 1e-9 * (V0 if (V0 > 1.0 or V0 != V0) else 1.0)  # np.maximum(1, V0)
            if v_prev + tol < V1:
                rose[r] = True
            v_prev = V1
            if st.settle_k > 0 and V1 < v_min:
                v_min = V1
            if not c1[9]:
                max_xi = nan  # np.maximum with the rejected row's NaN ξ, as the numpy path
                code = _INADMISSIBLE
                t_end = t
                break
            if st.settle_k > 0 and k > 0 and k % st.settle_k == 0:
                dp0, dp1, dp2 = x[0] - pr0, x[1] - pr1, x[2] - pr2
                vv = x[3] * x[3] + x[4] * x[4] + x[5] * x[5]
                settled = (
                    v_min > (1.0 - st.settle_drop) * v_ref
                    and xi1 <= st.settle_xi
                    and dp0 * dp0 + dp1 * dp1 + dp2 * dp2 <= st.settle_p2
                    and vv <= st.conv_v2
                    and ww <= st.conv_w2
                )
                v_ref = v_min
                pr0, pr1, pr2 = x[0], x[1], x[2]
                if settled:
                    code = _SETTLED
                    t_end = t
                    break
            if vf.gust_on:  # the gust at the mid-step and at the step's end: each sine's
                # (sin θ, cos θ) rotated by f h/2, (S, C) ← (S rc + C rs, C rc − S rs)
                for half in range(2):
                    for a in range(3):
                        for j in range(K):
                            sa, ca = S[a, j], C[a, j]
                            rs, rc = gust[rg, 2, a, j], gust[rg, 3, a, j]
                            S[a, j] = sa * rc + ca * rs
                            C[a, j] = ca * rc - sa * rs
                    if half == 0:
                        gm = _gust_of(S, amp)
                    else:
                        ge = _gust_of(S, amp)
            gm_ = (G[i1, 0], G[i1, 1], G[i1, 2])
            ge_ = (G[i1 + 1, 0], G[i1 + 1, 1], G[i1 + 1, 2])
            v1 = (VR[i0, 0], VR[i0, 1], VR[i0, 2])
            vm = (VR[i1, 0], VR[i1, 1], VR[i1, 2])
            ve = (VR[i1 + 1, 0], VR[i1 + 1, 1], VR[i1 + 1, 2])
            k1 = _rhs(x, c1, g1, v1, gs, pr, vf)
            s2 = _axpy(x, h2, k1)
            ok = True
            c = c1
            gdm = (Gd[i1, 0], Gd[i1, 1], Gd[i1, 2])
            gddm = (Gdd[i1, 0], Gdd[i1, 1], Gdd[i1, 2])
            gde = (Gd[i1 + 1, 0], Gd[i1 + 1, 1], Gd[i1 + 1, 2])
            gdde = (Gdd[i1 + 1, 0], Gdd[i1 + 1, 1], Gdd[i1 + 1, 2])
            if not st.sampled:
                c = _law(s2, gm_, gdm, gddm, lp)
                ok = ok and c[9]
            k2 = _rhs(s2, c, gm_, vm, gm, pr, vf)
            s3 = _axpy(x, h2, k2)
            if not st.sampled:
                c = _law(s3, gm_, gdm, gddm, lp)
                ok = ok and c[9]
            k3 = _rhs(s3, c, gm_, vm, gm, pr, vf)
            s4 = _axpy(x, h, k3)
            if not st.sampled:
                c = _law(s4, ge_, gde, gdde, lp)
                ok = ok and c[9]
            k4 = _rhs(s4, c, ge_, ve, ge, pr, vf)
            if not ok:  # a stage left the admissible set: the run stops in its last state
                if max_xi == max_xi and max_xi < st.eps:  # np.maximum(max_xi, ε)
                    max_xi = st.eps
                code = _INADMISSIBLE
                t_end = t
                break
            x = _rk4(x, h6, k1, k2, k3, k4)
            gs = ge
        status[r] = code
        out[r, O_T_END] = t_end
        out[r, O_T_NEAR] = t_near
        out[r, O_MIN_NZ] = min_nz
        out[r, O_MAX_WW] = max_ww
        out[r, O_V0] = V0
        out[r, O_MAX_T] = max_T
        out[r, O_MAX_XI] = max_xi
        for i in range(12):
            out[r, O_X + i] = x[i]


@jit_inline
def _noisy3(
    a: float, b: float, c: float, std: float, seed: np.uint64, k: int, j: int
) -> Vec3:
    """``(a, b, c)`` plus ``std`` times rows ``j..j+2`` of the run's normals at step ``k``."""
    return (
        a + std * normal_at(seed, k, 12, j),
        b + std * normal_at(seed, k, 12, j + 1),
        c + std * normal_at(seed, k, 12, j + 2),
    )


@jit_inline
def _estimate(x: State, seed: np.uint64, k: int, pr: Any, vf: VehicleFlags) -> State:
    """The estimate: ``x`` plus white noise of the run's seed and step ``k`` on the triples
    whose noise is on (``sim._Vehicle.estimate``), then ``n``, ``ω`` normalised."""
    p = (x[0], x[1], x[2])
    v = (x[3], x[4], x[5])
    n = (x[6], x[7], x[8])
    w = (x[9], x[10], x[11])
    if vf.noise_p:
        p = _noisy3(p[0], p[1], p[2], pr[P_NOISE], seed, k, 0)
    if vf.noise_v:
        v = _noisy3(v[0], v[1], v[2], pr[P_NOISE + 1], seed, k, 3)
    if vf.noise_n:
        n = _noisy3(n[0], n[1], n[2], pr[P_NOISE + 2], seed, k, 6)
    if vf.noise_w:
        w = _noisy3(w[0], w[1], w[2], pr[P_NOISE + 3], seed, k, 9)
    return _normalise((p[0], p[1], p[2], v[0], v[1], v[2], n[0], n[1], n[2], w[0], w[1], w[2]))


__all__ = ["LoopSettings", "VehicleFlags", "fly_runs", "ndtri", "normal_at"]
