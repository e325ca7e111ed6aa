"""The compiled closed loop: :func:`vt_offboard.campaign.sim.simulate_batch` one run at a time.

The same model, integrator and stop rules as the numpy path of :mod:`vt_offboard.campaign.sim`
(its module docstring is the specification), written as plain Python over floats in
numba's subset and compiled by :func:`vt_offboard._jit.jit`: system (1) in the tracking error
``x = (p, v, n, ω)`` (z-up, SI) with ``T = T^cl`` (19), ``τ = τ^cl`` (31) or the rate loop on
``ω^cl`` (25) from :func:`vt_offboard.control.kernel_scalar.law_scalar`, the vehicle options
(both the right-hand side :func:`vt_offboard.model.rhs`, the one every closed loop uses),
fixed-step RK4, and each run's stop on convergence, divergence, leaving the admissible set
``ξ < ε`` (22) or settling. Runs are independent, so each is flown to its end on its own: no
masks, no compaction, the law once per stage of one run.

Per-run noise (the counter-based normals of ``sim.normals``) is computed here from the run's
seed and the step: splitmix64 as there, and the inverse normal CDF by Wichura's AS 241
(:func:`ndtri`, within a few ulp of scipy's ``ndtri``). Gusts rotate each sine's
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

from vt_offboard import model
from vt_offboard._jit import jit, jit_inline, jitable_as
from vt_offboard.control.kernel_scalar import LawParams, law_scalar
from vt_offboard.model import (
    P_COLS,
    P_DRAG,
    P_GUST_STD,
    P_INV_INERTIA,
    P_INV_LAG,
    P_INV_MASS,
    P_KQ,
    P_MAX_RATE,
    P_NOISE,
    P_TMAX,
    P_WIND,
    VehicleFlags,
)

#: Columns of the float outcome matrix (N, O_COLS).
O_T_END, O_T_NEAR, O_MIN_NZ, O_MAX_WW, O_V0, O_MAX_T, O_MAX_XI, O_X = 0, 1, 2, 3, 4, 5, 6, 7
O_COLS = 19  # the final state in 7..18
#: Status codes (as ``sim``'s).
_RUNNING, _CONVERGED, _DIVERGED, _INADMISSIBLE, _TIMEOUT, _SETTLED = 0, 1, 2, 3, 4, 5

_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_GOLD = np.uint64(0x9E3779B97F4A7C15)
_S30, _S27, _S31, _S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)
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


@jit_inline
def ndtri(u: float) -> float:
    """The standard normal quantile Φ⁻¹(u) for u in (0, 1): Wichura's AS 241 (PPND16, Appl.
    Statist. 37 (1988) 477), relative error ~1e-16; within a few ulp of scipy's ``ndtri``.
    Rational functions of ``q = u − ½`` in the centre and of ``√(−log min(u, 1 − u))`` in the
    tails (``1 − u`` is exact in binary for u ≥ ½)."""
    q = u - 0.5
    if abs(q) <= 0.425:
        r = 0.180625 - q * q
        num = (((((((2.5090809287301226727e3 * r + 3.3430575583588128105e4) * r
                    + 6.7265770927008700853e4) * r + 4.5921953931549871457e4) * r
                  + 1.3731693765509461125e4) * r + 1.9715909503065514427e3) * r
                + 1.3314166789178437745e2) * r + 3.3871328727963666080e0)  # fmt: skip
        den = (((((((5.2264952788528545610e3 * r + 2.8729085735721942674e4) * r
                    + 3.9307895800092710610e4) * r + 2.1213794301586595867e4) * r
                  + 5.3941960214247511077e3) * r + 6.8718700749205790830e2) * r
                + 4.2313330701600911252e1) * r + 1.0)  # fmt: skip
        return q * num / den
    r = math.sqrt(-math.log(u if q < 0.0 else 1.0 - u))
    if r <= 5.0:
        r -= 1.6
        num = (((((((7.74545014278341407640e-4 * r + 2.27238449892691845833e-2) * r
                    + 2.41780725177450611770e-1) * r + 1.27045825245236838258e0) * r
                  + 3.64784832476320460504e0) * r + 5.76949722146069140550e0) * r
                + 4.63033784615654529590e0) * r + 1.42343711074968357734e0)  # fmt: skip
        den = (((((((1.05075007164441684324e-9 * r + 5.47593808499534494600e-4) * r
                    + 1.51986665636164571966e-2) * r + 1.48103976427480074590e-1) * r
                  + 6.89767334985100004550e-1) * r + 1.67638483018380384940e0) * r
                + 2.05319162663775882187e0) * r + 1.0)  # fmt: skip
    else:
        r -= 5.0
        num = (((((((2.01033439929228813265e-7 * r + 2.71155556874348757815e-5) * r
                    + 1.24266094738807843860e-3) * r + 2.65321895265761230930e-2) * r
                  + 2.96560571828504891230e-1) * r + 1.78482653991729133580e0) * r
                + 5.46378491116411436990e0) * r + 6.65790464350110377720e0)  # fmt: skip
        den = (((((((2.04426310338993978564e-15 * r + 1.42151175831644588870e-7) * r
                    + 1.84631831751005468180e-5) * r + 7.86869131145613259100e-4) * r
                  + 1.48753612908506148525e-2) * r + 1.36929880922735805310e-1) * r
                + 5.99832206555887937690e-1) * r + 1.0)  # fmt: skip
    x = num / den
    return -x if q < 0.0 else x


@jit_inline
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
State = tuple[float, float, float, float, float, float, float, float, float, float, float, float]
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


def _clip01_compiled(u: float) -> float:
    """:func:`vt_offboard.model.clip01` in compiled code (``np.clip``: a NaN stays NaN)."""
    if u < 0.0:
        return 0.0
    if u > 1.0:
        return 1.0
    return u


def _rate_factor_compiled(max_rate: float, mag: float) -> float:
    """:func:`vt_offboard.model.rate_factor` in compiled code (a NaN stays NaN: the run
    stops, the law being NaN)."""
    f = max_rate / (mag if mag > 1e-300 else 1e-300)
    return min(f, 1.0)


jitable_as(model.clip01, _clip01_compiled)
jitable_as(model.rate_factor, _rate_factor_compiled)
#: ``ẋ`` of the vehicle model, one run (:func:`vt_offboard.model.rhs`, compiled).
_rhs = jit(model.rhs)


@jit
def _axpy(x: State, c: float, k: State) -> State:
    """``x + c k`` (an RK4 stage)."""
    return (
        x[0] + c * k[0], x[1] + c * k[1], x[2] + c * k[2], x[3] + c * k[3],
        x[4] + c * k[4], x[5] + c * k[5], x[6] + c * k[6], x[7] + c * k[7],
        x[8] + c * k[8], x[9] + c * k[9], x[10] + c * k[10], x[11] + c * k[11],
    )  # fmt: skip


@jit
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


@jit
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
def _gust_of(S: NDArray[np.float64], q: int, amp: float) -> Vec3:
    """Run ``q``'s gust ``amp Σ_j sin θ_aj`` per axis a (summed in order, as numpy sums the
    sines' axis)."""
    gx, gy, gz = S[q, 0, 0], S[q, 1, 0], S[q, 2, 0]
    for j in range(1, S.shape[2]):
        gx += S[q, 0, j]
        gy += S[q, 1, j]
        gz += S[q, 2, j]
    return amp * gx, amp * gy, amp * gz


