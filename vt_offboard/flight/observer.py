"""The disturbance observer (:class:`DisturbanceObserver`): velocity and the unmodelled
acceleration ``ŵ`` from the estimated position, with ``ŵ``'s first two derivatives, for the
law's ``g(t)`` (a flight extension: deviation from the paper, :mod:`vt_offboard.flight.law`).

ENU, SI; pure (the time step is handed in)."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vt_offboard.frames import Vec3, floats3

Array = NDArray[np.float64]


class DisturbanceObserver:
    """Velocity and disturbance from the estimated position: ``p̈_Q = a_model + w``, ENU.

    The autopilot's position is the measurement; the model's acceleration ``a_model = T n −
    g e3 − k_d v`` (the thrust along the measured attitude) the prediction. A third-order
    Luenberger observer (triple pole at ``−ω``: ``l1 = 3ω``, ``l2 = 3ω²``, ``l3 = ω³``):

        e = p_Q − p̂,   p̂̇ = v̂ + l1 e,   v̂̇ = a_model(v̂) + z1 + l2 e,   ż1 = l3 e   (z1 bounded)
        ż2 = (z1 − z2) / τ,   ż3 = (z2 − z3) / τ,   ŵ = z3

    ``v̂`` is a velocity consistent with the estimated position (PX4 SIH's EKF2 velocity is not:
    in a hover its slow 0.1–0.3 m/s errors are as large as the motion itself, while the
    position follows GPS), and ``ŵ̇ = (z2 − z3)/τ``, ``ŵ̈ = (z1 − 2 z2 + z3)/τ²`` come from the
    filter state alone: ``ŵ`` is C² and these are its exact derivatives along the filter's flow.
    Deviation from the paper: its ``g(t)`` is known; here part of it is estimated.
    """

    def __init__(
        self, bandwidth: float, tau_s: float, bound: tuple[float, float], drag_per_mass: float
    ) -> None:
        w = bandwidth
        self.l1, self.l2, self.l3, self.tau = 3.0 * w, 3.0 * w * w, w**3, tau_s
        self.kd = drag_per_mass
        self.bound = (float(bound[0]), float(bound[0]), float(bound[1]))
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
        """Start again (on the ground, where contact forces act): ``ŵ = 0``."""
        self._p = floats3(p_meas)
        self._v = floats3(v_meas)
        self._z = ((0.0, 0.0, 0.0),) * 3

    def update(self, dt: float, p_meas: ArrayLike, thrust_accel: ArrayLike, g0: float) -> None:
        """Advance by ``dt`` s (Euler sub-steps of ≤ 10 ms) with the measured position and the
        thrust acceleration ``T n`` (m/s², ENU), both held over the interval."""
        if self._p is None:
            self.reset(p_meas, (0.0, 0.0, 0.0))
            return
        # 1e-6 of slack: a sample period of 0.01 s arrives as 0.010000000000000009 or
        # 0.009999999999999995 after t − t_prev, and must not flip between 1 and 2 sub-steps
        steps = max(1, math.ceil(dt / 0.01 - 1e-6))
        h = dt / steps
        pm, ta = floats3(p_meas), floats3(thrust_accel)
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
