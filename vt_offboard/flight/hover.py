"""The hover-thrust filter (:class:`HoverThrustKF`): the thrust model ``f = θ u`` from the
accelerometer along the thrust axis, so that ``thrust_norm = T / θ``.

SI (m/s², normalised thrust); pure (the time step is handed in)."""

from __future__ import annotations


class HoverThrustKF:
    """The thrust model from the IMU: a scalar Kalman filter on ``f = θ u``.

    ``f`` is the specific force along the thrust axis (m/s², what the accelerometer measures),
    ``u`` the normalised thrust producing it, ``θ`` (m/s² per unit thrust) the unknown, a random
    walk. The hover thrust is ``g / θ``. As PX4's ``mc_hover_thrust_estimator`` (a Kalman filter
    on the vertical acceleration, ``a = g (u / h − 1)``, with an innovation gate), but on the
    measured specific force along the thrust axis, which is linear in ``θ``: no linearisation,
    and independent of the vehicle's vertical acceleration and of the estimate's velocity.
    """

    def __init__(self, hover: float, g: float, drift_per_s: float, noise_m_s2: float) -> None:
        self.g = g
        self.theta = g / hover
        self.P = (0.1 * self.theta) ** 2  # 10 % uncertainty on the parameter's value at the start
        self.q = (drift_per_s * self.theta) ** 2  # per second
        self.R = noise_m_s2**2
        self.rejected = 0

    @property
    def hover(self) -> float:
        """Normalised hover thrust at ``g``."""
        return self.g / self.theta

    def update(self, dt: float, u: float, f: float) -> None:
        """Predict over ``dt`` and take one accelerometer sample ``f`` made at thrust ``u``."""
        self.P += self.q * dt
        S = u * u * self.P + self.R
        innov = f - self.theta * u
        if innov * innov > 25.0 * S:  # a 5σ outlier (a bump, a landing): not the thrust model
            self.rejected += 1
            return
        K = self.P * u / S
        self.theta += K * innov
        self.P *= 1.0 - K * u
