"""The world around the vehicle: wind (a mean plus Gauss–Markov gusts, NED) and the optional
white noise on the telemetry (on what is reported, never on the physics).

One seeded random stream serves both, in simulated-step order, so that a run is a function of the
seed: the gusts draw three normals per physics step, the noise twelve per noisy message.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

from sitl_mock.dynamics import BodyState, euler_from_q, q_from_euler

Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class WindConfig:
    """Mean wind (NED, m/s) plus gusts: a first-order Gauss–Markov process per axis."""

    mean_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gust_std_m_s: float = 0.0
    gust_tau_s: float = 2.0

    @property
    def windy(self) -> bool:
        """Any wind at all (it acts through the vehicle's linear drag)."""
        return any(abs(c) > 0 for c in self.mean_ned) or self.gust_std_m_s > 0


@dataclass(frozen=True, slots=True)
class NoiseConfig:
    """Gaussian noise on the telemetry (not on the physics); standard deviations in SI."""

    attitude_rad: float = 0.0
    rates_rad_s: float = 0.0
    position_m: float = 0.0
    velocity_m_s: float = 0.0

    @property
    def silent(self) -> bool:
        """No noise at all."""
        return self.attitude_rad == self.rates_rad_s == self.position_m == self.velocity_m_s == 0


class Environment:
    """Wind and telemetry noise from one seeded random stream (see the module docstring)."""

    def __init__(self, wind: WindConfig, noise: NoiseConfig, seed: int) -> None:
        self.wind_cfg = wind
        self.noise_cfg = noise
        self.seed = seed
        self.noisy = not noise.silent
        self.restart()

    def restart(self) -> None:
        """The random processes start afresh from the seed (boot, lockstep engagement)."""
        self.rng = random.Random(self.seed)
        self.gust = [0.0, 0.0, 0.0]
        w = self.wind_cfg
        m = w.mean_ned  # + 0.0: the sum the gusts' path makes (-0.0 stays out of the physics)
        #: the constant wind without gusts (what :meth:`wind` returns then), None with gusts
        self.calm: Vec3 | None = (
            None if w.gust_std_m_s > 0 else (m[0] + 0.0, m[1] + 0.0, m[2] + 0.0)
        )

    def wind(self, dt_s: float) -> Vec3:
        """The wind (NED, m/s) over the next step of ``dt_s``."""
        if self.calm is not None:
            return self.calm
        w = self.wind_cfg
        a = math.exp(-dt_s / w.gust_tau_s)
        k = w.gust_std_m_s * math.sqrt(1 - a * a)
        gauss = self.rng.gauss
        self.gust = g = [a * g + k * gauss(0.0, 1.0) for g in self.gust]
        m = w.mean_ned
        return (m[0] + g[0], m[1] + g[1], m[2] + g[2])

    def add_noise(self, s: BodyState) -> BodyState:
        """``s`` with white noise on position, velocity, attitude (as Euler angles) and rates."""
        n = self.noise_cfg
        g = self.rng.gauss
        r, p, y = euler_from_q(s.q_wxyz)
        return BodyState(
            tuple(c + g(0, n.position_m) for c in s.position_ned),  # type: ignore[arg-type]
            tuple(c + g(0, n.velocity_m_s) for c in s.velocity_ned),  # type: ignore[arg-type]
            q_from_euler(
                r + g(0, n.attitude_rad), p + g(0, n.attitude_rad), y + g(0, n.attitude_rad)
            ),
            tuple(c + g(0, n.rates_rad_s) for c in s.rates_frd),  # type: ignore[arg-type]
            s.rotor_speed,
            s.accel_frd,
            s.on_ground,
        )
