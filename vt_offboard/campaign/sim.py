"""The campaign's closed loop of system (1): N runs, fixed-step RK4, per-run stop.

Frame: the paper's z-up inertial frame, SI. The integrated state of each run is the tracking
error ``x = (p, v, n, ω)`` of :mod:`vt_offboard.simulate` (``p = p_Q − p_d``, ``v = v_Q − ṗ_d``).
Two implementations of the one model below (its right-hand side is
:func:`vt_offboard.model.rhs` in both, the law :mod:`vt_offboard.control.law_core`'s),
chosen by :func:`simulate_batch`:

- **compiled** (:mod:`vt_offboard.campaign.loop`, when numba is installed and ``VT_PURE`` is
  not 1): the runs one by one in plain-Python floats compiled by numba, the law through the
  scalar kernel :func:`vt_offboard.control.kernel_scalar.law_scalar` (~10x the numpy path);
- **numpy** (:mod:`vt_offboard.campaign.block`, the pure path): the state as a (12, N) array
  so that each component is a contiguous (N,) row, the law through
  :meth:`~vt_offboard.control.vector_thrust.VectorThrustController.evaluate_batch`
  (``invalid="mask"``: a run that leaves the admissible set ``ξ < ε`` (22) gets NaN and stops).

They agree run by run to rounding (``tests/campaign/test_equivalence.py``: 1e-9). A third law,
on the numpy path's vehicle: ``flight`` (:mod:`vt_offboard.campaign.flown`), each run flown by
its own :class:`~vt_offboard.flight.FlightLaw`, the law ``fly`` flies (Python).

Rooms: this module is the batch machinery (the choice of path, blocks, the compiled path's
arrays); :mod:`~vt_offboard.campaign.runs` the scenario (settings, runs, outcome),
:mod:`~vt_offboard.campaign.noise` the runs' random numbers, :mod:`~vt_offboard.campaign.vehicle`
and :mod:`~vt_offboard.campaign.block` the numpy path, :mod:`~vt_offboard.campaign.loop` and
:mod:`~vt_offboard.campaign.loop_step` the compiled one. Their public names are importable from
here too.

Two ways to apply the law (:attr:`SimSettings.control`):

- ``continuous``: the law at every RK4 stage on the true state, exactly the model of
  :func:`vt_offboard.simulate.simulate` (it agrees with it run by run to rounding);
- ``sampled``: the law once per step on the *estimate* (the true state ``delay_steps`` steps
  ago plus white noise), held over the step, as the bridge flies it (zero-order hold).

The vehicle (per run, :class:`Runs`) departs from (1) as ``sitl_mock``'s does, in the reduced
state (deviation from the paper's model, each off by default):

- ``mass_scale`` m/m₀: the law's thrust ``T^cl`` (19) is an acceleration for the nominal mass;
  the vehicle accelerates by ``T/mass_scale``;
- ``thrust_max_m_s2`` (``inf`` = unlimited): the command ``u = T^cl/T_max`` is clipped to
  [0, 1] (rotors only push) and the thrust is ``T_max ((1 − k) u + k u²)`` with
  ``k = thrust_curve_quadratic`` (PX4's THR_MDL_FAC form; the law assumes ``k = 0``);
- ``drag_per_mass`` (1/s): ``v̇ += −d (v_Q − w)`` on the air-relative velocity, wind
  ``w(t) = wind_mean + gust(t)``; the gust is a sum of four sines per axis of RMS
  ``gust_std_m_s``, frequencies and phases drawn from the run's seed (smooth, so RK4 keeps its
  order, and a function of the run alone);
- ``inertia_scale`` J/J₀: the angular acceleration is ``τ^cl/inertia_scale`` (31);
- ``rate_lag_s`` > 0 (a whole batch): a first-order rate loop instead of torque control,
  ``ω̇ = Π(n) (sat(ω^cl) − ω) / (rate_lag_s · inertia_scale)`` with ``ω^cl`` (25) as the
  bridge's rate setpoint and ``sat`` limiting ``‖ω^cl‖`` to ``max_rate_rad_s``;
- ``noise_*`` standard deviations on the estimate (sampled control only).

A run stops when it converges (``‖p‖``, ``‖v‖``, ``‖ω‖`` and ``1 − nᵀn⋆`` below the
:class:`SimSettings` thresholds, ``n⋆`` (15) of :func:`vt_offboard.model.hover_g`: the paper's
``g`` without drag; with drag in a mean wind, the attitude that hovers against it), diverges
(a bound exceeded or a non-finite state) or leaves the admissible set; the others run to the
horizon. Stopped runs are removed from the arrays, so the work per step is proportional to the
runs still flying.
"""

from __future__ import annotations

