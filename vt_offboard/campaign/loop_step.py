"""One run's step in the compiled closed loop: the law, RK4, the stop rules, the outcome row.

The pieces :func:`vt_offboard.campaign.loop.fly_runs` strings together, as plain Python over
floats in numba's subset (compiled by :func:`vt_offboard._jit.jit`): :func:`law_cmd` the law
(:func:`vt_offboard.control.kernel_scalar.law_scalar`, (13)–(32)) as the command tuple
:data:`LawCmd`, :func:`rhs` the one right-hand side :func:`vt_offboard.model.rhs` compiled,
:func:`axpy`/:func:`rk4` the stages of fixed-step RK4 and :func:`normalise` the invariants of
(1), :func:`estimate` the noisy estimate (sampled control), :func:`rotate`/:func:`gust_of` the
gust sines, :func:`step_start`/:func:`after_law` the statistics and stop rules of
:mod:`vt_offboard.campaign.sim`'s specification, :func:`finish` the run's outcome row. Frame
and units: the paper's z-up frame, SI; the state is ``x = (p, v, n, ω)``, indexed by
:mod:`vt_offboard.model`'s ``X_`` names.

Its compiled caller (:mod:`vt_offboard.campaign.loop`) inlines these; the cache of compiled
code follows every file of the package (:mod:`vt_offboard._jit`), so an edit here recompiles it.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from vt_offboard import model
from vt_offboard._jit import jit, jit_inline, jitable_as
from vt_offboard.campaign.runs import (
    CONVERGED,
    DIVERGED,
    INADMISSIBLE,
    RUNNING,
    SETTLED,
    TIMEOUT,
)
from vt_offboard.control.kernel_scalar import LawParams, law_scalar
from vt_offboard.model import P_NOISE, X_DIM, X_N, X_P, X_V, X_W, VehicleFlags

#: Columns of the float outcome matrix (N, O_COLS).
O_T_END, O_T_NEAR, O_MIN_NZ, O_MAX_WW, O_V0, O_MAX_T, O_MAX_XI, O_X = 0, 1, 2, 3, 4, 5, 6, 7
O_COLS = 19  # the final state in 7..18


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


#: A state ``(p, v, n, ω)`` as 12 floats, and the per-run parameters as P_COLS floats: the
#: helpers below take and return tuples of floats only. An array argument costs a reference
#: count update (an atomic) at every call of a function with branches, which measured 5-10x
#: the arithmetic of the vehicle model; tuples are passed in registers.
State = tuple[float, float, float, float, float, float, float, float, float, float, float, float]
Vec3 = tuple[float, float, float]
LawCmd = tuple[float, float, float, float, float, float, float, float, float, bool]
#: Fields of a :data:`LawCmd`: ``T^cl`` (19), ``τ^cl`` (31) (3), ``ω^cl`` (25) (3) — the
#: commands ``c`` of :func:`vt_offboard.model.rhs` — then ``V`` (23), ``ξ`` (22) and ``ok``.
C_T, C_TAU, C_OMEGA_CL, C_V, C_XI, C_OK = 0, 1, 4, 7, 8, 9
C_COLS = 10
#: Rows of a run's gust sines (N, 4, 3, K): ``sin φ``, ``cos φ`` at t = 0 and ``sin``, ``cos``
#: of the half-step rotation ``f h/2``.
G_SIN, G_COS, G_RS, G_RC = 0, 1, 2, 3
#: Columns of the per-run statistics ``acc`` (M, A_COLS) of a block: time to 5 cm, min e3ᵀn,
#: max ‖ω‖², V at the start, max T^cl, max ξ, V at the previous step, min V so far, min V and
#: position (3 columns) at the settle window's start.
A_T_NEAR, A_MIN_NZ, A_MAX_WW, A_V0, A_MAX_T, A_MAX_XI, A_V_PREV, A_V_MIN, A_V_REF = range(9)
A_P_REF = 9  # 9..11
A_COLS = 12


@jit
def law_cmd(x: State, g: Vec3, gd: Vec3, gdd: Vec3, lp: LawParams) -> LawCmd:
    """``(T^cl, τ^cl, ω^cl, V, ξ, ok)`` at the state ``x`` (``n`` normalised as the numpy
    path does) and the reference ``(g, ġ, g̈)``; NaN, ``ok = False`` for a non-finite state
    or ``ξ ≥ ε`` (22)."""
    inv = 1.0 / math.sqrt(x[X_N] * x[X_N] + x[X_N + 1] * x[X_N + 1] + x[X_N + 2] * x[X_N + 2])
    n0, n1, n2 = x[X_N] * inv, x[X_N + 1] * inv, x[X_N + 2] * inv
    p0, p1, p2 = x[X_P], x[X_P + 1], x[X_P + 2]
    v0, v1, v2 = x[X_V], x[X_V + 1], x[X_V + 2]
    w0, w1, w2 = x[X_W], x[X_W + 1], x[X_W + 2]
    tot = p0 + p1 + p2 + v0 + v1 + v2 + n0 + n1 + n2 + w0 + w1 + w2
    nan = math.nan
    if not math.isfinite(tot):
        return nan, nan, nan, nan, nan, nan, nan, nan, nan, False
    r = law_scalar(
        p0, p1, p2, v0, v1, v2, n0, n1, n2, w0, w1, w2,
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
rhs = jit(model.rhs)
#: The thrust that holds a run on the reference (:func:`vt_offboard.model.hover_g`, compiled).
hover_g = jit(model.hover_g)


@jit
def axpy(x: State, c: float, k: State) -> State:
    """``x + c k`` (an RK4 stage)."""
    return (
        x[0] + c * k[0], x[1] + c * k[1], x[2] + c * k[2], x[3] + c * k[3],
        x[4] + c * k[4], x[5] + c * k[5], x[6] + c * k[6], x[7] + c * k[7],
        x[8] + c * k[8], x[9] + c * k[9], x[10] + c * k[10], x[11] + c * k[11],
    )  # fmt: skip


@jit
def rk4(x: State, h6: float, k1: State, k2: State, k3: State, k4: State) -> State:
    """``x + h/6 (k1 + 2 k2 + 2 k3 + k4)``, then ``n`` and ``ω`` back on their invariants
    (``n ← n/‖n‖``, ``ω ← Π(n) ω``, as :func:`vt_offboard.campaign.vehicle.normalise`)."""
    return normalise((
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
def normalise(x: State) -> State:
    """``n ← n/‖n‖`` and ``ω ← Π(n) ω`` (:func:`vt_offboard.campaign.vehicle.normalise`, one
    run)."""
    m = math.sqrt(x[X_N] * x[X_N] + x[X_N + 1] * x[X_N + 1] + x[X_N + 2] * x[X_N + 2])
    n0, n1, n2 = x[X_N] / m, x[X_N + 1] / m, x[X_N + 2] / m
    d = n0 * x[X_W] + n1 * x[X_W + 1] + n2 * x[X_W + 2]
    return (
        x[X_P], x[X_P + 1], x[X_P + 2], x[X_V], x[X_V + 1], x[X_V + 2], n0, n1, n2,
        x[X_W] - d * n0, x[X_W + 1] - d * n1, x[X_W + 2] - d * n2,
    )  # fmt: skip


@jit_inline
def gust_of(S: NDArray[np.float64], q: int, amp: float) -> Vec3:
    """Run ``q``'s gust ``amp Σ_j sin θ_aj`` per axis a (summed in order, as numpy sums the
    sines' axis)."""
    gx, gy, gz = S[q, 0, 0], S[q, 1, 0], S[q, 2, 0]
    for j in range(1, S.shape[2]):
        gx += S[q, 0, j]
        gy += S[q, 1, j]
        gz += S[q, 2, j]
    return amp * gx, amp * gy, amp * gz


