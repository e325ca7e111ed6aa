"""The disturbance observer (:class:`DisturbanceObserver`): velocity and the unmodelled
acceleration ``ŵ`` from the estimated position, with ``ŵ``'s first two derivatives, for the
law's ``g(t)`` (a flight extension: deviation from the paper, :mod:`vt_offboard.flight.law`),
and the bounds it guarantees (:func:`observer_bounds`).

ENU, SI; pure (the time step is handed in)."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vt_offboard.errors import InvalidStateError
from vt_offboard.frames import Vec3, floats3

Array = NDArray[np.float64]

#: the longest Euler sub-step (s); shorter still when ``τ`` is (the bounds need ``h ≤ τ``)
MAX_SUBSTEP_S = 0.01


class ObserverBounds(NamedTuple):
    """What :class:`DisturbanceObserver` guarantees, per axis group ``(xy, z)``: ``|ŵ_i| ≤ w``
    (m/s²), ``|ŵ̇_i| ≤ w_dot`` (m/s³), ``|ŵ̈_i| ≤ w_ddot`` (m/s⁴), for every axis ``i`` and
    every time (:func:`observer_bounds`). All zero: no observer."""

    w: tuple[float, float]
    w_dot: tuple[float, float]
    w_ddot: tuple[float, float]


#: no observer: ``ŵ ≡ 0``
NO_OBSERVER = ObserverBounds((0.0, 0.0), (0.0, 0.0), (0.0, 0.0))


def observer_bounds(bound: tuple[float, float], tau_s: float) -> ObserverBounds:
    """The bounds of ``ŵ``, ``ŵ̇``, ``ŵ̈`` for the clamp ``b = bound`` (xy, z; m/s²) and the
    smoothing stages ``τ = tau_s`` (s): ``b``, ``2b/τ``, ``4b/τ²`` (:class:`DisturbanceObserver`
    says why)."""
    bxy, bz = float(bound[0]), float(bound[1])
    t2 = tau_s * tau_s
    return ObserverBounds(
        (bxy, bz), (2.0 * bxy / tau_s, 2.0 * bz / tau_s), (4.0 * bxy / t2, 4.0 * bz / t2)
    )


class DisturbanceObserver:
    """Velocity and disturbance from the estimated position: ``p̈_Q = a_model + w``, ENU.

    The autopilot's position is the measurement; the model's acceleration ``a_model = T n −
    g e3 − k_d v`` (the thrust along the measured attitude) the prediction. A third-order
    Luenberger observer (triple pole at ``−ω``: ``l1 = 3ω``, ``l2 = 3ω²``, ``l3 = ω³``):

        e = p_Q − p̂,   p̂̇ = v̂ + l1 e,   v̂̇ = a_model(v̂) + z1 + l2 e,   ż1 = l3 e   (|z1_i| ≤ b_i)
        ż2 = (z1 − z2) / τ,   ż3 = (z2 − z3) / τ,   ŵ = z3

    ``v̂`` is a velocity consistent with the estimated position (PX4 SIH's EKF2 velocity is not:
    in a hover its slow 0.1–0.3 m/s errors are as large as the motion itself, while the
    position follows GPS), and ``ŵ̇ = (z2 − z3)/τ``, ``ŵ̈ = (z1 − 2 z2 + z3)/τ²`` come from the
    filter state alone. Deviation from the paper: its ``g(t)`` is known; here part of it is
    estimated, and the law's ``g(t) = g e3 + p̈_d + k_d ṗ_d − ŵ`` (:mod:`~vt_offboard.flight.law`)
    depends on the state through the filter.

    **The assumption, in the paper's terms.** Assumption (2) asks of ``g(t)``: C², bounded, with
    bounded ``ġ`` and ``g̈``, inside the box ``B(g e3, r)``, and (9) asks ``u∞_z < g − r_z``.
    The observer's part of ``g`` satisfies, per axis ``i`` (``b = (b_xy, b_xy, b_z)``, the
    setting ``disturbance_max``; ``τ = disturbance_tau_s``), at every time:

        |ŵ_i| ≤ b_i,   |ŵ̇_i| ≤ 2 b_i / τ,   |ŵ̈_i| ≤ 4 b_i / τ²        (:func:`observer_bounds`)

    so ``g`` is in ``B(g e3, r)`` whenever the route's own part is in ``B(g e3, r − b)``
    (per axis: ``|p̈_d,i + k_d ṗ_d,i| + b_i ≤ r_i``), and ``ġ``, ``g̈`` are bounded by the
    route's plus ``2b/τ``, ``4b/τ²``. Then (9) and Proposition 2's cone ``α⋆`` hold with the
    law's declared ``r`` (:mod:`vt_offboard.preflight` checks the route against ``r − b`` and
    reports the ``α⋆`` of the box actually needed).

    **Why the bounds hold, and why ŵ̇, ŵ̈ are exact** (enforced here, where ``ŵ`` is formed):

    - the integrator ``z1`` is clamped to ``[−b_i, b_i]`` on every sub-step (a clamp, not a
      saturation of the output: the anti-windup of the integral action);
    - each Euler sub-step ``h`` is at most ``τ`` (and :data:`MAX_SUBSTEP_S`), so
      ``z2 ← (1 − h/τ) z2 + (h/τ) z1`` and ``z3 ← (1 − h/τ) z3 + (h/τ) z2`` are convex
      combinations: starting from 0 (:meth:`reset`), ``|z1_i|, |z2_i|, |z3_i| ≤ b_i`` for ever,
      whence ``|z2 − z3| ≤ 2b`` and ``|z1 − 2 z2 + z3| ≤ 4b``: the bounds above;
    - the clamp acts two filter stages upstream of ``ŵ``: ``z1`` is continuous (an integral,
      projected), so ``ŵ = z3`` is C² and its derivatives are ``ż3 = (z2 − z3)/τ`` and
      ``z̈3 = (ż2 − ż3)/τ = (z1 − 2 z2 + z3)/τ²`` for the saturated ``z1``, the signal that is
      actually filtered: ``ŵ`` saturates smoothly (no kink reaches it) and ``ŵ̇``, ``ŵ̈`` are its
      exact derivatives, not approximations. In the discrete filter the same holds per sub-step,
      ``ŵ(t + h) − ŵ(t) = h ŵ̇(t)`` and ``ŵ̇(t + h) − ŵ̇(t) = h ŵ̈(t)``, to rounding.

    A non-finite measurement or time step raises :class:`~vt_offboard.errors.InvalidStateError`
    and leaves the state as it was (a NaN would otherwise pass the clamp and stay).
    """

    def __init__(
        self, bandwidth: float, tau_s: float, bound: tuple[float, float], drag_per_mass: float
    ) -> None:
        if not (math.isfinite(bandwidth) and bandwidth > 0):
            raise ValueError(f"observer bandwidth must be finite and > 0 rad/s, got {bandwidth}")
        if not (math.isfinite(tau_s) and tau_s > 0):
            raise ValueError(f"observer smoothing τ must be finite and > 0 s, got {tau_s}")
        if not all(math.isfinite(b) and b >= 0 for b in bound) or len(bound) != 2:
            raise ValueError(f"observer bound (xy, z) must be finite and ≥ 0 m/s², got {bound}")
        w = bandwidth
        self.l1, self.l2, self.l3, self.tau = 3.0 * w, 3.0 * w * w, w**3, tau_s
        self.kd = drag_per_mass
        self.bound = (float(bound[0]), float(bound[0]), float(bound[1]))
        self.bounds = observer_bounds(bound, tau_s)
        self._h_max = min(MAX_SUBSTEP_S, tau_s)
        # the state as float 3-tuples (one filter step is a few dozen scalar operations, where
        # small numpy arrays cost more than the arithmetic)
        self._p: Vec3 | None = None
        self._v: Vec3 = (0.0, 0.0, 0.0)
        self._z: tuple[Vec3, Vec3, Vec3] = ((0.0, 0.0, 0.0),) * 3  # rows z1, z2, z3

    @property
    def p_hat(self) -> Array | None:
        """``p̂`` (m, ENU), None before the first update."""
        return None if self._p is None else np.array(self._p)

    @property
    def v_hat(self) -> Array:
        """``v̂`` (m/s, ENU)."""
        return np.array(self._v)

    @property
    def v_floats(self) -> Vec3:
        """``v̂`` as floats."""
        return self._v

    @property
    def started(self) -> bool:
        """Whether the observer has a state (after the first update or reset)."""
        return self._p is not None

    def reset(self, p_meas: ArrayLike, v_meas: ArrayLike) -> None:
        """Start again from the measured position and velocity (m, m/s, ENU): ``ŵ = 0``."""
        p, v = floats3(p_meas), floats3(v_meas)
        if not math.isfinite(p[0] + p[1] + p[2] + v[0] + v[1] + v[2]):
            raise InvalidStateError(f"observer reset on a non-finite state: p {p}, v {v}")
        self._p, self._v = p, v
        self._z = ((0.0, 0.0, 0.0),) * 3

    def clear(self) -> None:
        """Forget the state (not :attr:`started`): the next update starts from the measurement."""
        self._p = None
        self._v = (0.0, 0.0, 0.0)
        self._z = ((0.0, 0.0, 0.0),) * 3

    def update(self, dt: float, p_meas: ArrayLike, thrust_accel: ArrayLike, g0: float) -> None:
        """Advance by ``dt`` s (Euler sub-steps of ≤ min(10 ms, τ)) with the measured position
        and the thrust acceleration ``T n`` (m/s², ENU), both held over the interval."""
        pm, ta = floats3(p_meas), floats3(thrust_accel)
        if not (
            math.isfinite(dt + pm[0] + pm[1] + pm[2] + ta[0] + ta[1] + ta[2] + self.kd) and dt >= 0
        ):
            raise InvalidStateError(
                f"observer update with a non-finite input: dt {dt}, p {pm}, T n {ta}, k_d {self.kd}"
            )
        if self._p is None:
            self.reset(pm, (0.0, 0.0, 0.0))
            return
        # 1e-6 of slack: a sample period of 0.01 s arrives as 0.010000000000000009 or
        # 0.009999999999999995 after t − t_prev, and must not flip between 1 and 2 sub-steps
        steps = max(1, math.ceil(dt / self._h_max - 1e-6))
        h = dt / steps
        if h > self.tau:  # (the slack above: at most 1e-6 of h_max, only when h_max is τ)
            steps += 1
            h = dt / steps
        gvec = (0.0, 0.0, g0)
        l1, l2, hl3, kd, tau = self.l1, self.l2, h * self.l3, self.kd, self.tau
        p, v = self._p, self._v
        z1, z2, z3 = self._z
        b = self.bound
        for _ in range(steps):
            np_: list[float] = []
            nv: list[float] = []
            n1: list[float] = []
            n2: list[float] = []
            n3: list[float] = []
            for i in range(3):
                e = pm[i] - p[i]
                a = ta[i] - gvec[i] - kd * v[i]
                np_.append(p[i] + h * (v[i] + l1 * e))
                nv.append(v[i] + h * (a + z1[i] + l2 * e))
                n1.append(min(max(z1[i] + hl3 * e, -b[i]), b[i]))
                n2.append(z2[i] + h * (z1[i] - z2[i]) / tau)
                n3.append(z3[i] + h * (z2[i] - z3[i]) / tau)
            p, v = (np_[0], np_[1], np_[2]), (nv[0], nv[1], nv[2])
            z1, z2, z3 = (n1[0], n1[1], n1[2]), (n2[0], n2[1], n2[2]), (n3[0], n3[1], n3[2])
        self._p, self._v = p, v
        self._z = (z1, z2, z3)

    def value_floats(self) -> tuple[Vec3, Vec3, Vec3]:
        """:meth:`value` as float 3-tuples."""
        z1, z2, z3 = self._z
        tau, tau2 = self.tau, self.tau**2
        return (
            z3,
            ((z2[0] - z3[0]) / tau, (z2[1] - z3[1]) / tau, (z2[2] - z3[2]) / tau),
            (
                (z1[0] - 2.0 * z2[0] + z3[0]) / tau2,
                (z1[1] - 2.0 * z2[1] + z3[1]) / tau2,
                (z1[2] - 2.0 * z2[2] + z3[2]) / tau2,
            ),
        )

    def value(self) -> tuple[Array, Array, Array]:
        """``(ŵ, ŵ̇, ŵ̈)`` (m/s², m/s³, m/s⁴)."""
        w, wd, wdd = self.value_floats()
        return np.array(w), np.array(wd), np.array(wdd)