@jit_inline
def _row(A: NDArray[np.float64], r: int) -> State:
    """Row ``r`` of an (M, 12) array as a state tuple."""
    return (
        A[r, 0], A[r, 1], A[r, 2], A[r, 3], A[r, 4], A[r, 5],
        A[r, 6], A[r, 7], A[r, 8], A[r, 9], A[r, 10], A[r, 11],
    )  # fmt: skip


@jit_inline
def _put(A: NDArray[np.float64], r: int, x: State) -> None:
    """Row ``r`` of an (M, 12) array ← ``x``."""
    A[r, 0], A[r, 1], A[r, 2], A[r, 3], A[r, 4], A[r, 5] = x[0], x[1], x[2], x[3], x[4], x[5]
    A[r, 6], A[r, 7], A[r, 8], A[r, 9], A[r, 10], A[r, 11] = x[6], x[7], x[8], x[9], x[10], x[11]


@jit_inline
def _cmd(A: NDArray[np.float64], r: int) -> LawCmd:
    """Row ``r`` of the (M, 10) command array as :func:`_law`'s tuple."""
    return (
        A[r, 0], A[r, 1], A[r, 2], A[r, 3], A[r, 4], A[r, 5], A[r, 6], A[r, 7], A[r, 8],
        A[r, 9] != 0.0,
    )  # fmt: skip


