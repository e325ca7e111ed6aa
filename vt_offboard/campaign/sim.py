"""The campaign's closed loop of system (1): N runs, fixed-step RK4, per-run stop.

Frame: the paper's z-up inertial frame, SI. The integrated state of each run is the tracking
error ``x = (p, v, n, ω)`` of :mod:`vt_offboard.simulate` (``p = p_Q − p_d``, ``v = v_Q − ṗ_d``).
Two implementations of the one model below (its right-hand side is
:func:`vt_offboard.model.rhs` in both, the law :mod:`vt_offboard.control.law_core`'s),
chosen by :func:`simulate_batch`:

- **compiled** (:mod:`vt_offboard.campaign.loop`, when numba is installed and ``VT_PURE`` is
  not 1): the runs one by one in plain-Python floats compiled by numba, the law through the
  scalar kernel :func:`vt_offboard.control.kernel_scalar.law_scalar` (~10x the numpy path);
- **numpy** (this module; the pure path): the state as a (12, N) array so that each
  component is a contiguous (N,) row, the law through
  :meth:`~vt_offboard.control.vector_thrust.VectorThrustController.evaluate_batch`
  (``invalid="mask"``: a run that leaves the admissible set ``ξ < ε`` (22) gets NaN and stops).

They agree run by run to rounding (``tests/campaign/test_equivalence.py``: 1e-9).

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
:class:`SimSettings` thresholds, ``n⋆`` (15)), diverges (a bound exceeded or a non-finite
state) or leaves the admissible set; the others run to the horizon. Stopped runs are removed
from the arrays, so the work per step is proportional to the runs still flying.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray
from scipy.special import ndtri

from vt_offboard import _jit, model
from vt_offboard.campaign import loop
from vt_offboard.control.kernel_scalar import LawParams, law_params
from vt_offboard.control.vector_thrust import VectorThrustController
from vt_offboard.errors import ConfigError
from vt_offboard.trajectory import Trajectory, gravity

Array = NDArray[np.float64]

#: Run status codes of :attr:`Outcome.status`.
RUNNING, CONVERGED, DIVERGED, INADMISSIBLE, TIMEOUT, SETTLED = 0, 1, 2, 3, 4, 5
STATUS_NAMES = ("running", "converged", "diverged", "inadmissible", "timeout", "settled")
#: The estimate noise parameters, in the order of the state's triples (p, v, n, ω).
NOISE_KEYS = ("noise_position_m", "noise_velocity_m_s", "noise_attitude_rad", "noise_rate_rad_s")
#: Sines per axis in a gust.
GUST_SINES = 4
#: Gust angular frequencies (rad/s) lie in this band, log-uniformly.
GUST_BAND_RAD_S = (0.2, 3.0)


@dataclass(frozen=True, slots=True)
class SimSettings:
    """How a batch is integrated and when a run stops (SI)."""

    dt_s: float = 0.01
    horizon_s: float = 20.0
    control: Literal["continuous", "sampled"] = "continuous"
    #: Estimate delay in whole steps (sampled control).
    delay_steps: int = 0
    #: Stop a run at convergence/divergence (False: every run flies the whole horizon).
    stop: bool = True
    conv_position_m: float = 0.05
    conv_velocity_m_s: float = 0.05
    conv_rate_rad_s: float = 0.05
    conv_xi: float = 1e-3
    div_position_m: float = 100.0
    div_velocity_m_s: float = 50.0
    div_rate_rad_s: float = 50.0
    #: Position-error radius of "time to 5 cm" (m).
    near_m: float = 0.05
    #: The "settled" stop (0: off), checked at the end of each window of ``settle_window_s``
    #: (windows aligned to t = 0): a run whose V_x (23) has not fallen by more than the
    #: fraction ``settle_drop`` over the window (its minimum so far against the minimum at
    #: the window's start) and that is stationary — position moved ≤ ``settle_position_m``
    #: over the window, ‖v‖ and ‖ω‖ within the convergence thresholds, attitude tracking the
    #: law's, ξ (22) ≤ ``settle_xi`` (not a start near upside down, not a run drifting away)
    #: — has stopped converging: a steady offset under a disturbance the law does not
    #: reject. It stops as SETTLED (not CONVERGED) with its state, so its error, then.
    settle_window_s: float = 0.0
    settle_drop: float = 0.01
    settle_position_m: float = 0.01
    settle_xi: float = 0.01

    def __post_init__(self) -> None:
        if not (self.dt_s > 0 and self.horizon_s > 0 and math.isfinite(self.horizon_s)):
            raise ConfigError("dt_s and horizon_s must be finite and > 0")
        if self.control not in ("continuous", "sampled"):
            raise ConfigError(f"control must be continuous or sampled, got {self.control!r}")
        if self.delay_steps < 0 or (self.delay_steps and self.control != "sampled"):
            raise ConfigError("an estimate delay needs sampled control and must be ≥ 0 steps")
        if not (self.settle_window_s >= 0 and 0 < self.settle_drop < 1):
            raise ConfigError("settle_window_s must be ≥ 0 and settle_drop in (0, 1)")
        if self.settle_window_s and round(self.settle_window_s / self.dt_s) < 1:
            raise ConfigError("settle_window_s must be at least one step")

    @property
    def steps(self) -> int:
        """RK4 steps to the horizon."""
        return round(self.horizon_s / self.dt_s)


_NOMINAL: dict[str, float] = {
    "mass_scale": 1.0,
    "inertia_scale": 1.0,
    "drag_per_mass": 0.0,
    "rate_lag_s": 0.0,
    "max_rate_rad_s": math.inf,
    "thrust_max_m_s2": math.inf,
    "thrust_curve_quadratic": 0.0,
    "gust_std_m_s": 0.0,
    "noise_position_m": 0.0,
    "noise_velocity_m_s": 0.0,
    "noise_attitude_rad": 0.0,
    "noise_rate_rad_s": 0.0,
}


@dataclass(frozen=True, slots=True)
class Runs:
    """N runs: initial tracking errors (N, 3) and per-run vehicle parameters (N,), z-up, SI.

    ``n0`` must be unit rows; ``omega0`` is projected onto ``nᵀω = 0`` as in ``simulate``.
    Parameters left at ``None`` take their nominal value (the paper's model (1)).
    """

    p0: Array
    v0: Array
    n0: Array
    omega0: Array
    seed: NDArray[np.uint64]
    mass_scale: Array | None = None
    inertia_scale: Array | None = None
    drag_per_mass: Array | None = None
    rate_lag_s: Array | None = None
    max_rate_rad_s: Array | None = None
    thrust_max_m_s2: Array | None = None
    thrust_curve_quadratic: Array | None = None
    wind_mean_m_s: Array | None = None
    gust_std_m_s: Array | None = None
    noise_position_m: Array | None = None
    noise_velocity_m_s: Array | None = None
    noise_attitude_rad: Array | None = None
    noise_rate_rad_s: Array | None = None

    @property
    def count(self) -> int:
        """N."""
        return int(self.p0.shape[0])

    def param(self, name: str) -> Array:
        """A per-run parameter as an (N,) array (its nominal value where unset)."""
        val = getattr(self, name)
        if val is None:
            return np.full(self.count, _NOMINAL[name])
        return np.asarray(val, dtype=float)


@dataclass(slots=True)
class Outcome:
    """Per-run results (N,) of :func:`simulate_batch`; final state rows for checks."""

    status: NDArray[np.int8]
    t_end_s: Array
    t_near_s: Array
    max_tilt_rad: Array
    max_thrust_m_s2: Array
    max_rate_rad_s: Array
    max_xi: Array
    V0: Array
    V_rose: NDArray[np.bool_]
    p: Array = field(repr=False)
    v: Array = field(repr=False)
    n: Array = field(repr=False)
    omega: Array = field(repr=False)

    @property
    def converged(self) -> NDArray[np.bool_]:
        """Runs that reached the convergence set within the horizon."""
        return np.asarray(self.status == CONVERGED, dtype=bool)


# ---------------------------------------------------------------------------------------------
# counter-based normals: run r's k-th number is a function of (seed_r, k) alone, so a run's
# noise and gusts do not depend on which other runs share its batch or when they stop

_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_GOLD = np.uint64(0x9E3779B97F4A7C15)


def _splitmix(z: NDArray[np.uint64]) -> NDArray[np.uint64]:
    z = (z ^ (z >> np.uint64(30))) * _M1
    z = (z ^ (z >> np.uint64(27))) * _M2
    return z ^ (z >> np.uint64(31))


def uniforms(
    seed: NDArray[np.uint64], counter: int, m: int, rows: tuple[int, int] | None = None
) -> Array:
    """(m, N) uniforms in (0, 1) from each run's seed and a counter (splitmix64); ``rows``
    ``(a, b)`` gives rows a..b−1 of them only (the same numbers)."""
    a, b = rows or (0, m)
    out = np.empty((b - a, seed.shape[0]))
    with np.errstate(over="ignore"):  # arithmetic modulo 2⁶⁴ is the point
        base = seed * _GOLD + np.uint64((counter * m) % 2**64) * _GOLD
        for j in range(a, b):
            z = _splitmix(base + np.uint64(j + 1) * _GOLD)
            out[j - a] = ((z >> np.uint64(11)).astype(np.float64) + 0.5) * (1.0 / 2.0**53)
    return out


def normals(
    seed: NDArray[np.uint64], counter: int, m: int, rows: tuple[int, int] | None = None
) -> Array:
    """(m, N) standard normals (inverse CDF of :func:`uniforms`; ``rows`` as there)."""
    return np.asarray(ndtri(uniforms(seed, counter, m, rows)), dtype=float)


#: Counter of the gust parameters (far from the per-step noise counters 0, 1, 2, …).
_GUST_COUNTER = 2**40


def gust_parameters(seed: NDArray[np.uint64]) -> tuple[Array, Array]:
    """Per-run gust frequencies and phases, each (3, GUST_SINES, N)."""
    m = 3 * GUST_SINES
    u = uniforms(seed, _GUST_COUNTER, 2 * m)
    lo, hi = GUST_BAND_RAD_S
    freq = lo * (hi / lo) ** u[:m]
    phase = 2.0 * math.pi * u[m:]
    n = seed.shape[0]
    return freq.reshape(3, GUST_SINES, n), phase.reshape(3, GUST_SINES, n)


def gust(t_s: float, std: Array, freq: Array, phase: Array) -> Array:
    """The gust (3, N) at ``t_s``: RMS ``std`` per axis (each sine has amplitude std·√(2/K))."""
    amp = std * math.sqrt(2.0 / GUST_SINES)
    return np.asarray(amp * np.sin(freq * t_s + phase).sum(axis=1), dtype=float)


# ---------------------------------------------------------------------------------------------


# Rows of _Live.acc: per-run statistics kept beside the live state (compacted with it) and
# written to the Outcome once, when the run stops: no gather/scatter through the run index
# at every step. (time to 5 cm, min e3ᵀn, max ‖ω‖², V at the start, max T^cl, max ξ, V at the
# previous step, min V so far, min V and position at the settle window's start)
_A_NEAR, _A_MINNZ, _A_MAXWW, _A_V0, _A_MAXT, _A_MAXXI, _A_VPREV, _A_VMIN, _A_VREF = range(9)
_A_PREF = 9  # rows 9..11
_ACC_INIT = (math.nan, 2.0, 0.0, math.nan, -math.inf, 0.0, math.inf, math.inf, math.inf, 0, 0, 0)


@dataclass(slots=True)
class _Live:
    """The arrays of the runs still flying (compacted together when runs stop)."""

    idx: NDArray[np.intp]
    x: Array  # (12, M)
    par: dict[str, Array]  # (M,) or (3, M)
    seed: NDArray[np.uint64]
    acc: Array  # (len(_ACC_INIT), M)
    rose: NDArray[np.bool_]
    history: list[Array]

    def keep(self, mask: NDArray[np.bool_]) -> None:
        self.idx = self.idx[mask]
        self.seed = self.seed[mask]
        self.x = self.x[:, mask]
        self.par = {k: v[..., mask] for k, v in self.par.items()}
        self.acc = self.acc[:, mask]
        self.rose = self.rose[mask]
        self.history = [h[:, mask] for h in self.history]


def _normalise(x: Array) -> None:
    """In place: ``n ← n/‖n‖`` and ``ω ← Π(n) ω`` (the invariants of (1), as ``simulate``)."""
    n = x[6:9]
    n /= np.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
    w = x[9:12]
    w -= (n[0] * w[0] + n[1] * w[1] + n[2] * w[2]) * n


#: ``ṗ_d`` without a trajectory (the error is the state itself).
_ZERO3 = (0.0, 0.0, 0.0)


class _Vehicle:
    """The vehicle model's right-hand side for one batch (which options are on is fixed)."""

    def __init__(self, runs: Runs, g: float) -> None:
        self.g = g
        p = {f.name: runs.param(f.name) for f in fields(Runs) if f.name in _NOMINAL}
        wind = (
            np.zeros((3, runs.count))
            if runs.wind_mean_m_s is None
            else np.asarray(runs.wind_mean_m_s, dtype=float).T.copy()
        )
        self.thrust_on = bool(
            (p["mass_scale"] != 1.0).any() or np.isfinite(p["thrust_max_m_s2"]).any()
        )
        self.limited = bool(np.isfinite(p["thrust_max_m_s2"]).any())
        if self.limited and not np.isfinite(p["thrust_max_m_s2"]).all():
            raise ConfigError("thrust_max_m_s2 must be finite for every run of a batch or none")
        self.drag_on = bool((p["drag_per_mass"] != 0.0).any())
        self.gust_on = bool((p["gust_std_m_s"] != 0.0).any())
        self.wind_on = self.drag_on and bool((wind != 0.0).any() or self.gust_on)
        lag = p["rate_lag_s"]
        self.rate_mode = bool((lag > 0).any())
        if self.rate_mode and not (lag > 0).all():
            raise ConfigError("rate_lag_s must be > 0 for every run of a batch or for none")
        self.inertia_on = bool((p["inertia_scale"] != 1.0).any())
        self.rate_limited = bool(np.isfinite(p["max_rate_rad_s"]).any())
        par: dict[str, Array] = {}
        if self.thrust_on:
            par["inv_mass"] = 1.0 / p["mass_scale"]
        if self.limited:
            par["tmax"] = p["thrust_max_m_s2"]
            par["kq"] = p["thrust_curve_quadratic"]
        if self.drag_on:
            par["drag"] = p["drag_per_mass"]
        if self.wind_on:
            par["wind"] = wind
            if self.gust_on:
                freq, phase = gust_parameters(runs.seed)
                par["gust_std"] = p["gust_std_m_s"]
                par["gust_freq"], par["gust_phase"] = freq, phase
        if self.rate_mode:
            par["inv_lag"] = 1.0 / (lag * p["inertia_scale"])
            if self.rate_limited:
                par["max_rate"] = p["max_rate_rad_s"]
        elif self.inertia_on:
            par["inv_inertia"] = 1.0 / p["inertia_scale"]
        self.noise = {k: p[k] for k in NOISE_KEYS}
        self.noise_on = [bool((self.noise[k] != 0).any()) for k in NOISE_KEYS]
        self.noisy = any(self.noise_on)
        self.flags = model.VehicleFlags(
            self.thrust_on,
            self.limited,
            self.drag_on,
            self.wind_on,
            self.gust_on,
            self.rate_mode,
            self.rate_limited,
            self.inertia_on,
            self.noisy,
            *self.noise_on,
        )
        self.par = par
        self.seed = runs.seed
        self._gust_memo: dict[float, tuple[Array, Array]] = {}
        self._half_s = 0.0
        self._gust_i = 0

    def rhs(
        self,
        s: Array,
        par: dict[str, Array],
        T: Array,
        tau: Array,
        omega_cl: Array,
        g: Array,
        vref: Array | None,
        t_s: float,
    ) -> Array:
        """``ẋ`` (12, M) for commands ``T^cl`` (M,), ``τ^cl``/``ω^cl`` (3, M) at reference ``g``:
        :func:`vt_offboard.model.rhs` on the runs' rows (the per-run loop's own)."""
        pr: list[Any] = [None] * model.P_COLS  # the P_ columns of the options that are on
        if self.thrust_on:
            pr[model.P_INV_MASS] = par["inv_mass"]
            if self.limited:
                pr[model.P_TMAX], pr[model.P_KQ] = par["tmax"], par["kq"]
        gust: Any = None
        if self.drag_on:
            pr[model.P_DRAG] = par["drag"]
            if self.wind_on:
                wind = par["wind"]
                pr[model.P_WIND], pr[model.P_WIND + 1], pr[model.P_WIND + 2] = wind
                if self.gust_on:
                    gust = self._gust(t_s, par)
        if self.rate_mode:
            pr[model.P_INV_LAG] = par["inv_lag"]
            if self.rate_limited:
                pr[model.P_MAX_RATE] = par["max_rate"]
        elif self.inertia_on:
            pr[model.P_INV_INERTIA] = par["inv_inertia"]
        c = (T, tau[0], tau[1], tau[2], omega_cl[0], omega_cl[1], omega_cl[2])
        return np.array(model.rhs(s, c, g, _ZERO3 if vref is None else vref, gust, pr, self.flags))

    def _gust(self, t_s: float, par: dict[str, Array]) -> Array:
        """The gust at ``t_s`` for the runs of ``par``, memoised: RK4 asks twice at the
        mid-step and a step's end is the next one's start."""
        std = par["gust_std"]
        hit = self._gust_memo.get(t_s)
        if hit is not None and hit[0] is std:  # the same runs (compaction makes new arrays)
            return hit[1]
        if len(self._gust_memo) > 3:
            self._gust_memo.clear()
        j = round(t_s / self._half_s) if self._half_s > 0 else -1
        if "gust_sin" in par and j >= self._gust_i and abs(j * self._half_s - t_s) <= 1e-9:
            # the sines' state (sin θ, cos θ), θ = f t + φ, rotated by f·h/2 per half step:
            # 6 products and sums instead of a sine (a third of a sampled step's cost with
            # np.sin); the rounding drift over 10³ rotations is ~1e-13
            S, C, rs, rc = par["gust_sin"], par["gust_cos"], par["gust_rs"], par["gust_rc"]
            for _ in range(j - self._gust_i):
                S, C = S * rc + C * rs, C * rc - S * rs
            par["gust_sin"], par["gust_cos"] = S, C
            self._gust_i = j
            amp = std * math.sqrt(2.0 / GUST_SINES)
            val = np.asarray(amp * S.sum(axis=1), dtype=float)
        else:
            val = gust(t_s, std, par["gust_freq"], par["gust_phase"])
        self._gust_memo[t_s] = (std, val)
        return val

    def start_gusts(self, par: dict[str, Array], dt_s: float) -> None:
        """Put the sines' rotating state for steps of ``dt_s`` at t = 0 into ``par`` (the live
        arrays, compacted with the runs)."""
        if not self.gust_on:
            return
        self._half_s = 0.5 * dt_s
        self._gust_i = 0
        freq, phase = par["gust_freq"], par["gust_phase"]
        par["gust_sin"], par["gust_cos"] = np.sin(phase), np.cos(phase)
        par["gust_rs"], par["gust_rc"] = np.sin(freq * self._half_s), np.cos(freq * self._half_s)

    def estimate(
        self, x: Array, par_seed: NDArray[np.uint64], noise: dict[str, Array], k: int
    ) -> Array:
        """``x`` plus white noise (seeded by the run and the step ``k``), ``n`` kept unit."""
        xh = x.copy()
        for j, name in enumerate(NOISE_KEYS):
            if self.noise_on[j]:  # the j-th triple of the step's 12 numbers
                xh[3 * j : 3 * j + 3] += noise[name] * normals(
                    par_seed, k, 12, rows=(3 * j, 3 * j + 3)
                )
        _normalise(xh)
        return xh


def _stack3(a: Array) -> Array:
    """(N, 3) → (3, N) contiguous."""
    return np.ascontiguousarray(np.asarray(a, dtype=float).T)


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
    """
    if block_runs < 1:
        raise ConfigError(f"block_runs must be ≥ 1, got {block_runs}")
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
        return _simulate_block(controller, runs, settings, trajectory)
    _Vehicle(runs, controller.g)  # the batch-wide checks (a block could pass them alone)
    size = -(-runs.count // -(-runs.count // block_runs))  # equal blocks: no small last one
    parts = [
        _simulate_block(controller, _slice_runs(runs, a, a + size), settings, trajectory)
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


def _initial_state(runs: Runs, trajectory: Trajectory | None) -> Array:
    """The (12, N) initial tracking errors, ``ω`` projected onto ``nᵀω = 0``."""
    x = np.empty((12, runs.count))
    x[0:3], x[3:6], x[6:9], x[9:12] = (_stack3(a) for a in (runs.p0, runs.v0, runs.n0, runs.omega0))
    if trajectory is not None:
        ref0 = trajectory.sample(0.0)
        x[0:3] -= ref0.position[:, None]
        x[3:6] -= ref0.velocity[:, None]
    w = x[9:12]
    w -= (x[6] * w[0] + x[7] * w[1] + x[8] * w[2]) * x[6:9]
    return x


def _simulate_compiled(
    controller: VectorThrustController,
    lp: LawParams,
    runs: Runs,
    settings: SimSettings,
    trajectory: Trajectory | None,
) -> Outcome:
    """:func:`simulate_batch` through the per-run loop :func:`vt_offboard.campaign.loop.fly_runs`
    (the same model, stops and outcome as :func:`_simulate_block`)."""
    N, h, steps = runs.count, settings.dt_s, settings.steps
    s = settings
    veh = _Vehicle(runs, controller.g)
    if veh.noisy and s.control != "sampled":
        raise ConfigError("estimate noise needs sampled control")
    G, Gd, Gdd, VR = _references(trajectory, controller.g, steps, h)
    X0 = np.ascontiguousarray(_initial_state(runs, trajectory).T)
    P = np.zeros((N, loop.P_COLS))
    prm = {name: runs.param(name) for name in _NOMINAL}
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
    xf = res[:, loop.O_X : loop.O_X + 12]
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
        p=xf[:, 0:3].copy(),
        v=xf[:, 3:6].copy(),
        n=xf[:, 6:9].copy(),
        omega=xf[:, 9:12].copy(),
    )


def _simulate_block(
    controller: VectorThrustController,
    runs: Runs,
    settings: SimSettings,
    trajectory: Trajectory | None,
) -> Outcome:
    """:func:`simulate_batch` on one block of runs, all at once."""
    N, h, steps = runs.count, settings.dt_s, settings.steps
    g0 = controller.g
    eps = controller.v_theta.eps
    veh = _Vehicle(runs, g0)
    if veh.noisy and settings.control != "sampled":
        raise ConfigError("estimate noise needs sampled control")
    if trajectory is None:
        G_all = Gd_all = Gdd_all = vref_all = None
        g_const = np.array([[0.0], [0.0], [g0]])
        gz = np.zeros((3, 1))
    else:
        t_stage = np.arange(2 * steps + 1) * (h / 2.0)
        G_all, Gd_all, Gdd_all = gravity(trajectory, t_stage, g0)
        vref_all = trajectory.sample(t_stage).velocity
        if not all(np.isfinite(a).all() for a in (G_all, Gd_all, Gdd_all, vref_all)):
            raise ConfigError("the trajectory gives a non-finite g(t), ġ or g̈ (assumption (2))")
        ref0 = trajectory.sample(0.0)
        g_const = gz = np.zeros((3, 1))

    def refs(i: int) -> tuple[Array, Array, Array, Array | None]:
        if G_all is None:
            return g_const, gz, gz, None
        assert Gd_all is not None
        assert Gdd_all is not None
        assert vref_all is not None
        return G_all[i][:, None], Gd_all[i][:, None], Gdd_all[i][:, None], vref_all[i][:, None]

    x = np.empty((12, N))
    x[0:3], x[3:6], x[6:9], x[9:12] = (_stack3(a) for a in (runs.p0, runs.v0, runs.n0, runs.omega0))
    if trajectory is not None:
        x[0:3] -= ref0.position[:, None]
        x[3:6] -= ref0.velocity[:, None]
    w = x[9:12]
    w -= (x[6] * w[0] + x[7] * w[1] + x[8] * w[2]) * x[6:9]

    out = Outcome(
        status=np.zeros(N, np.int8),
        t_end_s=np.full(N, steps * h),
        t_near_s=np.full(N, np.nan),
        max_tilt_rad=np.zeros(N),
        max_thrust_m_s2=np.full(N, -np.inf),
        max_rate_rad_s=np.zeros(N),
        max_xi=np.zeros(N),
        V0=np.full(N, np.nan),
        V_rose=np.zeros(N, bool),
        p=np.full((N, 3), np.nan),
        v=np.full((N, 3), np.nan),
        n=np.full((N, 3), np.nan),
        omega=np.full((N, 3), np.nan),
    )
    par = dict(veh.par)
    if veh.noisy:
        par |= veh.noise
    veh.start_gusts(par, h)
    acc0 = np.empty((len(_ACC_INIT), N))
    acc0[:] = np.array(_ACC_INIT)[:, None]  # tilt tracked through e3ᵀn (arccos at the end)
    seeds = runs.seed.astype(np.uint64)
    live = _Live(np.arange(N), x, par, seeds, acc0, np.zeros(N, bool), [])
    s = settings
    settle_k = round(s.settle_window_s / h) if (s.settle_window_s and s.stop) else 0
    sampled = s.control == "sampled"
    law = controller.evaluate_batch

    def evaluate(xs: Array, i: int) -> tuple[Array, Array, Array, Array, Array, NDArray[np.bool_]]:
        G, Gd, Gdd, _ = refs(i)
        M = xs.shape[1]
        nn = xs[6:9] * (1.0 / np.sqrt(xs[6] * xs[6] + xs[7] * xs[7] + xs[8] * xs[8]))
        r = law(
            xs[0:3].T,
            xs[3:6].T,
            nn.T,
            xs[9:12].T,
            np.broadcast_to(G, (3, M)).T,
            np.broadcast_to(Gd, (3, M)).T,
            np.broadcast_to(Gdd, (3, M)).T,
            invalid="mask",
        )
        return r.thrust, r.tau.T, r.omega_cl.T, r.V, r.xi, r.valid

    def finish(mask: NDArray[np.bool_], code: int, t_s: float) -> None:
        i = live.idx[mask]
        out.status[i] = code
        out.t_end_s[i] = t_s
        xs = live.x[:, mask]
        out.p[i], out.v[i], out.n[i], out.omega[i] = xs[0:3].T, xs[3:6].T, xs[6:9].T, xs[9:12].T
        a = live.acc[:, mask]
        out.t_near_s[i], out.max_tilt_rad[i], out.max_rate_rad_s[i] = (
            a[_A_NEAR],
            a[_A_MINNZ],
            a[_A_MAXWW],
        )
        out.V0[i], out.max_thrust_m_s2[i], out.max_xi[i] = a[_A_V0], a[_A_MAXT], a[_A_MAXXI]
        out.V_rose[i] = live.rose[mask]

    for k in range(steps + 1):
        t = k * h
        xs = live.x
        idx = live.idx
        acc = live.acc
        pp = xs[0] * xs[0] + xs[1] * xs[1] + xs[2] * xs[2]
        ww = xs[9] * xs[9] + xs[10] * xs[10] + xs[11] * xs[11]
        near = pp <= s.near_m * s.near_m
        np.copyto(acc[_A_NEAR], t, where=near & np.isnan(acc[_A_NEAR]))
        np.minimum(acc[_A_MINNZ], xs[8], out=acc[_A_MINNZ])
        np.maximum(acc[_A_MAXWW], ww, out=acc[_A_MAXWW])
        if s.stop or k == steps:
            vv = xs[3] * xs[3] + xs[4] * xs[4] + xs[5] * xs[5]
            G = refs(2 * k if k < steps else 2 * steps)[0]
            gn = 1.0 / np.sqrt(G[0] * G[0] + G[1] * G[1] + G[2] * G[2])
            xi_star = 1.0 - gn * (xs[6] * G[0] + xs[7] * G[1] + xs[8] * G[2])  # 1 − nᵀn⋆ (15)
            bad = ~(np.isfinite(xs).all(axis=0))
            bad |= pp > s.div_position_m**2
            bad |= vv > s.div_velocity_m_s**2
            bad |= ww > s.div_rate_rad_s**2
            conv = ~bad & near & (vv <= s.conv_velocity_m_s**2) & (ww <= s.conv_rate_rad_s**2)
            conv &= xi_star <= s.conv_xi
            if k == steps:
                if s.stop:
                    finish(conv, CONVERGED, t)
                    finish(bad, DIVERGED, t)
                    finish(~(conv | bad), TIMEOUT, t)
                else:
                    finish(np.ones(idx.shape[0], bool), TIMEOUT, t)
                    finish(conv, CONVERGED, t)
                break
            stop = conv | bad
            if stop.any():
                finish(conv, CONVERGED, t)
                finish(bad, DIVERGED, t)
                live.keep(~stop)
                xs, idx = live.x, live.idx
                if idx.shape[0] == 0:
                    break
        # the law at the step's start: on the true state, or on the (delayed, noisy) estimate
        if sampled:
            live.history.append(xs.copy())
            if len(live.history) > s.delay_steps + 1:
                live.history.pop(0)
            xh = live.history[0]
            if veh.noisy:
                xh = veh.estimate(xh, live.seed, live.par, k)
            T1, tau1, wcl1, V1, xi1, ok1 = evaluate(xh, 2 * k)
        else:
            T1, tau1, wcl1, V1, xi1, ok1 = evaluate(xs, 2 * k)
        acc = live.acc
        if k == 0:
            acc[_A_V0] = V1
            acc[_A_VREF] = V1
            acc[_A_PREF : _A_PREF + 3] = xs[0:3]
        # fmax/fmin: a row the law rejected (NaN) keeps its extrema so far
        np.fmax(acc[_A_MAXT], T1, out=acc[_A_MAXT])
        np.fmax(acc[_A_MAXXI], xi1, out=acc[_A_MAXXI])
        tol = 1e-9 * np.maximum(1.0, acc[_A_V0])
        live.rose |= acc[_A_VPREV] + tol < V1
        acc[_A_VPREV] = V1
        if settle_k:
            np.fmin(acc[_A_VMIN], V1, out=acc[_A_VMIN])
        if not ok1.all():
            if not s.stop:
                raise ConfigError(f"run {int(idx[~ok1][0])} left the admissible set ξ < ε = {eps}")
            acc[_A_MAXXI, ~ok1] = np.maximum(acc[_A_MAXXI, ~ok1], xi1[~ok1])
            finish(~ok1, INADMISSIBLE, t)
            live.keep(ok1)
            xs, idx = live.x, live.idx
            T1, tau1, wcl1, xi1 = T1[ok1], tau1[:, ok1], wcl1[:, ok1], xi1[ok1]
            if idx.shape[0] == 0:
                break
        if settle_k and k and k % settle_k == 0:
            acc = live.acc
            settled = acc[_A_VMIN] > (1.0 - s.settle_drop) * acc[_A_VREF]
            settled &= xi1 <= s.settle_xi
            dp = xs[0:3] - acc[_A_PREF : _A_PREF + 3]
            settled &= (dp * dp).sum(axis=0) <= s.settle_position_m**2
            vv = xs[3] * xs[3] + xs[4] * xs[4] + xs[5] * xs[5]
            ww = xs[9] * xs[9] + xs[10] * xs[10] + xs[11] * xs[11]
            settled &= (vv <= s.conv_velocity_m_s**2) & (ww <= s.conv_rate_rad_s**2)
            acc[_A_VREF] = acc[_A_VMIN]
            acc[_A_PREF : _A_PREF + 3] = xs[0:3]
            if settled.any():
                finish(settled, SETTLED, t)
                keep = ~settled
                live.keep(keep)
                xs, idx = live.x, live.idx
                T1, tau1, wcl1 = T1[keep], tau1[:, keep], wcl1[:, keep]
                if idx.shape[0] == 0:
                    break
        par = live.par
        G1, _, _, r1 = refs(2 * k)
        Gm, _, _, rm = refs(2 * k + 1)
        G2, _, _, r2 = refs(2 * k + 2)
        if sampled:
            k1 = veh.rhs(xs, par, T1, tau1, wcl1, G1, r1, t)
            k2 = veh.rhs(xs + (0.5 * h) * k1, par, T1, tau1, wcl1, Gm, rm, t + 0.5 * h)
            k3 = veh.rhs(xs + (0.5 * h) * k2, par, T1, tau1, wcl1, Gm, rm, t + 0.5 * h)
            k4 = veh.rhs(xs + h * k3, par, T1, tau1, wcl1, G2, r2, t + h)
            stage_ok = None
        else:
            k1 = veh.rhs(xs, par, T1, tau1, wcl1, G1, r1, t)
            s2 = xs + (0.5 * h) * k1
            T, tau, wcl, _, _, ok2 = evaluate(s2, 2 * k + 1)
            k2 = veh.rhs(s2, par, T, tau, wcl, Gm, rm, t + 0.5 * h)
            s3 = xs + (0.5 * h) * k2
            T, tau, wcl, _, _, ok3 = evaluate(s3, 2 * k + 1)
            k3 = veh.rhs(s3, par, T, tau, wcl, Gm, rm, t + 0.5 * h)
            s4 = xs + h * k3
            T, tau, wcl, _, _, ok4 = evaluate(s4, 2 * k + 2)
            k4 = veh.rhs(s4, par, T, tau, wcl, G2, r2, t + h)
            stage_ok = ok2 & ok3 & ok4
        xn = xs + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        _normalise(xn)
        live.x = xn
        if stage_ok is not None and not stage_ok.all():
            # a stage left the admissible set: the scalar simulate raises here; the run stops
            if not s.stop:
                i = int(idx[~stage_ok][0])
                raise ConfigError(f"run {i} left the admissible set ξ < ε = {eps}")
            live.x[:, ~stage_ok] = xs[:, ~stage_ok]
            live.acc[_A_MAXXI, ~stage_ok] = np.maximum(live.acc[_A_MAXXI, ~stage_ok], eps)
            finish(~stage_ok, INADMISSIBLE, t)
            live.keep(stage_ok)
            if live.idx.shape[0] == 0:
                break

    out.max_tilt_rad = np.arccos(np.clip(out.max_tilt_rad, -1.0, 1.0))  # from min e3ᵀn
    out.max_rate_rad_s = np.sqrt(out.max_rate_rad_s)
    return out