@jit_inline
def step_start(
    x: State, q: int, k: int, t: float, g: Vec3, st: LoopSettings, acc: NDArray[np.float64]
) -> int:
    """The statistics at the step's start and the stop checks (convergence, divergence,
    the horizon; ``g`` the run's :func:`hover_g`): the run's new status (``RUNNING`` to fly
    on)."""
    pp = x[X_P] * x[X_P] + x[X_P + 1] * x[X_P + 1] + x[X_P + 2] * x[X_P + 2]
    ww = x[X_W] * x[X_W] + x[X_W + 1] * x[X_W + 1] + x[X_W + 2] * x[X_W + 2]
    near = pp <= st.near2
    if near and acc[q, A_T_NEAR] != acc[q, A_T_NEAR]:
        acc[q, A_T_NEAR] = t
    mn = acc[q, A_MIN_NZ]
    if not math.isnan(mn) and (x[X_N + 2] < mn or math.isnan(x[X_N + 2])):  # np.minimum: NaN wins
        acc[q, A_MIN_NZ] = x[X_N + 2]
    mw = acc[q, A_MAX_WW]
    if not math.isnan(mw) and (ww > mw or math.isnan(ww)):
        acc[q, A_MAX_WW] = ww
    last = k == st.steps
    if not (st.stop or last):
        return RUNNING
    vv = x[X_V] * x[X_V] + x[X_V + 1] * x[X_V + 1] + x[X_V + 2] * x[X_V + 2]
    gn = 1.0 / math.sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2])
    xi_star = 1.0 - gn * (x[X_N] * g[0] + x[X_N + 1] * g[1] + x[X_N + 2] * g[2])  # 1 − nᵀn⋆
    finite = True
    for i in range(X_DIM):
        if not math.isfinite(x[i]):
            finite = False
    bad = (not finite) or pp > st.div_p2 or vv > st.div_v2 or ww > st.div_w2
    conv = (not bad) and near and vv <= st.conv_v2 and ww <= st.conv_w2
    conv = conv and xi_star <= st.conv_xi
    if last:
        if conv:
            return CONVERGED
        if bad and st.stop:
            return DIVERGED
        return TIMEOUT
    if conv:
        return CONVERGED
    if bad:
        return DIVERGED
    return RUNNING