@jit_inline
def _put_cmd(A: NDArray[np.float64], r: int, c: LawCmd) -> None:
    """Row ``r`` of the command array ← ``c``."""
    A[r, 0], A[r, 1], A[r, 2], A[r, 3], A[r, 4] = c[0], c[1], c[2], c[3], c[4]
    A[r, 5], A[r, 6], A[r, 7], A[r, 8] = c[5], c[6], c[7], c[8]
    A[r, 9] = 1.0 if c[9] else 0.0


@jit_inline
def _prow(P: NDArray[np.float64], r: int) -> Any:
    """Row ``r`` of the (N, P_COLS) parameter matrix as a tuple (no array view: a view costs
    a reference count update)."""
    return (
        P[r, 0], P[r, 1], P[r, 2], P[r, 3], P[r, 4], P[r, 5], P[r, 6], P[r, 7],
        P[r, 8], P[r, 9], P[r, 10], P[r, 11], P[r, 12], P[r, 13], P[r, 14],
    )  # fmt: skip


@jit_inline
def _g3(A: NDArray[np.float64], q: int, j: int) -> Vec3:
    """``A[q, j, 0:3]`` of the (M, 3, 3) gust array."""
    return A[q, j, 0], A[q, j, 1], A[q, j, 2]


@jit_inline
def _hrow(H: NDArray[np.float64], q: int, j: int) -> State:
    """``H[q, j]`` of the (M, D, 12) history as a state tuple."""
    return (
        H[q, j, 0], H[q, j, 1], H[q, j, 2], H[q, j, 3], H[q, j, 4], H[q, j, 5],
        H[q, j, 6], H[q, j, 7], H[q, j, 8], H[q, j, 9], H[q, j, 10], H[q, j, 11],
    )  # fmt: skip


@jit_inline
def _vec(A: NDArray[np.float64], i: int) -> Vec3:
    """Row ``i`` of an (M, 3) array."""
    return A[i, 0], A[i, 1], A[i, 2]


#: Runs flown together by :func:`fly_runs` (each phase of a step loops over them; their
#: arrays, ~20 × 12 floats a run, stay in the core's cache).
BLOCK = 512

