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

Per-run noise (the counter-based normals of :func:`vt_offboard.campaign.noise.normals`) is
computed in the loop from the run's seed and the step
(:func:`~vt_offboard.campaign.noise.normal_at`).
Gusts rotate each sine's ``(sin, cos)`` by half a step as the numpy path does; their phases and
step rotations come in precomputed by numpy, so both paths start from the same numbers.

Used by ``simulate_batch`` when :data:`vt_offboard._jit.ENABLED` (numba present and
``VT_PURE`` unset); without numba the numpy path runs (this module, uncompiled, is a
per-run Python loop: right, but a thousand times slower).

This module is the machinery (the blocks of runs, the arrays, the order of the phases of a
step); one run's step is :mod:`vt_offboard.campaign.loop_step`. numba's on-disk cache of
:func:`fly_runs` is keyed on this file alone: after editing ``loop_step.py``,
``noise.py``, ``model.py`` or the law, touch this file (or delete its cache files).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vt_offboard._jit import jit, jit_inline
from vt_offboard.campaign.loop_step import (
    A_COLS,
    A_MAX_T,
    A_MAX_WW,
    A_MAX_XI,
    A_MIN_NZ,
    A_P_REF,
    A_T_NEAR,
    A_V0,
    A_V_MIN,
    A_V_PREV,
    A_V_REF,
    C_COLS,
    C_OK,
    G_COS,
    G_SIN,
    O_COLS,
    O_MAX_T,
    O_MAX_WW,
    O_MAX_XI,
    O_MIN_NZ,
    O_T_END,
    O_T_NEAR,
    O_V0,
    O_X,
    LawCmd,
    LoopSettings,
    State,
    Vec3,
    after_law,
    axpy,
    estimate,
    finish,
    gust_of,
    hover_g,
    law_cmd,
    rhs,
    rk4,
    rotate,
    step_start,
)
from vt_offboard.campaign.noise import ndtri, normal_at
from vt_offboard.campaign.runs import INADMISSIBLE, RUNNING, TIMEOUT
from vt_offboard.control.kernel_scalar import LawParams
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
    X_DIM,
    VehicleFlags,
)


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
    """Row ``r`` of the (M, 10) command array as :func:`law_cmd`'s tuple."""
    return (
        A[r, 0], A[r, 1], A[r, 2], A[r, 3], A[r, 4], A[r, 5], A[r, 6], A[r, 7], A[r, 8],
        A[r, C_OK] != 0.0,
    )  # fmt: skip


@jit_inline
def _put_cmd(A: NDArray[np.float64], r: int, c: LawCmd) -> None:
    """Row ``r`` of the command array ← ``c``."""
    A[r, 0], A[r, 1], A[r, 2], A[r, 3], A[r, 4] = c[0], c[1], c[2], c[3], c[4]
    A[r, 5], A[r, 6], A[r, 7], A[r, 8] = c[5], c[6], c[7], c[8]
    A[r, C_OK] = 1.0 if c[C_OK] else 0.0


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