@jit_inline
def after_law(
    x: State, q: int, k: int, c: LawCmd, st: LoopSettings, acc: NDArray[np.float64],
    rose: NDArray[np.bool_], r: int,
) -> int:  # fmt: skip
    """The statistics of the law's output at the step's start, the admissible-set and the
    settled stops: the run's new status."""
    V1, xi1 = c[C_V], c[C_XI]
    if k == 0:
        acc[q, A_V0] = V1
        acc[q, A_V_REF] = V1
        acc[q, A_P_REF], acc[q, A_P_REF + 1], acc[q, A_P_REF + 2] = x[X_P], x[X_P + 1], x[X_P + 2]
    # np.fmax: a NaN (rejected) row keeps its extremum (max() would not, with NaN first)
    if c[C_T] > acc[q, A_MAX_T]:  # noqa: PLR1730
        acc[q, A_MAX_T] = c[C_T]
    if xi1 > acc[q, A_MAX_XI]:  # noqa: PLR1730
        acc[q, A_MAX_XI] = xi1
    V0 = acc[q, A_V0]
    tol = 1e-9 * (V0 if (V0 > 1.0 or math.isnan(V0)) else 1.0)  # np.maximum(1, V0)
    if acc[q, A_V_PREV] + tol < V1:
        rose[r] = True
    acc[q, A_V_PREV] = V1
    if st.settle_k > 0 and acc[q, A_V_MIN] > V1:  # np.fmin: a NaN V keeps the minimum
        acc[q, A_V_MIN] = V1
    if not c[C_OK]:
        acc[q, A_MAX_XI] = math.nan  # np.maximum with the rejected row's NaN ξ (numpy path)
        return INADMISSIBLE
    if st.settle_k > 0 and k > 0 and k % st.settle_k == 0:
        dp0 = x[X_P] - acc[q, A_P_REF]
        dp1 = x[X_P + 1] - acc[q, A_P_REF + 1]
        dp2 = x[X_P + 2] - acc[q, A_P_REF + 2]
        vv = x[X_V] * x[X_V] + x[X_V + 1] * x[X_V + 1] + x[X_V + 2] * x[X_V + 2]
        ww = x[X_W] * x[X_W] + x[X_W + 1] * x[X_W + 1] + x[X_W + 2] * x[X_W + 2]
        settled = (
            acc[q, A_V_MIN] > (1.0 - st.settle_drop) * acc[q, A_V_REF]
            and xi1 <= st.settle_xi
            and dp0 * dp0 + dp1 * dp1 + dp2 * dp2 <= st.settle_p2
            and vv <= st.conv_v2
            and ww <= st.conv_w2
        )
        acc[q, A_V_REF] = acc[q, A_V_MIN]
        acc[q, A_P_REF], acc[q, A_P_REF + 1], acc[q, A_P_REF + 2] = x[X_P], x[X_P + 1], x[X_P + 2]
        if settled:
            return SETTLED
    return RUNNING