# per-run statistics of :func:`fly_runs` (columns of its ``acc`` array)
_T_NEAR, _MIN_NZ, _MAX_WW, _V0, _MAX_T, _MAX_XI, _V_PREV, _V_MIN, _V_REF = range(9)
_P_REF = 9  # 9..11
_ACC_COLS = 12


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
    every half step.

    The runs are flown :data:`BLOCK` at a time, step by step: each phase of a step (the stop
    checks and the law, then each RK4 stage and the law at it) is a loop over the block's
    runs still flying. One run's step is a chain of dependent operations; runs side by side
    let the processor overlap them (measured ~2.5x against flying each run to its end).
    """
    N = X0.shape[0]
    for b0 in range(0, N, BLOCK):
        _fly_block(X0, P, gust, seed, G, Gd, Gdd, VR, lp, vf, st, out, status, rose,
                   b0, min(N, b0 + BLOCK))  # fmt: skip


@jit
def _fly_block(
    X0: NDArray[np.float64], P: NDArray[np.float64], gust: NDArray[np.float64],
    seed: NDArray[np.uint64], G: NDArray[np.float64], Gd: NDArray[np.float64],
    Gdd: NDArray[np.float64], VR: NDArray[np.float64], lp: LawParams, vf: VehicleFlags,
    st: LoopSettings, out: NDArray[np.float64], status: NDArray[np.int8],
    rose: NDArray[np.bool_], b0: int, b1: int,
) -> None:  # fmt: skip
    """:func:`fly_runs` for runs ``b0 .. b1 − 1``."""
    M = b1 - b0
    h = st.h
    h2 = 0.5 * h
    h6 = h / 6.0
    nan = math.nan
    D = st.delay_steps + 1
    K = gust.shape[3]
    amp_k = math.sqrt(2.0 / K)
    x = np.empty((M, 12))
    xs = np.empty((M, 12))  # a stage's state
    k1 = np.empty((M, 12))
    k2 = np.empty((M, 12))
    k3 = np.empty((M, 12))
    cmd = np.empty((M, 10))
    acc = np.empty((M, _ACC_COLS))
    hist = np.empty((M if D > 1 else 1, D, 12))
    S = np.empty((M if vf.gust_on else 1, 3, K))
    C = np.empty((M if vf.gust_on else 1, 3, K))
    gst = np.zeros((M, 3, 3))  # the gust at the step's start, middle and end
    act = np.empty(M, np.int64)  # the runs still flying (indices into the block)
    nz = np.zeros((M if vf.noisy else 1, 12))  # the step's normals (estimate noise)
    on = (vf.noise_p, vf.noise_v, vf.noise_n, vf.noise_w)
    for q in range(M):
        r = b0 + q
        for i in range(12):
            x[q, i] = X0[r, i]
        acc[q, _T_NEAR] = nan
        acc[q, _MIN_NZ] = 2.0
        acc[q, _MAX_WW] = 0.0
        acc[q, _V0] = nan
        acc[q, _MAX_T] = -math.inf
        acc[q, _MAX_XI] = 0.0
        acc[q, _V_PREV] = math.inf
        acc[q, _V_MIN] = math.inf
        acc[q, _V_REF] = math.inf
        acc[q, _P_REF], acc[q, _P_REF + 1], acc[q, _P_REF + 2] = 0.0, 0.0, 0.0
        act[q] = q
        if vf.gust_on:
            amp = P[r, P_GUST_STD] * amp_k
            for a in range(3):
                for j in range(K):
                    S[q, a, j] = gust[r, 0, a, j]
                    C[q, a, j] = gust[r, 1, a, j]
            gst[q, 0, 0], gst[q, 0, 1], gst[q, 0, 2] = _gust_of(S, q, amp)
    n_act = M
    slot = 0  # the history's slot of this step (a ring of D states)
    for k in range(st.steps + 1):
        if n_act == 0:
            break
        t = k * h
        i0, i1 = 2 * k, 2 * k + 1
        g1, gd1, gdd1 = _vec(G, i0), _vec(Gd, i0), _vec(Gdd, i0)
        last = k == st.steps
        if vf.noisy and not last:  # the step's normals of every run, in a pass of their own
            for qi in range(n_act):
                q = act[qi]
                sd = seed[b0 + q]
                for j in range(4):
                    if on[j]:
                        for i in range(3 * j, 3 * j + 3):
                            nz[q, i] = normal_at(sd, k, 12, i)
        # phase 1: statistics, the stop checks, the law at the step's start
        n_new = 0
        for qi in range(n_act):
            q = act[qi]
            r = b0 + q
            xq = _row(x, q)
            code = _step_start(xq, q, k, t, g1, st, acc)
            if code == _RUNNING and not last:
                if st.sampled:
                    xe = xq
                    if D > 1:  # the state delay_steps steps ago (the first one before that)
                        for i in range(12):
                            hist[q, slot, i] = xq[i]
                        j = slot + 1 if slot + 1 < D else 0  # the oldest slot
                        if k < D - 1:
                            j = 0
                        xe = _hrow(hist, q, j)
                    if vf.noisy:
                        xe = _estimate(xe, _row(nz, q), _prow(P, r), vf)
                    c1 = _law(xe, g1, gd1, gdd1, lp)
                else:
                    c1 = _law(xq, g1, gd1, gdd1, lp)
                _put_cmd(cmd, q, c1)
                code = _after_law(xq, q, k, c1, st, acc, rose, r)
            if code != _RUNNING:
                _finish(out, status, r, code, t, xq, acc, q)
            else:
                act[n_new] = q
                n_new += 1
        n_act = n_new
        if last or n_act == 0:
            break
        slot = slot + 1 if slot + 1 < D else 0
        if vf.gust_on:  # the gust at the mid-step and at the step's end
            for qi in range(n_act):
                q = act[qi]
                amp = P[b0 + q, P_GUST_STD] * amp_k
                _rotate(S, C, gust, q, b0 + q)
                gst[q, 1, 0], gst[q, 1, 1], gst[q, 1, 2] = _gust_of(S, q, amp)
                _rotate(S, C, gust, q, b0 + q)
                gst[q, 2, 0], gst[q, 2, 1], gst[q, 2, 2] = _gust_of(S, q, amp)
        gm, gdm, gddm = _vec(G, i1), _vec(Gd, i1), _vec(Gdd, i1)
        ge, gde, gdde = _vec(G, i1 + 1), _vec(Gd, i1 + 1), _vec(Gdd, i1 + 1)
        v1, vm, ve = _vec(VR, i0), _vec(VR, i1), _vec(VR, i1 + 1)
        if st.sampled:  # the command held over the step: RK4 in one pass
            for qi in range(n_act):
                q = act[qi]
                pr = _prow(P, b0 + q)
                xq = _row(x, q)
                c = _cmd(cmd, q)
                d1 = _rhs(xq, c, g1, v1, _g3(gst, q, 0), pr, vf)
                d2 = _rhs(_axpy(xq, h2, d1), c, gm, vm, _g3(gst, q, 1), pr, vf)
                d3 = _rhs(_axpy(xq, h2, d2), c, gm, vm, _g3(gst, q, 1), pr, vf)
                d4 = _rhs(_axpy(xq, h, d3), c, ge, ve, _g3(gst, q, 2), pr, vf)
                _put(x, q, _rk4(xq, h6, d1, d2, d3, d4))
            for qi in range(n_act):
                q = act[qi]
                gst[q, 0, 0], gst[q, 0, 1], gst[q, 0, 2] = gst[q, 2, 0], gst[q, 2, 1], gst[q, 2, 2]
            continue
        # continuous: the law at every stage, each stage a pass over the runs
        for qi in range(n_act):
            q = act[qi]
            xq = _row(x, q)
            d1 = _rhs(xq, _cmd(cmd, q), g1, v1, _g3(gst, q, 0), _prow(P, b0 + q), vf)
            _put(k1, q, d1)
            _put(xs, q, _axpy(xq, h2, d1))
        for qi in range(n_act):
            q = act[qi]
            sq = _row(xs, q)
            c = _law(sq, gm, gdm, gddm, lp)
            ok = c[9]
            d2 = _rhs(sq, c, gm, vm, _g3(gst, q, 1), _prow(P, b0 + q), vf)
            _put(k2, q, d2)
            _put(xs, q, _axpy(_row(x, q), h2, d2))
            cmd[q, 9] = 1.0 if ok else 0.0
        for qi in range(n_act):
            q = act[qi]
            sq = _row(xs, q)
            c = _law(sq, gm, gdm, gddm, lp)
            ok = c[9] and cmd[q, 9] != 0.0
            d3 = _rhs(sq, c, gm, vm, _g3(gst, q, 1), _prow(P, b0 + q), vf)
            _put(k3, q, d3)
            _put(xs, q, _axpy(_row(x, q), h, d3))
            cmd[q, 9] = 1.0 if ok else 0.0
        n_new = 0
        for qi in range(n_act):
            q = act[qi]
            r = b0 + q
            sq = _row(xs, q)
            c = _law(sq, ge, gde, gdde, lp)
            xq = _row(x, q)
            if not (c[9] and cmd[q, 9] != 0.0):
                # a stage left the admissible set: the run stops in its last state
                mx = acc[q, _MAX_XI]
                if not math.isnan(mx) and mx < st.eps:  # np.maximum(max_xi, ε)
                    acc[q, _MAX_XI] = st.eps
                _finish(out, status, r, _INADMISSIBLE, t, xq, acc, q)
                continue
            d4 = _rhs(sq, c, ge, ve, _g3(gst, q, 2), _prow(P, b0 + q), vf)
            _put(x, q, _rk4(xq, h6, _row(k1, q), _row(k2, q), _row(k3, q), d4))
            gst[q, 0, 0], gst[q, 0, 1], gst[q, 0, 2] = gst[q, 2, 0], gst[q, 2, 1], gst[q, 2, 2]
            act[n_new] = q
            n_new += 1
        n_act = n_new
    for qi in range(n_act):  # a block with no steps (horizon 0) cannot occur; kept whole
        q = act[qi]
        _finish(out, status, b0 + q, _TIMEOUT, st.steps * h, _row(x, q), acc, q)


@jit_inline
def _step_start(
    x: State, q: int, k: int, t: float, g: Vec3, st: LoopSettings, acc: NDArray[np.float64]
) -> int:
    """The statistics at the step's start and the stop checks (convergence, divergence,
    the horizon): the run's new status (``_RUNNING`` to fly on)."""
    pp = x[0] * x[0] + x[1] * x[1] + x[2] * x[2]
    ww = x[9] * x[9] + x[10] * x[10] + x[11] * x[11]
    near = pp <= st.near2
    if near and acc[q, _T_NEAR] != acc[q, _T_NEAR]:
        acc[q, _T_NEAR] = t
    mn = acc[q, _MIN_NZ]
    if not math.isnan(mn) and (x[8] < mn or math.isnan(x[8])):  # np.minimum: NaN wins
        acc[q, _MIN_NZ] = x[8]
    mw = acc[q, _MAX_WW]
    if not math.isnan(mw) and (ww > mw or math.isnan(ww)):
        acc[q, _MAX_WW] = ww
    last = k == st.steps
    if not (st.stop or last):
        return _RUNNING
    vv = x[3] * x[3] + x[4] * x[4] + x[5] * x[5]
    gn = 1.0 / math.sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2])
    xi_star = 1.0 - gn * (x[6] * g[0] + x[7] * g[1] + x[8] * g[2])  # 1 − nᵀn⋆ (15)
    finite = True
    for i in range(12):
        if not math.isfinite(x[i]):
            finite = False
    bad = (not finite) or pp > st.div_p2 or vv > st.div_v2 or ww > st.div_w2
    conv = (not bad) and near and vv <= st.conv_v2 and ww <= st.conv_w2
    conv = conv and xi_star <= st.conv_xi
    if last:
        if conv:
            return _CONVERGED
        if bad and st.stop:
            return _DIVERGED
        return _TIMEOUT
    if conv:
        return _CONVERGED
    if bad:
        return _DIVERGED
    return _RUNNING


