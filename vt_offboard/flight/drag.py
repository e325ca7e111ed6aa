"""The in-flight drag estimate (:class:`DragEstimator`): the linear drag per unit mass from the
IMU across the thrust axis, with its first two derivatives, for the law's ``g(t)`` (a flight
extension: deviation from the paper, :mod:`vt_offboard.flight.law`).

Body FLU axes, SI; pure (the time step is handed in)."""

from __future__ import annotations

import math


class DragEstimator:
    """The linear drag per unit mass ``k_d`` from the IMU, across the thrust axis.

    The accelerometer reads the specific force: the thrust, along the body z axis, plus the
    aerodynamic forces. Across the thrust axis (body x and y, FLU) the thrust drops out, and the
    model ``v̇_Q = T n − g e3 − k_d v_Q + w`` leaves

        f_xy = −k_d v_xy + c_xy        (body axes; v_xy = (Rᵀ v_Q)_xy)

    linear in ``θ = (k_d, c_x, c_y)``: neither the thrust model (the hover thrust) nor the
    vehicle's acceleration enters, only the IMU, the attitude and the velocity. ``c`` takes what
    is constant in the body frame (an accelerometer's bias, a steady wind ``k_d v_wind`` while
    the heading is held) so that it is not read as drag. A Kalman filter on ``θ`` (a random walk,
    ``drift_per_s`` per √s for ``k_d``), two scalar updates per IMU sample with a 5σ gate as
    :class:`HoverThrustKF`'s, and the projection ``k_d ∈ [0, k_max]``. A hover (``v ≈ 0``) tells
    nothing of ``k_d``: the estimate then holds, and its variance grows back towards the
    prior's, never past it.

    The law needs ``k̂_d`` and its first two derivatives (``g(t)`` carries ``k̂_d ṗ_d``): the
    filter's estimate goes through three first-order stages of ``τ``,
    ``ṡ1 = (k_KF − s1)/τ``, ``ṡ2 = (s1 − s2)/τ``, ``ṡ3 = (s2 − s3)/τ``, and

        k̂_d = s3,   k̂̇_d = (s2 − s3)/τ,   k̂̈_d = (s1 − 2 s2 + s3)/τ²

    exactly, along the stages' flow: ``s1`` is continuous, so ``k̂_d`` is C², it stays in
    ``[0, k_max]`` (convex combinations of values there), and ``|k̂̇_d| ≤ k_max/τ``,
    ``|k̂̈_d| ≤ 2 k_max/τ²``.
    Deviation from the paper: its ``g(t)`` is known; here part of it is estimated.
    """

    def __init__(
        self,
        k0: float,
        k_max: float,
        tau_s: float,
        drift_per_s: float,
        noise_m_s2: float,
    ) -> None:
        self.k_max = k_max
        self.tau = tau_s
        # θ = (k_d, c_x, c_y) and its covariance; the prior: k_d ~ k0 ± k_max/2, c ~ 0 ± 0.5 m/s²
        self.theta = [min(max(k0, 0.0), k_max), 0.0, 0.0]
        self.p_k_max = (0.5 * k_max) ** 2
        self.P = [[self.p_k_max, 0.0, 0.0], [0.0, 0.25, 0.0], [0.0, 0.0, 0.25]]
        self.q = (drift_per_s**2, _BIAS_DRIFT_M_S2**2, _BIAS_DRIFT_M_S2**2)  # per second
        self.R = noise_m_s2**2
        self.rejected = 0
        self._s = (self.theta[0],) * 3  # s1, s2, s3

    @property
    def k_filter(self) -> float:
        """The filter's ``k_d`` (1/s), before the smoothing stages."""
        return self.theta[0]

    def update(
        self,
        dt: float,
        f_xy: tuple[float, float],
        v_xy: tuple[float, float],
        moving: bool = True,
    ) -> None:
        """Predict over ``dt`` s and take one IMU sample: the specific force across the thrust
        axis ``f_xy`` (m/s², body x and y, FLU) at the velocity ``v_xy`` (m/s, the same axes).
        ``moving`` False (the reference is about still): the sample speaks of ``c`` alone, as
        ``f = c`` (what little drag there is, ``k_d v``, is taken as noise). A slow vehicle's
        velocity is mostly the estimate's own error (EKF2 in SIH: 0.1–0.3 m/s), which would pull
        a regression on it towards 0 (measured in hovers: 1.0 read 0.8, 0.46 read 0.3)."""
        P = self.P
        for i in range(3):
            P[i][i] += self.q[i] * dt
        if P[0][0] > self.p_k_max:  # never less certain than the prior (D P D: still a covariance)
            r = math.sqrt(self.p_k_max / P[0][0])
            P[0][0] = self.p_k_max
            P[0][1] *= r
            P[0][2] *= r
            P[1][0], P[2][0] = P[0][1], P[0][2]
        self._measure(-v_xy[0] if moving else 0.0, 1, f_xy[0])
        self._measure(-v_xy[1] if moving else 0.0, 2, f_xy[1])
        th = self.theta
        th[0] = min(max(th[0], 0.0), self.k_max)  # the projection onto [0, k_max]

    def _measure(self, h0: float, j: int, y: float) -> None:
        """One scalar measurement ``y = h0 k_d + c_j`` (``H = (h0, e_j)``)."""
        P, th = self.P, self.theta
        ph = [h0 * P[i][0] + P[i][j] for i in range(3)]  # P Hᵀ
        S = h0 * ph[0] + ph[j] + self.R
        innov = y - (h0 * th[0] + th[j])
        if not innov * innov <= 25.0 * S:  # a 5σ outlier (a bump, a gust) or NaN: not the drag
            self.rejected += 1
            return
        for i in range(3):
            th[i] += ph[i] / S * innov
            for m in range(3):
                P[i][m] -= ph[i] * ph[m] / S

    def advance(self, dt: float) -> None:
        """Move the smoothing stages on by ``dt`` s towards the filter's estimate (Euler
        sub-steps of ≤ 10 ms, as :class:`DisturbanceObserver`'s)."""
        if dt <= 0:
            return
        steps = max(1, math.ceil(dt / 0.01 - 1e-6))
        a = dt / steps / self.tau
        k = self.theta[0]
        s1, s2, s3 = self._s
        for _ in range(steps):
            s1, s2, s3 = s1 + a * (k - s1), s2 + a * (s1 - s2), s3 + a * (s2 - s3)
        self._s = (s1, s2, s3)

    def value(self) -> tuple[float, float, float]:
        """``(k̂_d, k̂̇_d, k̂̈_d)`` (1/s, 1/s², 1/s³)."""
        s1, s2, s3 = self._s
        tau = self.tau
        return s3, (s2 - s3) / tau, (s1 - 2.0 * s2 + s3) / (tau * tau)


#: how fast an accelerometer's bias (or a steady wind's push) may drift (m/s² per √s)
_BIAS_DRIFT_M_S2 = 0.01
