"""The vehicle of the numpy path: system (1) with the batch's vehicle options on (M,) rows.

Frame: the paper's z-up inertial frame, SI. :class:`Vehicle` fixes, for one batch, which
options of :mod:`vt_offboard.model` are on (:class:`~vt_offboard.model.VehicleFlags`) and holds
the runs' parameters; its :meth:`Vehicle.rhs` is :func:`vt_offboard.model.rhs` on (12, M) state
arrays (the one right-hand side), its gusts rotate each sine by half a step, and
:meth:`Vehicle.estimate` adds the runs' estimate noise. :func:`normalise` puts ``n`` and ``ω``
back on the invariants of (1).
"""

from __future__ import annotations

import math
from dataclasses import fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vt_offboard import model
from vt_offboard.campaign.noise import gust, gust_parameters, normals
from vt_offboard.campaign.runs import GUST_SINES, NOISE_KEYS, NOMINAL, Runs
from vt_offboard.errors import ConfigError
from vt_offboard.model import S_N, S_W, X_DIM

Array = NDArray[np.float64]


def normalise(x: Array) -> None:
    """In place: ``n ← n/‖n‖`` and ``ω ← Π(n) ω`` (the invariants of (1), as ``simulate``)."""
    n = x[S_N]
    n /= np.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
    w = x[S_W]
    w -= (n[0] * w[0] + n[1] * w[1] + n[2] * w[2]) * n


#: ``ṗ_d`` without a trajectory (the error is the state itself).
_ZERO3 = (0.0, 0.0, 0.0)


class Vehicle:
    """The vehicle model's right-hand side for one batch (which options are on is fixed)."""

    def __init__(self, runs: Runs, g: float) -> None:
        self.g = g
        p = {f.name: runs.param(f.name) for f in fields(Runs) if f.name in NOMINAL}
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

    def hover_g(self, g: Array, vref: Array | None, par: dict[str, Array]) -> Array:
        """The thrust (3, M) that holds the runs of ``par`` on the reference at zero error:
        :func:`vt_offboard.model.hover_g` on their rows (``g`` (3, 1) without drag)."""
        if not self.drag_on:
            return g
        pr: list[Any] = [None] * model.P_COLS
        pr[model.P_DRAG] = par["drag"]
        if self.wind_on:
            pr[model.P_WIND], pr[model.P_WIND + 1], pr[model.P_WIND + 2] = par["wind"]
        v = _ZERO3 if vref is None else vref
        return np.array(model.hover_g(g, v, pr, self.flags))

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
                    par_seed, k, X_DIM, rows=(3 * j, 3 * j + 3)
                )
        normalise(xh)
        return xh


__all__ = ["Vehicle", "normalise"]