#: Rows of a block's gusts (M, 3, 3): the gust at the step's start, middle and end.
GS_START, GS_MID, GS_END = 0, 1, 2
#: Runs flown together by :func:`fly_runs` (each phase of a step loops over them; their
#: arrays, ~20 × 12 floats a run, stay in the core's cache).
BLOCK = 512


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
    x = np.empty((M, X_DIM))
    xs = np.empty((M, X_DIM))  # a stage's state
    k1 = np.empty((M, X_DIM))
    k2 = np.empty((M, X_DIM))
    k3 = np.empty((M, X_DIM))
    cmd = np.empty((M, C_COLS))
    acc = np.empty((M, A_COLS))
    hist = np.empty((M if D > 1 else 1, D, X_DIM))
    S = np.empty((M if vf.gust_on else 1, 3, K))
    C = np.empty((M if vf.gust_on else 1, 3, K))
    gst = np.zeros((M, 3, 3))  # the gust at the step's start, middle and end
    act = np.empty(M, np.int64)  # the runs still flying (indices into the block)
    nz = np.zeros((M if vf.noisy else 1, X_DIM))  # the step's normals (estimate noise)
    on = (vf.noise_p, vf.noise_v, vf.noise_n, vf.noise_w)
    for q in range(M):
        r = b0 + q
        for i in range(X_DIM):
            x[q, i] = X0[r, i]
        acc[q, A_T_NEAR] = nan
        acc[q, A_MIN_NZ] = 2.0
        acc[q, A_MAX_WW] = 0.0
        acc[q, A_V0] = nan
        acc[q, A_MAX_T] = -math.inf
        acc[q, A_MAX_XI] = 0.0
        acc[q, A_V_PREV] = math.inf
        acc[q, A_V_MIN] = math.inf
        acc[q, A_V_REF] = math.inf
        acc[q, A_P_REF], acc[q, A_P_REF + 1], acc[q, A_P_REF + 2] = 0.0, 0.0, 0.0
        act[q] = q
        if vf.gust_on:
            amp = P[r, P_GUST_STD] * amp_k
            for a in range(3):
                for j in range(K):
                    S[q, a, j] = gust[r, G_SIN, a, j]
                    C[q, a, j] = gust[r, G_COS, a, j]
            gst[q, GS_START, 0], gst[q, GS_START, 1], gst[q, GS_START, 2] = gust_of(S, q, amp)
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
                            nz[q, i] = normal_at(sd, k, X_DIM, i)
        # phase 1: statistics, the stop checks, the law at the step's start
        n_new = 0
        for qi in range(n_act):
            q = act[qi]
            r = b0 + q
            xq = _row(x, q)
            gh = hover_g(g1, _vec(VR, i0), _prow(P, r), vf) if vf.drag_on else g1
            code = step_start(xq, q, k, t, gh, st, acc)
            if code == RUNNING and not last:
                if st.sampled:
                    xe = xq
                    if D > 1:  # the state delay_steps steps ago (the first one before that)
                        for i in range(X_DIM):
                            hist[q, slot, i] = xq[i]
                        j = slot + 1 if slot + 1 < D else 0  # the oldest slot
                        if k < D - 1:
                            j = 0
                        xe = _hrow(hist, q, j)
                    if vf.noisy:
                        xe = estimate(xe, _row(nz, q), _prow(P, r), vf)
                    c1 = law_cmd(xe, g1, gd1, gdd1, lp)
                else:
                    c1 = law_cmd(xq, g1, gd1, gdd1, lp)
                _put_cmd(cmd, q, c1)
                code = after_law(xq, q, k, c1, st, acc, rose, r)
            if code != RUNNING:
                finish(out, status, r, code, t, xq, acc, q)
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
                rotate(S, C, gust, q, b0 + q)
                gst[q, GS_MID, 0], gst[q, GS_MID, 1], gst[q, GS_MID, 2] = gust_of(S, q, amp)
                rotate(S, C, gust, q, b0 + q)
                gst[q, GS_END, 0], gst[q, GS_END, 1], gst[q, GS_END, 2] = gust_of(S, q, amp)
        gm, gdm, gddm = _vec(G, i1), _vec(Gd, i1), _vec(Gdd, i1)
        ge, gde, gdde = _vec(G, i1 + 1), _vec(Gd, i1 + 1), _vec(Gdd, i1 + 1)
        v1, vm, ve = _vec(VR, i0), _vec(VR, i1), _vec(VR, i1 + 1)
        if st.sampled:  # the command held over the step: RK4 in one pass
            for qi in range(n_act):
                q = act[qi]
                pr = _prow(P, b0 + q)
                xq = _row(x, q)
                c = _cmd(cmd, q)
                d1 = rhs(xq, c, g1, v1, _g3(gst, q, GS_START), pr, vf)
                d2 = rhs(axpy(xq, h2, d1), c, gm, vm, _g3(gst, q, GS_MID), pr, vf)
                d3 = rhs(axpy(xq, h2, d2), c, gm, vm, _g3(gst, q, GS_MID), pr, vf)
                d4 = rhs(axpy(xq, h, d3), c, ge, ve, _g3(gst, q, GS_END), pr, vf)
                _put(x, q, rk4(xq, h6, d1, d2, d3, d4))
            for qi in range(n_act):
                q = act[qi]
                gst[q, GS_START, 0], gst[q, GS_START, 1], gst[q, GS_START, 2] = (
                    gst[q, GS_END, 0],
                    gst[q, GS_END, 1],
                    gst[q, GS_END, 2],
                )
            continue
        # continuous: the law at every stage, each stage a pass over the runs
        for qi in range(n_act):
            q = act[qi]
            xq = _row(x, q)
            d1 = rhs(xq, _cmd(cmd, q), g1, v1, _g3(gst, q, GS_START), _prow(P, b0 + q), vf)
            _put(k1, q, d1)
            _put(xs, q, axpy(xq, h2, d1))
        for qi in range(n_act):
            q = act[qi]
            sq = _row(xs, q)
            c = law_cmd(sq, gm, gdm, gddm, lp)
            ok = c[C_OK]
            d2 = rhs(sq, c, gm, vm, _g3(gst, q, GS_MID), _prow(P, b0 + q), vf)
            _put(k2, q, d2)
            _put(xs, q, axpy(_row(x, q), h2, d2))
            cmd[q, C_OK] = 1.0 if ok else 0.0
        for qi in range(n_act):
            q = act[qi]
            sq = _row(xs, q)
            c = law_cmd(sq, gm, gdm, gddm, lp)
            ok = c[C_OK] and cmd[q, C_OK] != 0.0
            d3 = rhs(sq, c, gm, vm, _g3(gst, q, GS_MID), _prow(P, b0 + q), vf)
            _put(k3, q, d3)
            _put(xs, q, axpy(_row(x, q), h, d3))
            cmd[q, C_OK] = 1.0 if ok else 0.0
        n_new = 0
        for qi in range(n_act):
            q = act[qi]
            r = b0 + q
            sq = _row(xs, q)
            c = law_cmd(sq, ge, gde, gdde, lp)
            xq = _row(x, q)
            if not (c[C_OK] and cmd[q, C_OK] != 0.0):
                # a stage left the admissible set: the run stops in its last state
                mx = acc[q, A_MAX_XI]
                if not math.isnan(mx) and mx < st.eps:  # np.maximum(max_xi, ε)
                    acc[q, A_MAX_XI] = st.eps
                finish(out, status, r, INADMISSIBLE, t, xq, acc, q)
                continue
            d4 = rhs(sq, c, ge, ve, _g3(gst, q, GS_END), _prow(P, b0 + q), vf)
            _put(x, q, rk4(xq, h6, _row(k1, q), _row(k2, q), _row(k3, q), d4))
            gst[q, GS_START, 0], gst[q, GS_START, 1], gst[q, GS_START, 2] = (
                gst[q, GS_END, 0],
                gst[q, GS_END, 1],
                gst[q, GS_END, 2],
            )
            act[n_new] = q
            n_new += 1
        n_act = n_new
    for qi in range(n_act):  # a block with no steps (horizon 0) cannot occur; kept whole
        q = act[qi]
        finish(out, status, b0 + q, TIMEOUT, st.steps * h, _row(x, q), acc, q)


__all__ = [
    "BLOCK",
    "O_COLS",
    "O_MAX_T",
    "O_MAX_WW",
    "O_MAX_XI",
    "O_MIN_NZ",
    "O_T_END",
    "O_T_NEAR",
    "O_V0",
    "O_X",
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
