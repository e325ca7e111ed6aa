"""Reference trajectories ``p_d(t)`` with analytic derivatives up to the 4th.

Frame: the paper's inertial frame, z-up, positions in m, ``t_s`` in s. The tracking problem of
Section V needs ``g(t) = g e3 + p̈_d(t)``, ``ġ = p_d⁽³⁾`` and ``g̈ = p_d⁽⁴⁾`` (:func:`gravity`).

Every trajectory is vectorised over time: a float ``t_s`` gives (3,) arrays, an (N,) array gives
(N, 3) arrays.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import BSpline, make_interp_spline

from vt_offboard.errors import ConfigError

Array = NDArray[np.float64]


class Reference(NamedTuple):
    """``p_d`` and its first four derivatives at one or N times (m, m/s, m/s², m/s³, m/s⁴)."""

    position: Array
    velocity: Array
    acceleration: Array
    jerk: Array
    snap: Array


Vec3 = tuple[float, float, float]
#: ``p_d`` and its four derivatives at one time, as float 3-tuples
ReferenceFloats = tuple[Vec3, Vec3, Vec3, Vec3, Vec3]


class Trajectory(Protocol):
    """A reference with analytic derivatives to the 4th."""

    def sample(self, t_s: ArrayLike) -> Reference:
        """``p_d`` and derivatives at ``t_s`` (float → (3,) arrays, (N,) → (N, 3))."""
        ...


def sample_floats(traj: Trajectory, t_s: float) -> ReferenceFloats:
    """``traj`` at one time as float 3-tuples: its own ``sample_floats`` where it has one (no
    numpy on the control loop's path), else its ``sample`` converted."""
    fast = getattr(traj, "sample_floats", None)
    if fast is not None:
        out: ReferenceFloats = fast(t_s)
        return out
    p, v, a, j, s = (tuple(x.tolist()) for x in traj.sample(t_s))
    return p, v, a, j, s


def gravity(traj: Trajectory, t_s: ArrayLike, g: float = 9.81) -> tuple[Array, Array, Array]:
    """``(g(t), ġ(t), g̈(t))`` of the tracking problem: ``g(t) = g e3 + p̈_d(t)`` (Section V)."""
    ref = traj.sample(t_s)
    gv = ref.acceleration.copy()
    gv[..., 2] += g
    return gv, ref.jerk, ref.snap


def _times(t_s: ArrayLike) -> tuple[Array, bool]:
    t = np.asarray(t_s, dtype=float)
    if t.ndim > 1:
        raise ConfigError(f"t_s must be a float or a 1-D array, got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ConfigError("t_s must be finite")
    return np.atleast_1d(t), t.ndim == 0


def _pack(derivs: Array, scalar: bool) -> Reference:
    """(5, N, 3) → Reference, squeezing N for a scalar time."""
    if scalar:
        derivs = derivs[:, 0, :]
    return Reference(*(np.ascontiguousarray(d) for d in derivs))


@dataclass(frozen=True, slots=True)
class Setpoint:
    """Hold a fixed position (m, z-up): hover when it is the start point."""

    position: tuple[float, float, float] = (0.0, 0.0, 1.0)

    def __post_init__(self) -> None:
        if len(self.position) != 3 or not all(math.isfinite(x) for x in self.position):
            raise ConfigError(f"setpoint must be 3 finite numbers, got {self.position!r}")

    def sample_floats(self, t_s: float) -> ReferenceFloats:
        """:meth:`sample` at one time, as float 3-tuples."""
        del t_s  # constant in time
        z = (0.0, 0.0, 0.0)
        x, y, h = self.position
        return ((float(x), float(y), float(h)), z, z, z, z)

    def sample(self, t_s: ArrayLike) -> Reference:
        """Constant position, zero derivatives."""
        t, scalar = _times(t_s)
        d = np.zeros((5, t.size, 3))
        d[0] = self.position
        return _pack(d, scalar)


_COMB = tuple(tuple(math.comb(n, k) for k in range(n + 1)) for n in range(5))


@dataclass(frozen=True, slots=True)
class RampedHarmonic:
    """Per axis ``c_i + A_i r(t) cos(ω_i t + φ_i)`` with the ramp ``r(t) = 1 − e^(−t/τ)``.

    ``ramp_s = τ`` (0 for no ramp). The ramp starts the motion at ``c`` with zero amplitude, as
    the paper's ``p_d`` does. Derivatives by Leibniz' rule, exact to every order.
    """

    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    amplitude: tuple[float, float, float] = (0.0, 0.0, 0.0)
    omega: tuple[float, float, float] = (0.0, 0.0, 0.0)
    phase: tuple[float, float, float] = (0.0, 0.0, 0.0)
    ramp_s: float = 0.0
    _consts: Any = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("offset", "amplitude", "omega", "phase"):
            val = getattr(self, name)
            if len(val) != 3 or not all(math.isfinite(x) for x in val):
                raise ConfigError(f"trajectory {name} must be 3 finite numbers, got {val!r}")
        if not (math.isfinite(self.ramp_s) and self.ramp_s >= 0):
            raise ConfigError(f"ramp time constant must be ≥ 0 s, got {self.ramp_s!r}")

    def sample(self, t_s: ArrayLike) -> Reference:
        """Exact ``p_d``..``p_d⁽⁴⁾``."""
        if isinstance(t_s, float | int) and math.isfinite(t_s):
            return self._sample_scalar(float(t_s))
        t, scalar = _times(t_s)
        tt = t[:, None]
        A, w, ph = np.array(self.amplitude), np.array(self.omega), np.array(self.phase)
        # h⁽ᵐ⁾ = ωᵐ cos(ωt + φ + mπ/2): ωᵐ times cos, −sin, −cos, sin, cos of ωt + φ
        x = w * tt + ph
        C, S = np.cos(x), np.sin(x)
        h = np.stack([w**0 * C, -(w**1 * S), -(w**2 * C), w**3 * S, w**4 * C])
        if self.ramp_s > 0:
            e = np.exp(-tt / self.ramp_s)
            k = -1.0 / self.ramp_s
            r = np.stack([1.0 - e] + [-(k**j) * e for j in range(1, 5)])  # r⁽ʲ⁾
            r = np.broadcast_to(r, (5, t.size, 3))
        else:
            r = np.zeros((5, t.size, 3))
            r[0] = 1.0
        d = np.stack(
            [sum(math.comb(k_, j) * r[j] * h[k_ - j] for j in range(k_ + 1)) for k_ in range(5)]
        )
        d = A * d
        d[0] += self.offset
        return _pack(d, scalar)

    def _sample_scalar(self, t: float) -> Reference:
        """The same numbers as the vectorised path, for one time, as arrays."""
        return Reference(*(np.array(v) for v in self.sample_floats(t)))

    def sample_floats(self, t_s: float) -> ReferenceFloats:
        """:meth:`sample` at one time as float 3-tuples (the control loop's case): Leibniz' sums
        written out in the vectorised path's order (only math.cos and numpy's cos may differ, in the
        last bit)."""
        t = float(t_s)
        c = self._consts
        if c is None:
            c = self._constants()
        ramp, axes = c
        if ramp is not None:
            m1, m2, m3, m4 = ramp
            e = math.exp(-t / self.ramp_s)
            r = (1.0 - e, m1 * e, m2 * e, m3 * e, m4 * e)
        else:
            r = (1.0, 0.0, 0.0, 0.0, 0.0)
        (ax, kx), (ay, ky), (az, kz) = axes  # an axis without motion is its constant row
        x = kx if kx is not None else _harmonic_axis(t, r, *ax)
        y = ky if ky is not None else _harmonic_axis(t, r, *ay)
        z = kz if kz is not None else _harmonic_axis(t, r, *az)
        return (
            (x[0], y[0], z[0]),
            (x[1], y[1], z[1]),
            (x[2], y[2], z[2]),
            (x[3], y[3], z[3]),
            (x[4], y[4], z[4]),
        )

    def _constants(self) -> tuple[Any, Any]:
        """What :meth:`sample_floats` needs that does not depend on t, computed once: the
        ramp's ``−k^j`` and per axis ``(A, ω, φ, c, ω⁰…ω⁴)`` (the same values it computed
        each call before), and the constant row of an axis with no amplitude."""
        tau = self.ramp_s
        ramp = None
        if tau > 0:
            k = -1.0 / tau
            ramp = (-(k**1), -(k**2), -(k**3), -(k**4))
        axes = tuple(
            (
                (A, w, ph, c, w**0, w**1, w**2, w**3, w**4),
                (float(c), 0.0, 0.0, 0.0, 0.0) if A == 0.0 else None,
            )
            for A, w, ph, c in zip(self.amplitude, self.omega, self.phase, self.offset, strict=True)
        )
        consts = (ramp, axes)
        object.__setattr__(self, "_consts", consts)
        return consts


def _harmonic_axis(
    t: float,
    r: tuple[float, ...],
    A: float,
    w: float,
    ph: float,
    c: float,
    w0: float,
    w1: float,
    w2: float,
    w3: float,
    w4: float,
) -> tuple[float, float, float, float, float]:
    """One axis of :class:`RampedHarmonic` and its four derivatives at one time."""
    if A == 0.0:
        return float(c), 0.0, 0.0, 0.0, 0.0
    r0, r1, r2, r3, r4 = r
    x = w * t + ph
    C, S = math.cos(x), math.sin(x)
    # h⁽ᵐ⁾ = ωᵐ cos(ωt + φ + mπ/2): ωᵐ times cos, −sin, −cos, sin, cos of ωt + φ (as the
    # vectorised path forms them)
    h0 = w0 * C
    h1 = -(w1 * S)
    h2 = -(w2 * C)
    h3 = w3 * S
    h4 = w4 * C
    return (
        A * (r0 * h0) + c,
        A * (r0 * h1 + r1 * h0),
        A * ((r0 * h2 + 2 * r1 * h1) + r2 * h0),
        A * (((r0 * h3 + 3 * r1 * h2) + 3 * r2 * h1) + r3 * h0),
        A * ((((r0 * h4 + 4 * r1 * h3) + 6 * r2 * h2) + 4 * r3 * h1) + r4 * h0),
    )


def paper_trajectory() -> RampedHarmonic:
    """The paper's ``p_d(t) = [2(1−e^−t) cos(2πt/8), 0.5(1−e^−t) sin(2πt/8), 1]`` (Section V)."""
    w = 2.0 * math.pi / 8.0
    return RampedHarmonic(
        offset=(0.0, 0.0, 1.0),
        amplitude=(2.0, 0.5, 0.0),
        omega=(w, w, 0.0),
        phase=(0.0, -math.pi / 2, 0.0),
        ramp_s=1.0,
    )


def circle(
    radius_m: float = 1.0, period_s: float = 10.0, altitude_m: float = 1.0, ramp_s: float = 1.0
) -> RampedHarmonic:
    """A horizontal circle about ``(0, 0, altitude)``, counter-clockwise seen from above."""
    if not (radius_m > 0 and period_s > 0):
        raise ConfigError(f"circle needs radius > 0 and period > 0, got {radius_m}, {period_s}")
    w = 2.0 * math.pi / period_s
    return RampedHarmonic(
        offset=(0.0, 0.0, altitude_m),
        amplitude=(radius_m, radius_m, 0.0),
        omega=(w, w, 0.0),
        phase=(0.0, -math.pi / 2, 0.0),
        ramp_s=ramp_s,
    )


def lissajous(
    size_m: tuple[float, float] = (1.0, 0.5),
    period_s: float = 12.0,
    altitude_m: float = 1.0,
    ramp_s: float = 1.0,
) -> RampedHarmonic:
    """A figure-eight ``x = a sin(ωt)``, ``y = b sin(2ωt)`` at a fixed altitude."""
    if not (period_s > 0 and size_m[0] >= 0 and size_m[1] >= 0):
        raise ConfigError(f"lissajous needs period > 0 and sizes ≥ 0, got {size_m}, {period_s}")
    w = 2.0 * math.pi / period_s
    return RampedHarmonic(
        offset=(0.0, 0.0, altitude_m),
        amplitude=(size_m[0], size_m[1], 0.0),
        omega=(w, 2.0 * w, 0.0),
        phase=(-math.pi / 2, -math.pi / 2, 0.0),
        ramp_s=ramp_s,
    )


#: Degree of the waypoint spline: 9, so that velocity..snap are zero at both ends (4 conditions
#: each) and the route, held still before and after, is C⁴ everywhere.
_WAYPOINT_DEGREE = 9


@dataclass(frozen=True)
class WaypointRoute:
    """A smooth rest-to-rest route through waypoints (m, z-up), C⁴ everywhere.

    One degree-9 interpolating spline per axis with zero velocity, acceleration, jerk and snap at
    both ends: among C⁴ curves through the waypoints at these times it minimises ``∫‖p⁽⁵⁾‖²``
    (the odd-degree variational spline; a minimum-snap route of degree 7 would leave a snap jump
    at the ends). Segment times follow distance at ``speed_m_s`` (each at least ``min_segment_s``).
    Before the start and after the end the route holds the first/last waypoint.
    """

    waypoints: ArrayLike
    speed_m_s: float = 0.5
    min_segment_s: float = 2.0
    t_start_s: float = 0.0
    _splines: tuple[BSpline, ...] = field(init=False, repr=False, compare=False)
    _knots: Array = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        pts = np.asarray(self.waypoints, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] < 2:
            raise ConfigError(
                f"waypoints must be at least two rows of x, y, z; got shape {pts.shape}"
            )
        if not np.all(np.isfinite(pts)):
            raise ConfigError("waypoints must be finite")
        if not (self.speed_m_s > 0 and self.min_segment_s > 0):
            raise ConfigError("waypoint speed and minimum segment time must be > 0")
        seg = np.maximum(
            np.linalg.norm(np.diff(pts, axis=0), axis=1) / self.speed_m_s, self.min_segment_s
        )
        knots = self.t_start_s + np.concatenate([[0.0], np.cumsum(seg)])
        bc = [(k, np.zeros(3)) for k in range(1, 5)]
        spline = make_interp_spline(knots, pts, k=_WAYPOINT_DEGREE, bc_type=(bc, bc))
        object.__setattr__(
            self, "_splines", tuple([spline] + [spline.derivative(k) for k in range(1, 5)])
        )
        object.__setattr__(self, "_knots", knots)

    @property
    def duration_s(self) -> float:
        """Time from the first to the last waypoint."""
        return float(self._knots[-1] - self._knots[0])

    @property
    def times_s(self) -> Array:
        """The time at which each waypoint is passed."""
        return self._knots.copy()

    def sample(self, t_s: ArrayLike) -> Reference:
        """Spline value and derivatives; held constant outside the route's time span."""
        t, scalar = _times(t_s)
        tc = np.clip(t, self._knots[0], self._knots[-1])
        outside = (t != tc)[:, None]
        d = np.stack([s(tc) for s in self._splines])
        d[1:] = np.where(outside, 0.0, d[1:])
        return _pack(d, scalar)


def load_waypoints(path: str) -> Array:
    """Waypoints from a text file: ``x y z`` or ``x, y, z`` per line (m, z-up); ``#`` comments."""
    rows: list[list[float]] = []
    with open(path, encoding="utf-8") as fh:
        for lineno, line in enumerate(fh, 1):
            text = line.split("#", 1)[0].replace(",", " ").split()
            if not text:
                continue
            try:
                row = [float(x) for x in text]
            except ValueError as exc:
                raise ConfigError(f"{path}:{lineno}: not a number in {line.strip()!r}") from exc
            if len(row) != 3:
                raise ConfigError(f"{path}:{lineno}: expected 3 numbers x y z, got {len(row)}")
            rows.append(row)
    if len(rows) < 2:
        raise ConfigError(f"{path}: need at least two waypoints, found {len(rows)}")
    return np.array(rows)