@jit_inline
def finish(
    out: NDArray[np.float64], status: NDArray[np.int8], r: int, code: int, t: float, x: State,
    acc: NDArray[np.float64], q: int,
) -> None:  # fmt: skip
    """Write run ``r``'s outcome (its status at ``t``, its state and statistics)."""
    status[r] = code
    out[r, O_T_END] = t
    out[r, O_T_NEAR] = acc[q, A_T_NEAR]
    out[r, O_MIN_NZ] = acc[q, A_MIN_NZ]
    out[r, O_MAX_WW] = acc[q, A_MAX_WW]
    out[r, O_V0] = acc[q, A_V0]
    out[r, O_MAX_T] = acc[q, A_MAX_T]
    out[r, O_MAX_XI] = acc[q, A_MAX_XI]
    for i in range(X_DIM):
        out[r, O_X + i] = x[i]


@jit_inline
def rotate(
    S: NDArray[np.float64], C: NDArray[np.float64], gust: NDArray[np.float64], q: int, r: int
) -> None:
    """Advance run ``q``'s sines by half a step, ``(S, C) ← (S rc + C rs, C rc − S rs)`` with
    ``rs, rc = gust[r, G_RS], gust[r, G_RC]`` (``sin``, ``cos`` of ``f h/2``)."""
    for a in range(3):
        for j in range(S.shape[2]):
            sa, ca = S[q, a, j], C[q, a, j]
            rs, rc = gust[r, G_RS, a, j], gust[r, G_RC, a, j]
            S[q, a, j] = sa * rc + ca * rs
            C[q, a, j] = ca * rc - sa * rs


@jit
def estimate(x: State, e: State, pr: Any, vf: VehicleFlags) -> State:
    """The estimate: ``x`` plus the noise ``std · e`` (``e`` the run's normals of the step) on
    the triples whose noise is on (:meth:`vt_offboard.campaign.vehicle.Vehicle.estimate`), then
    ``n``, ``ω`` normalised."""
    p0, p1, p2, v0, v1, v2 = x[X_P], x[X_P + 1], x[X_P + 2], x[X_V], x[X_V + 1], x[X_V + 2]
    n0, n1, n2, w0, w1, w2 = x[X_N], x[X_N + 1], x[X_N + 2], x[X_W], x[X_W + 1], x[X_W + 2]
    if vf.noise_p:
        c = pr[P_NOISE]
        p0, p1, p2 = p0 + c * e[X_P], p1 + c * e[X_P + 1], p2 + c * e[X_P + 2]
    if vf.noise_v:
        c = pr[P_NOISE + 1]
        v0, v1, v2 = v0 + c * e[X_V], v1 + c * e[X_V + 1], v2 + c * e[X_V + 2]
    if vf.noise_n:
        c = pr[P_NOISE + 2]
        n0, n1, n2 = n0 + c * e[X_N], n1 + c * e[X_N + 1], n2 + c * e[X_N + 2]
    if vf.noise_w:
        c = pr[P_NOISE + 3]
        w0, w1, w2 = w0 + c * e[X_W], w1 + c * e[X_W + 1], w2 + c * e[X_W + 2]
    return normalise((p0, p1, p2, v0, v1, v2, n0, n1, n2, w0, w1, w2))


__all__ = [
    "A_COLS",
    "C_COLS",
    "C_OK",
    "O_COLS",
    "LawCmd",
    "LoopSettings",
    "State",
    "Vec3",
    "after_law",
    "axpy",
    "estimate",
    "finish",
    "gust_of",
    "law_cmd",
    "normalise",
    "rhs",
    "rk4",
    "rotate",
    "step_start",
]