@jit_inline
def _after_law(
    x: State, q: int, k: int, c: LawCmd, st: LoopSettings, acc: NDArray[np.float64],
    rose: NDArray[np.bool_], r: int,
) -> int:  # fmt: skip
    """The statistics of the law's output at the step's start, the admissible-set and the
    settled stops: the run's new status."""
    V1, xi1 = c[7], c[8]
    if k == 0:
        acc[q, _V0] = V1
        acc[q, _V_REF] = V1
        acc[q, _P_REF], acc[q, _P_REF + 1], acc[q, _P_REF + 2] = x[0], x[1], x[2]
    # np.fmax: a NaN (rejected) row keeps its extremum (max() would not, with NaN first)
    if c[0] > acc[q, _MAX_T]:  # noqa: PLR1730
        acc[q, _MAX_T] = c[0]
    if xi1 > acc[q, _MAX_XI]:  # noqa: PLR1730
        acc[q, _MAX_XI] = xi1
    V0 = acc[q, _V0]
    tol = 1e-9 * (V0 if (V0 > 1.0 or math.isnan(V0)) else 1.0)  # np.maximum(1, V0)
    if acc[q, _V_PREV] + tol < V1:
        rose[r] = True
    acc[q, _V_PREV] = V1
    if st.settle_k > 0 and acc[q, _V_MIN] > V1:  # np.fmin: a NaN V keeps the minimum
        acc[q, _V_MIN] = V1
    if not c[9]:
        acc[q, _MAX_XI] = math.nan  # np.maximum with the rejected row's NaN ξ (numpy path)
        return _INADMISSIBLE
    if st.settle_k > 0 and k > 0 and k % st.settle_k == 0:
        dp0 = x[0] - acc[q, _P_REF]
        dp1 = x[1] - acc[q, _P_REF + 1]
        dp2 = x[2] - acc[q, _P_REF + 2]
        vv = x[3] * x[3] + x[4] * x[4] + x[5] * x[5]
        ww = x[9] * x[9] + x[10] * x[10] + x[11] * x[11]
        settled = (
            acc[q, _V_MIN] > (1.0 - st.settle_drop) * acc[q, _V_REF]
            and xi1 <= st.settle_xi
            and dp0 * dp0 + dp1 * dp1 + dp2 * dp2 <= st.settle_p2
            and vv <= st.conv_v2
            and ww <= st.conv_w2
        )
        acc[q, _V_REF] = acc[q, _V_MIN]
        acc[q, _P_REF], acc[q, _P_REF + 1], acc[q, _P_REF + 2] = x[0], x[1], x[2]
        if settled:
            return _SETTLED
    return _RUNNING