from dataclasses import fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vt_offboard import _jit
from vt_offboard.campaign import loop
from vt_offboard.campaign.block import simulate_block
from vt_offboard.campaign.noise import gust, gust_parameters, normals, uniforms
from vt_offboard.campaign.runs import (
    CONVERGED,
    DIVERGED,
    GUST_BAND_RAD_S,
    GUST_SINES,
    INADMISSIBLE,
    NOISE_KEYS,
    NOMINAL,
    RUNNING,
    SETTLED,
    STATUS_NAMES,
    TIMEOUT,
    Outcome,
    Runs,
    SimSettings,
    initial_state,
)
from vt_offboard.campaign.vehicle import Vehicle
from vt_offboard.control.kernel_scalar import LawParams, law_params
from vt_offboard.control.vector_thrust import VectorThrustController
from vt_offboard.errors import ConfigError
from vt_offboard.flight import FlightConfig
from vt_offboard.model import S_N, S_P, S_V, S_W, X_DIM
from vt_offboard.trajectory import Trajectory, gravity

Array = NDArray[np.float64]

#: Runs flown together at most (a larger batch is flown in blocks of this many, one after the
#: other; runs are independent, so the results are the same). Measured: the law's batch path
#: costs ~1.6 µs a state on 25 000 states at once against ~1.0 µs on 8 192 (its temporaries
#: stay in cache); below ~4 000 the per-call overhead grows.
BLOCK_RUNS = 8192


def _slice_runs(runs: Runs, a: int, b: int) -> Runs:
    """Runs a..b−1 of ``runs``."""
    kw: dict[str, Any] = {}
    for f in fields(Runs):
        v = getattr(runs, f.name)
        kw[f.name] = None if v is None else v[a:b]
    return Runs(**kw)


