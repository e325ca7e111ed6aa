"""How a flight joins its route (:class:`StartSegment`): a C⁴ transfer from where the vehicle
stands to the route's first point, then a gentle start along the route on a warped clock.

Pure: the reference relative to the anchor, before rotation (:class:`~vt_offboard.flight.law
.FlightLaw` anchors and rotates it); times are seconds after the anchor (the autopilot's clock).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable

import numpy as np

from vt_offboard.frames import floats3
from vt_offboard.trajectory import Reference, ReferenceFloats, Trajectory, sample_floats

_SMOOTH = (126.0, -420.0, 540.0, -315.0, 70.0)  # s(x) = Σ c_k x^(k+5): s⁽¹⁻⁴⁾ = 0 at 0 and 1


#: the coefficients of s⁽ᵒʳᵈᵉʳ⁾: (c_k (k+5)!/(k+5−order)!, power) for each term
_SMOOTH_DERIV = tuple(
    tuple(
        (c * math.perm(k + 5, order), k + 5 - order)
        for k, c in enumerate(_SMOOTH)
        if k + 5 >= order
    )
    for order in range(5)
)


def _smoothstep(x: float, order: int) -> float:
    """The ``order``-th derivative (in x) of the degree-9 smoothstep, for x ∈ [0, 1]."""
    total = 0.0
    for coef, power in _SMOOTH_DERIV[order]:
        total += coef * x**power
    return total


def _smoothstep_integral(x: float) -> float:
    """``∫₀ˣ s``."""
    return sum(c * x ** (k + 6) / (k + 6) for k, c in enumerate(_SMOOTH))


class StartSegment:
    """How a flight joins its route: a transfer, then a gentle start along the route.

    1. ``transfer_s``: rest-to-rest from the anchor to the route's first point ``p_d(0)``,
       ``p = s(t/T) p_d(0)`` with the degree-9 smoothstep ``s`` (velocity..snap zero at both ends).
    2. ``ramp_s``: the route itself, on a warped clock ``σ(t)`` whose rate ``σ̇`` rises from 0 to 1
       as ``s``: the vehicle starts at rest at ``p_d(0)`` and follows the route's path while it
       speeds up (a route such as the paper's, with ``ṗ_d(0) = [2, 0, 0]``, never asks for a jump
       in velocity, which ``ω^cl`` would turn into a burst of body rate). Derivatives of
       ``p_d(σ(t))`` by Faà di Bruno's formula, to the 4th.

    Both joins are C⁴. After them the route runs on ``σ = t − transfer_s − ramp_s + σ(ramp_s)``.
    """

    def __init__(self, traj: Trajectory, transfer_s: float, ramp_s: float) -> None:
        self.traj = traj
        self.T1 = transfer_s
        self.T2 = ramp_s
        self.p0 = traj.sample(0.0).position
        self._p0 = floats3(self.p0)
        fast = getattr(traj, "sample_floats", None)
        self._route_floats: Callable[[float], ReferenceFloats] = (
            fast if fast is not None else functools.partial(sample_floats, traj)
        )
        self.sigma_end = ramp_s * _smoothstep_integral(1.0) if ramp_s > 0 else 0.0

    def route_time(self, t_s: float) -> float:
        """``σ``: where on the route the reference is, ``t_s`` after the anchor."""
        t = t_s - self.T1
        if t <= 0:
            return 0.0
        if t < self.T2:
            return self.T2 * _smoothstep_integral(t / self.T2)
        return self.sigma_end + (t - self.T2)

    def sample(self, t_s: float) -> Reference:
        """The reference ``t_s`` after the anchor (relative to it, before rotation)."""
        return Reference(*(np.array(v) for v in self.sample_floats(t_s)))

    def sample_floats(self, t_s: float) -> ReferenceFloats:
        """:meth:`sample` as float 3-tuples (the control loop's path)."""
        if t_s < self.T1:
            x = max(t_s, 0.0) / self.T1
            p0, p1, p2 = self._p0
            out = []
            for d in range(5):
                f = _smoothstep(x, d) / self.T1**d
                out.append((p0 * f, p1 * f, p2 * f))
            return out[0], out[1], out[2], out[3], out[4]
        t = t_s - self.T1
        if t >= self.T2:
            return self._route_floats(self.sigma_end + (t - self.T2))  # route_time(t_s)
        x = t / self.T2
        s1 = self.T2 * _smoothstep_integral(x)
        # σ⁽ᵏ⁾ = s⁽ᵏ⁻¹⁾(x) / T2^(k−1) for k ≥ 1
        d1, d2, d3, d4 = (_smoothstep(x, k - 1) / self.T2 ** (k - 1) for k in range(1, 5))
        f0, f1, f2, f3, f4 = self._route_floats(s1)
        # Faà di Bruno, per component
        c1, c2, c3 = d1**2, d1**3, d1**4
        vel = tuple(a * d1 for a in f1)
        acc = tuple(b * c1 + a * d2 for a, b in zip(f1, f2, strict=True))
        jerk = tuple(c * c2 + 3 * b * d1 * d2 + a * d3 for a, b, c in zip(f1, f2, f3, strict=True))
        snap = tuple(
            e * c3 + 6 * c * d1**2 * d2 + b * (4 * d1 * d3 + 3 * d2**2) + a * d4
            for a, b, c, e in zip(f1, f2, f3, f4, strict=True)
        )
        return f0, vel, acc, jerk, snap  # type: ignore[return-value]