@jit_inline
def _finish(
    out: NDArray[np.float64], status: NDArray[np.int8], r: int, code: int, t: float, x: State,
    acc: NDArray[np.float64], q: int,
) -> None:  # fmt: skip
    """Write run ``r``'s outcome (its status at ``t``, its state and statistics)."""
    status[r] = code
    out[r, O_T_END] = t
    out[r, O_T_NEAR] = acc[q, _T_NEAR]
    out[r, O_MIN_NZ] = acc[q, _MIN_NZ]
    out[r, O_MAX_WW] = acc[q, _MAX_WW]
    out[r, O_V0] = acc[q, _V0]
    out[r, O_MAX_T] = acc[q, _MAX_T]
    out[r, O_MAX_XI] = acc[q, _MAX_XI]
    for i in range(12):
        out[r, O_X + i] = x[i]


@jit_inline
def _rotate(
    S: NDArray[np.float64], C: NDArray[np.float64], gust: NDArray[np.float64], q: int, r: int
) -> None:
    """Advance run ``q``'s sines by half a step, ``(S, C) ← (S rc + C rs, C rc − S rs)`` with
    ``rs, rc = gust[r, 2], gust[r, 3]`` (``sin``, ``cos`` of ``f h/2``)."""
    for a in range(3):
        for j in range(S.shape[2]):
            sa, ca = S[q, a, j], C[q, a, j]
            rs, rc = gust[r, 2, a, j], gust[r, 3, a, j]
            S[q, a, j] = sa * rc + ca * rs
            C[q, a, j] = ca * rc - sa * rs


