"""What a campaign batch is: its settings, its runs, their outcome (the scenario of a batch).

Frame: the paper's z-up inertial frame, SI. :class:`SimSettings` says how a batch is integrated
and when a run stops; :class:`Runs` holds N initial tracking errors ``x = (p, v, n, ω)`` and the
per-run vehicle parameters (each a deviation from the paper's model (1), off at its
:data:`NOMINAL` value; specified in :mod:`vt_offboard.campaign.sim`'s docstring);
:class:`Outcome` the per-run results; :func:`initial_state` the (12, N) state both paths of
:func:`~vt_offboard.campaign.sim.simulate_batch` start from.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from vt_offboard.errors import ConfigError
from vt_offboard.model import S_N, S_P, S_V, S_W, X_DIM, X_N
from vt_offboard.trajectory import Trajectory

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


NOMINAL: dict[str, float] = {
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
            return np.full(self.count, NOMINAL[name])
        return np.asarray(val, dtype=float)


@dataclass(slots=True)
class Outcome:
    """Per-run results (N,) of :func:`~vt_offboard.campaign.sim.simulate_batch`; final state
    rows for checks."""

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


def stack3(a: Array) -> Array:
    """(N, 3) → (3, N) contiguous."""
    return np.ascontiguousarray(np.asarray(a, dtype=float).T)


def initial_state(runs: Runs, trajectory: Trajectory | None) -> Array:
    """The (12, N) initial tracking errors, ``ω`` projected onto ``nᵀω = 0``."""
    x = np.empty((X_DIM, runs.count))
    x[S_P], x[S_V], x[S_N], x[S_W] = (stack3(a) for a in (runs.p0, runs.v0, runs.n0, runs.omega0))
    if trajectory is not None:
        ref0 = trajectory.sample(0.0)
        x[S_P] -= ref0.position[:, None]
        x[S_V] -= ref0.velocity[:, None]
    w = x[S_W]
    w -= (x[X_N] * w[0] + x[X_N + 1] * w[1] + x[X_N + 2] * w[2]) * x[S_N]
    return x


__all__ = [
    "CONVERGED",
    "DIVERGED",
    "GUST_BAND_RAD_S",
    "GUST_SINES",
    "INADMISSIBLE",
    "NOISE_KEYS",
    "NOMINAL",
    "RUNNING",
    "SETTLED",
    "STATUS_NAMES",
    "TIMEOUT",
    "Outcome",
    "Runs",
    "SimSettings",
    "initial_state",
    "stack3",
]
