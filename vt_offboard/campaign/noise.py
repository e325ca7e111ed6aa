"""A run's random numbers: counter-based normals and the gusts, in numpy and compiled.

Run r's k-th number is a function of ``(seed_r, k)`` alone (splitmix64 of the seed and a
counter), so a run's estimate noise and gusts do not depend on which other runs share its batch
or when they stop. :func:`uniforms`, :func:`normals` (numpy, (m, N) at once; the inverse CDF is
scipy's ``ndtri``), :func:`gust_parameters` and :func:`gust` serve the numpy path and the
compiled path's set-up; :func:`normal_at` is one number of :func:`normals` in compiled code (for
the per-run loop :mod:`vt_offboard.campaign.loop`), its inverse CDF Wichura's AS 241
(:func:`ndtri`, within a few ulp of scipy's). Gust: a sum of :data:`GUST_SINES` sines per axis,
frequencies log-uniform in :data:`GUST_BAND_RAD_S` (rad/s), RMS the run's ``gust_std_m_s``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy.special import ndtri as _ndtri_scipy

from vt_offboard._jit import jit_inline
from vt_offboard.campaign.runs import GUST_BAND_RAD_S, GUST_SINES

Array = NDArray[np.float64]

_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_GOLD = np.uint64(0x9E3779B97F4A7C15)
_S30, _S27, _S31, _S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)
_TWO_M53 = 1.0 / 2.0**53


def _splitmix(z: NDArray[np.uint64]) -> NDArray[np.uint64]:
    """splitmix64's finaliser on each element (arithmetic modulo 2⁶⁴)."""
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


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
            out[j - a] = ((z >> _S11).astype(np.float64) + 0.5) * _TWO_M53
    return out


def normals(
    seed: NDArray[np.uint64], counter: int, m: int, rows: tuple[int, int] | None = None
) -> Array:
    """(m, N) standard normals (inverse CDF of :func:`uniforms`; ``rows`` as there)."""
    return np.asarray(_ndtri_scipy(uniforms(seed, counter, m, rows)), dtype=float)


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
    """Row ``j`` of :func:`normals` ``(seed, counter, m)`` for one run (splitmix64, then
    :func:`ndtri` of the uniform in (0, 1))."""
    base = seed * _GOLD + np.uint64(counter * m) * _GOLD
    z = base + np.uint64(j + 1) * _GOLD
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    z = z ^ (z >> _S31)
    return ndtri((float(z >> _S11) + 0.5) * _TWO_M53)


__all__ = ["gust", "gust_parameters", "ndtri", "normal_at", "normals", "uniforms"]