@jit
def _estimate(x: State, e: State, pr: Any, vf: VehicleFlags) -> State:
    """The estimate: ``x`` plus the noise ``std · e`` (``e`` the run's normals of the step) on
    the triples whose noise is on (``sim._Vehicle.estimate``), then ``n``, ``ω`` normalised."""
    p0, p1, p2, v0, v1, v2 = x[0], x[1], x[2], x[3], x[4], x[5]
    n0, n1, n2, w0, w1, w2 = x[6], x[7], x[8], x[9], x[10], x[11]
    if vf.noise_p:
        c = pr[P_NOISE]
        p0, p1, p2 = p0 + c * e[0], p1 + c * e[1], p2 + c * e[2]
    if vf.noise_v:
        c = pr[P_NOISE + 1]
        v0, v1, v2 = v0 + c * e[3], v1 + c * e[4], v2 + c * e[5]
    if vf.noise_n:
        c = pr[P_NOISE + 2]
        n0, n1, n2 = n0 + c * e[6], n1 + c * e[7], n2 + c * e[8]
    if vf.noise_w:
        c = pr[P_NOISE + 3]
        w0, w1, w2 = w0 + c * e[9], w1 + c * e[10], w2 + c * e[11]
    return _normalise((p0, p1, p2, v0, v1, v2, n0, n1, n2, w0, w1, w2))


__all__ = [
    "P_COLS",
    "P_DRAG",
    "P_GUST_STD",
    "P_INV_INERTIA",
    "P_INV_LAG",
    "P_INV_MASS",
    "P_KQ",
    "P_MAX_RATE",
    "P_NOISE",
    "P_TMAX",
    "P_WIND",
    "LoopSettings",
    "VehicleFlags",
    "fly_runs",
    "ndtri",
    "normal_at",
]