def simulate_batch(
    controller: VectorThrustController,
    runs: Runs,
    settings: SimSettings,
    trajectory: Trajectory | None = None,
    *,
    block_runs: int = BLOCK_RUNS,
    compiled: bool | None = None,
    flight: FlightConfig | None = None,
) -> Outcome:
    """Fly every run of ``runs`` under ``controller`` (hover at the origin without a trajectory).

    Implements system (1) with ``T = T^cl`` (19), ``τ = τ^cl`` (31) and the vehicle options of
    the module docstring; returns the per-run :class:`Outcome`.

    ``compiled``: ``None`` (default) flies the compiled loop (:mod:`vt_offboard.campaign.loop`,
    one run at a time) when numba is there (:data:`vt_offboard._jit.ENABLED`) and the law is
    one its kernel covers (saturated PD, linear or barrier ``V_θ``), else the numpy path;
    ``True`` forces the per-run loop (uncompiled without numba: slow, for tests), ``False``
    the numpy path, which flies the runs in blocks of at most ``block_runs``
    (:data:`BLOCK_RUNS`). Both give the same outcomes to rounding.

    ``flight``: each run flown by its own :class:`~vt_offboard.flight.FlightLaw` of
    ``controller`` and this config (:mod:`~vt_offboard.campaign.flown`: ``fly``'s law, its
    extensions included; sampled control with a rate loop), on the numpy path's vehicle.
    """
    if block_runs < 1:
        raise ConfigError(f"block_runs must be ≥ 1, got {block_runs}")
    if flight is not None:
        if compiled:
            raise ConfigError("FlightLaw is Python: its runs have no compiled path")
        compiled = False
    if compiled is None or compiled:
        try:
            lp = law_params(controller)
        except ConfigError:
            if compiled:
                raise
        else:
            if compiled or _jit.ENABLED:
                return _simulate_compiled(controller, lp, runs, settings, trajectory)
    if runs.count <= block_runs:
        return simulate_block(controller, runs, settings, trajectory, flight)
    Vehicle(runs, controller.g)  # the batch-wide checks (a block could pass them alone)
    size = -(-runs.count // -(-runs.count // block_runs))  # equal blocks: no small last one
    parts = [
        simulate_block(controller, _slice_runs(runs, a, a + size), settings, trajectory, flight)
        for a in range(0, runs.count, size)
    ]
    return Outcome(
        **{f.name: np.concatenate([getattr(o, f.name) for o in parts]) for f in fields(Outcome)}
    )


def _references(
    trajectory: Trajectory | None, g0: float, steps: int, h: float
) -> tuple[Array, Array, Array, Array]:
    """``g``, ``ġ``, ``g̈`` and ``ṗ_d`` at every half step, each (2 steps + 1, 3)."""
    if trajectory is None:
        G = np.zeros((2 * steps + 1, 3))
        G[:, 2] = g0
        z = np.zeros((2 * steps + 1, 3))
        return G, z, z, z
    t_stage = np.arange(2 * steps + 1) * (h / 2.0)
    G, Gd, Gdd = gravity(trajectory, t_stage, g0)
    vref = trajectory.sample(t_stage).velocity
    if not all(np.isfinite(a).all() for a in (G, Gd, Gdd, vref)):
        raise ConfigError("the trajectory gives a non-finite g(t), ġ or g̈ (assumption (2))")
    return tuple(np.ascontiguousarray(a, dtype=float) for a in (G, Gd, Gdd, vref))  # type: ignore[return-value]


def _simulate_compiled(
    controller: VectorThrustController,
    lp: LawParams,
    runs: Runs,
    settings: SimSettings,
    trajectory: Trajectory | None,
) -> Outcome:
    """:func:`simulate_batch` through the per-run loop :func:`vt_offboard.campaign.loop.fly_runs`
    (the same model, stops and outcome as :func:`simulate_block`)."""
    N, h, steps = runs.count, settings.dt_s, settings.steps
    s = settings
    veh = Vehicle(runs, controller.g)
    if veh.noisy and s.control != "sampled":
        raise ConfigError("estimate noise needs sampled control")
    G, Gd, Gdd, VR = _references(trajectory, controller.g, steps, h)
    X0 = np.ascontiguousarray(initial_state(runs, trajectory).T)
    P = np.zeros((N, loop.P_COLS))
    prm = {name: runs.param(name) for name in NOMINAL}
    P[:, loop.P_INV_MASS] = 1.0 / prm["mass_scale"]
    P[:, loop.P_TMAX] = prm["thrust_max_m_s2"]
    P[:, loop.P_KQ] = prm["thrust_curve_quadratic"]
    P[:, loop.P_DRAG] = prm["drag_per_mass"]
    if runs.wind_mean_m_s is not None:
        P[:, loop.P_WIND : loop.P_WIND + 3] = np.asarray(runs.wind_mean_m_s, dtype=float)
    P[:, loop.P_GUST_STD] = prm["gust_std_m_s"]
    if veh.rate_mode:
        P[:, loop.P_INV_LAG] = 1.0 / (prm["rate_lag_s"] * prm["inertia_scale"])
    P[:, loop.P_MAX_RATE] = prm["max_rate_rad_s"]
    P[:, loop.P_INV_INERTIA] = 1.0 / prm["inertia_scale"]
    for j, name in enumerate(NOISE_KEYS):
        P[:, loop.P_NOISE + j] = prm[name]
    seeds = np.ascontiguousarray(runs.seed, dtype=np.uint64)
    if veh.gust_on:
        freq, phase = gust_parameters(seeds)  # (3, K, N), as the numpy path's start_gusts
        half = 0.5 * h
        # rows loop_step.G_SIN, G_COS, G_RS, G_RC
        sines = np.stack([np.sin(phase), np.cos(phase), np.sin(freq * half), np.cos(freq * half)])
        gust_rows = np.ascontiguousarray(sines.transpose(3, 0, 1, 2))  # (N, 4, 3, K)
    else:
        gust_rows = np.zeros((1, 4, 3, GUST_SINES))
    vf = veh.flags
    settle_k = round(s.settle_window_s / h) if (s.settle_window_s and s.stop) else 0
    eps = float(controller.v_theta.eps)
    ls = loop.LoopSettings(
        float(h),
        int(steps),
        s.control == "sampled",
        int(s.delay_steps),
        bool(s.stop),
        s.near_m * s.near_m,
        float(s.conv_velocity_m_s**2),
        float(s.conv_rate_rad_s**2),
        float(s.conv_xi),
        float(s.div_position_m**2),
        float(s.div_velocity_m_s**2),
        float(s.div_rate_rad_s**2),
        int(settle_k),
        float(s.settle_drop),
        float(s.settle_position_m**2),
        float(s.settle_xi),
        eps,
    )
    res = np.empty((N, loop.O_COLS))
    status = np.zeros(N, np.int8)
    rose = np.zeros(N, np.bool_)
    with np.errstate(all="ignore"):  # the uncompiled loop's uint64 arithmetic wraps (the point)
        loop.fly_runs(X0, P, gust_rows, seeds, G, Gd, Gdd, VR, lp, vf, ls, res, status, rose)
    if not s.stop and (status == INADMISSIBLE).any():
        i = int(np.flatnonzero(status == INADMISSIBLE)[0])
        raise ConfigError(f"run {i} left the admissible set ξ < ε = {eps}")
    xf = res[:, loop.O_X : loop.O_X + X_DIM].T
    return Outcome(
        status=status,
        t_end_s=res[:, loop.O_T_END].copy(),
        t_near_s=res[:, loop.O_T_NEAR].copy(),
        max_tilt_rad=np.arccos(np.clip(res[:, loop.O_MIN_NZ], -1.0, 1.0)),  # from min e3ᵀn
        max_thrust_m_s2=res[:, loop.O_MAX_T].copy(),
        max_rate_rad_s=np.sqrt(res[:, loop.O_MAX_WW]),
        max_xi=res[:, loop.O_MAX_XI].copy(),
        V0=res[:, loop.O_V0].copy(),
        V_rose=rose,
        p=xf[S_P].T.copy(),
        v=xf[S_V].T.copy(),
        n=xf[S_N].T.copy(),
        omega=xf[S_W].T.copy(),
    )


__all__ = [
    "BLOCK_RUNS",
    "CONVERGED",
    "DIVERGED",
    "GUST_BAND_RAD_S",
    "GUST_SINES",
    "INADMISSIBLE",
    "NOISE_KEYS",
    "RUNNING",
    "SETTLED",
    "STATUS_NAMES",
    "TIMEOUT",
    "Outcome",
    "Runs",
    "SimSettings",
    "gust",
    "gust_parameters",
    "normals",
    "simulate_batch",
    "uniforms",
]
