"""The estimate the mock reports instead of the truth: a model of EKF2's errors on PX4 SIH.

PX4 does not send the simulator's truth: it sends EKF2's estimate from simulated GPS (8 Hz,
0.2 m / 0.5 m white noise in SIH), baro, magnetometer and IMU. Measured on PX4 v1.16 SIH in a
hover (``../shared/peers/px4-sitl/README.md``): the estimate wandered up to ~0.5 m horizontally
and ~0.7 m vertically from the truth, attitude within ~1–2°, velocity with slow 0.1–0.3 m/s
errors, the true yaw up to 8° from the estimated one. This module reproduces those error
*statistics* (not EKF2 itself), in NED/FRD, SI:

* position: truth + a slow random walk (first-order Gauss–Markov, bounded: std
  ``position_walk_*_m``, correlation time ``position_walk_tau_s``) + the white noise of each GPS
  fix at ``gps_rate_hz``, which the filter smooths in over ``fix_smoothing_s``;
* velocity: truth + a Gauss–Markov error (``velocity_walk_m_s``, ``velocity_walk_tau_s``);
* attitude: truth tilted by a fixed start-up offset of ``attitude_offset_deg`` about a
  horizontal axis (its direction drawn from the seed) plus a Gauss–Markov tilt error about north
  and east (``attitude_walk_deg``, ``attitude_walk_tau_s``), and turned about the vertical by a
  Gauss–Markov heading error (``yaw_walk_deg``, ``yaw_walk_tau_s``);
* body rates and specific force: truth + white noise (``rates_noise_rad_s``, ``accel_noise_m_s2``).

Deterministic: the output is a function of the seed, the simulated time and the truth handed
in, however often it is asked (the slow processes live on the GPS tick grid, interpolated between
ticks; the white noise is drawn from the seed and the microsecond). Time going backwards (a
reboot) restarts the processes. Latency is the endpoint's (``MockConfig.latency_s``).
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

from sitl_mock.dynamics import BodyState
from sitl_mock.flight_control import q_mul

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]
_TABLE = 8191  # seeded normals for the white noise


@dataclass(frozen=True, slots=True)
class EstimatorConfig:
    """EKF2-like errors of the reported state (SI; see the module docstring)."""

    enabled: bool = True
    gps_rate_hz: float = 8.0
    position_noise_xy_m: float = 0.03
    position_noise_z_m: float = 0.06
    fix_smoothing_s: float = 0.3
    position_walk_xy_m: float = 0.2
    position_walk_z_m: float = 0.3
    position_walk_tau_s: float = 20.0
    velocity_walk_m_s: float = 0.12
    velocity_walk_tau_s: float = 3.0
    attitude_offset_deg: float = 1.5
    attitude_walk_deg: float = 0.5
    attitude_walk_tau_s: float = 5.0
    yaw_walk_deg: float = 3.0
    yaw_walk_tau_s: float = 30.0
    rates_noise_rad_s: float = 0.003
    accel_noise_m_s2: float = 0.05

    def __post_init__(self) -> None:
        for name in ("gps_rate_hz", "fix_smoothing_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"estimator {name} must be > 0, got {v!r}")
        for name in (
            "position_walk_tau_s",
            "velocity_walk_tau_s",
            "attitude_walk_tau_s",
            "yaw_walk_tau_s",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"estimator {name} must be > 0 s, got {v!r}")
        for name in (
            "position_noise_xy_m",
            "position_noise_z_m",
            "position_walk_xy_m",
            "position_walk_z_m",
            "velocity_walk_m_s",
            "attitude_offset_deg",
            "attitude_walk_deg",
            "yaw_walk_deg",
            "rates_noise_rad_s",
            "accel_noise_m_s2",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"estimator {name} must be ≥ 0, got {v!r}")

    @classmethod
    def off(cls) -> EstimatorConfig:
        """The truth is reported (the ideal mock)."""
        return cls(enabled=False)


class _GaussMarkov:
    """A first-order Gauss–Markov process sampled on a grid of step ``dt_s`` (stationary)."""

    __slots__ = ("a", "k", "x")

    def __init__(self, std: float, tau_s: float, dt_s: float, rng: random.Random) -> None:
        self.a = math.exp(-dt_s / tau_s)
        self.k = std * math.sqrt(1.0 - self.a * self.a)
        self.x = std * rng.gauss(0.0, 1.0)

    def step(self, rng: random.Random) -> float:
        self.x = self.a * self.x + self.k * rng.gauss(0.0, 1.0)
        return self.x


class Estimator:
    """The reported estimate from the truth (see the module docstring)."""

    def __init__(self, config: EstimatorConfig, seed: int) -> None:
        self.cfg = config
        self.seed = seed
        self._cache: tuple[float, BodyState, BodyState] | None = None
        table = random.Random(f"sitl_mock.estimator.white:{seed}")
        self._normals = [table.gauss(0.0, 1.0) for _ in range(_TABLE)]
        self._reset()

    def _reset(self) -> None:
        c = self.cfg
        self._dt = 1.0 / c.gps_rate_hz
        self._rng = random.Random(f"sitl_mock.estimator:{self.seed}")
        rng = self._rng
        phi = rng.uniform(0.0, 2.0 * math.pi)
        off = math.radians(c.attitude_offset_deg)
        # start-up tilt error: a rotation vector along the horizontal NED axis (cos φ, sin φ, 0)
        self._tilt0 = (off * math.cos(phi), off * math.sin(phi))
        dt = self._dt
        xy, z = c.position_walk_xy_m, c.position_walk_z_m
        self._pos_walk = [_GaussMarkov(s, c.position_walk_tau_s, dt, rng) for s in (xy, xy, z)]
        self._vel_walk = [
            _GaussMarkov(c.velocity_walk_m_s, c.velocity_walk_tau_s, dt, rng) for _ in range(3)
        ]
        self._yaw_walk = _GaussMarkov(math.radians(c.yaw_walk_deg), c.yaw_walk_tau_s, dt, rng)
        self._tilt_walk = [
            _GaussMarkov(math.radians(c.attitude_walk_deg), c.attitude_walk_tau_s, dt, rng)
            for _ in range(2)
        ]
        self._fix_std = (c.position_noise_xy_m, c.position_noise_xy_m, c.position_noise_z_m)
        self._k = 0  # GPS tick of the "now" sample below
        self._fix_filtered = [0.0, 0.0, 0.0]  # smoothed fix noise at tick k
        self._fix_target = [s * rng.gauss(0.0, 1.0) for s in self._fix_std]  # fix k's noise
        self._slow_now = self._slow_sample()
        self._slow_next = self._slow_advance()
        self._last_t = 0.0

    def _slow_sample(self) -> tuple[float, ...]:
        return (
            *(p.x for p in self._pos_walk),
            *(v.x for v in self._vel_walk),
            self._yaw_walk.x,
            *(a.x for a in self._tilt_walk),
        )

    def _slow_advance(self) -> tuple[float, ...]:
        rng = self._rng
        for p in self._pos_walk:
            p.step(rng)
        for v in self._vel_walk:
            v.step(rng)
        self._yaw_walk.step(rng)
        for a in self._tilt_walk:
            a.step(rng)
        return self._slow_sample()

    def _advance_to(self, t_s: float) -> None:
        k_now = int(t_s / self._dt)
        a = math.exp(-self._dt / self.cfg.fix_smoothing_s)
        while self._k < k_now:
            # the filter converges on fix k's noise over one GPS period, then fix k+1 arrives
            self._fix_filtered = [
                f + (1.0 - a) * (w - f)
                for f, w in zip(self._fix_filtered, self._fix_target, strict=True)
            ]
            self._fix_target = [s * self._rng.gauss(0.0, 1.0) for s in self._fix_std]
            self._slow_now = self._slow_next
            self._slow_next = self._slow_advance()
            self._k += 1

    def errors(self, t_s: float) -> tuple[Vec3, Vec3, Vec3]:
        """(position error NED m, velocity error NED m/s, attitude error rad) at ``t_s``: the
        attitude error is a rotation vector in NED (tilt about north and east, heading)."""
        if t_s < self._last_t:
            self._reset()
        self._last_t = t_s
        self._advance_to(t_s)
        frac = t_s / self._dt - self._k
        s0, s1 = self._slow_now, self._slow_next
        slow = [a + frac * (b - a) for a, b in zip(s0, s1, strict=True)]
        a = 1.0 - math.exp(-(t_s - self._k * self._dt) / self.cfg.fix_smoothing_s)
        f, w = self._fix_filtered, self._fix_target
        pos = (
            slow[0] + f[0] + a * (w[0] - f[0]),
            slow[1] + f[1] + a * (w[1] - f[1]),
            slow[2] + f[2] + a * (w[2] - f[2]),
        )
        att = (self._tilt0[0] + slow[7], self._tilt0[1] + slow[8], slow[6])
        return pos, (slow[3], slow[4], slow[5]), att

    def _white(self, t_s: float) -> list[float]:
        """Six standard normals that depend on the seed and the microsecond only: a slice of a
        seeded table of normals at an index hashed from the time (cheap, and the same however
        often they are asked for)."""
        i = (round(t_s * 1e6) * 2654435761) % (_TABLE - 6)
        return self._normals[i : i + 6]

    def estimate(self, t_s: float, truth: BodyState) -> BodyState:
        """What the autopilot reports at simulated time ``t_s`` for the state ``truth``."""
        c = self.cfg
        if not c.enabled:
            return truth
        if self._cache is not None and self._cache[0] == t_s and self._cache[1] is truth:
            return self._cache[2]  # several messages of one step: one estimate
        dp, dv, da = self.errors(t_s)
        w = self._white(t_s)
        angle = math.sqrt(da[0] ** 2 + da[1] ** 2 + da[2] ** 2)
        k = math.sin(0.5 * angle) / angle if angle > 0 else 0.5
        q_err = (math.cos(0.5 * angle), k * da[0], k * da[1], k * da[2])
        q = q_mul(q_err, truth.q_wxyz)  # the error rotates in the NED frame: R_est = R_err R
        n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
        sr, sa = c.rates_noise_rad_s, c.accel_noise_m_s2
        p, v, r, a = truth.position_ned, truth.velocity_ned, truth.rates_frd, truth.accel_frd
        est = BodyState(
            (p[0] + dp[0], p[1] + dp[1], p[2] + dp[2]),
            (v[0] + dv[0], v[1] + dv[1], v[2] + dv[2]),
            (q[0] / n, q[1] / n, q[2] / n, q[3] / n),
            (r[0] + sr * w[0], r[1] + sr * w[1], r[2] + sr * w[2]),
            truth.rotor_speed,
            (a[0] + sa * w[3], a[1] + sa * w[4], a[2] + sa * w[5]),
            truth.on_ground,
        )
        self._cache = (t_s, truth, est)
        return est
