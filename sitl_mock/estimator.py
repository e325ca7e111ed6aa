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
from typing import Any

from sitl_mock._jit import buffer, kernel
from sitl_mock.dynamics import BodyState

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]
_TABLE = 8191  # seeded normals for the white noise
#: ``BodyState(*fields)`` without the named tuple's Python-level ``__new__`` (the same object)
_new_state = tuple.__new__

# Where each part starts (module constants: numba compiles them in as literals). The slow
# processes' sample (:meth:`Estimator._slow_sample`):
SLOW_POS = 0  # the position walk (NED, m)
SLOW_VEL = 3  # the velocity walk (NED, m/s)
SLOW_YAW = 6  # the heading walk (rad)
SLOW_TILT = 7  # the tilt walk about north and east (rad)
N_SLOW = 9
# The kernels' buffer (:meth:`Estimator._sync`):
B_SLOW_NOW = 0  # the slow sample at GPS tick k
B_SLOW_NEXT = B_SLOW_NOW + N_SLOW  # the slow sample at tick k + 1
B_FIX_FILTERED = 18  # the smoothed fix noise at tick k (NED, m)
B_FIX_TARGET = 21  # fix k's noise (NED, m)
B_GPS_PERIOD = 24  # s
B_FIX_SMOOTHING = 25  # s
B_TILT0 = 26  # the start-up tilt error about north and east (rad)
B_RATES_NOISE = 28  # the gyro's white noise (rad/s)
B_ACCEL_NOISE = 29  # the accelerometer's white noise (m/s²)
N_B = 30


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
        self._normals = buffer(table.gauss(0.0, 1.0) for _ in range(_TABLE))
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
        self._fix_a = math.exp(-self._dt / c.fix_smoothing_s)
        self._k = 0  # GPS tick of the "now" sample below
        self._fix_filtered = [0.0, 0.0, 0.0]  # smoothed fix noise at tick k
        self._fix_target = [s * rng.gauss(0.0, 1.0) for s in self._fix_std]  # fix k's noise
        self._slow_now = self._slow_sample()
        self._slow_next = self._slow_advance()
        self._last_t = 0.0
        # the kernels' view of the above (B_* at the top of the module)
        self._buf = buffer([0.0] * N_B)
        self._sync()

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

    def _sync(self) -> None:
        """Copy the slow processes and the fix noise into the kernels' buffer."""
        b, c = self._buf, self.cfg
        b[B_SLOW_NOW : B_SLOW_NOW + N_SLOW] = self._slow_now
        b[B_SLOW_NEXT : B_SLOW_NEXT + N_SLOW] = self._slow_next
        b[B_FIX_FILTERED : B_FIX_FILTERED + 3] = self._fix_filtered
        b[B_FIX_TARGET : B_FIX_TARGET + 3] = self._fix_target
        b[B_GPS_PERIOD] = self._dt
        b[B_FIX_SMOOTHING] = c.fix_smoothing_s
        b[B_TILT0], b[B_TILT0 + 1] = self._tilt0
        b[B_RATES_NOISE] = c.rates_noise_rad_s
        b[B_ACCEL_NOISE] = c.accel_noise_m_s2

    def _advance_to(self, t_s: float) -> None:
        k_now = int(t_s / self._dt)
        if self._k >= k_now:
            return
        a = self._fix_a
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
        self._sync()

    def errors(self, t_s: float) -> tuple[Vec3, Vec3, Vec3]:
        """(position error NED m, velocity error NED m/s, attitude error rad) at ``t_s``: the
        attitude error is a rotation vector in NED (tilt about north and east, heading)."""
        self._to(t_s)
        e = errors_kernel(t_s, float(self._k), self._buf)
        return (e[0], e[1], e[2]), (e[3], e[4], e[5]), (e[6], e[7], e[8])

    def _to(self, t_s: float) -> None:
        """The processes at ``t_s`` (time going backwards, a reboot, restarts them)."""
        if t_s < self._last_t:
            self._reset()
        self._last_t = t_s
        self._advance_to(t_s)

    def _white_index(self, t_s: float) -> int:
        """Where the six standard normals of ``t_s`` start in the seeded table: they depend on
        the seed and the microsecond only (cheap, and the same however often they are asked
        for)."""
        return (round(t_s * 1e6) * 2654435761) % (_TABLE - 6)

    def estimate(self, t_s: float, truth: BodyState) -> BodyState:
        """What the autopilot reports at simulated time ``t_s`` for the state ``truth``."""
        c = self.cfg
        if not c.enabled:
            return truth
        cache = self._cache
        if cache is not None and cache[0] == t_s and cache[1] is truth:
            return cache[2]  # several messages of one step: one estimate
        # :meth:`_to` only when the GPS tick moves or time goes back (once per GPS period;
        # this runs on every physics step)
        if t_s < self._last_t or self._k < int(t_s / self._dt):
            self._to(t_s)
        else:
            self._last_t = t_s
        # the truth's p, v, q, Ω and specific force spread into the arguments (in C, not by
        # sixteen Python indexings)
        e_p, e_v, e_q, e_r, e_a = estimate_kernel(
            t_s, float(self._k), self._buf, self._normals,
            (round(t_s * 1e6) * 2654435761) % (_TABLE - 6),  # :meth:`_white_index`
            *truth.position_ned, *truth.velocity_ned, *truth.q_wxyz, *truth.rates_frd,
            *truth.accel_frd,
        )  # fmt: skip
        est = _new_state(BodyState, (e_p, e_v, e_q, e_r, truth.rotor_speed, e_a, truth.on_ground))
        self._cache = (t_s, truth, est)
        return est


@kernel
def errors_kernel(t_s: float, k: float, b: Any) -> tuple[float, ...]:
    """The error processes at ``t_s`` from the buffer of :class:`Estimator` at GPS tick ``k``:
    the slow processes interpolated between ticks k and k + 1, the fix noise smoothed in since
    tick k. Returns the position error (NED m), the velocity error (NED m/s) and the attitude
    error (a rotation vector in NED, rad: tilt about north and east, heading), flat."""
    dt = b[B_GPS_PERIOD]
    frac = t_s / dt - k
    # the slow sample at ticks k and k + 1, interpolated; unpacked in its order (SLOW_POS,
    # SLOW_VEL, SLOW_YAW, SLOW_TILT) from slices: no index arithmetic on the pure path
    n0, n1, n2, n3, n4, n5, n6, n7, n8 = b[B_SLOW_NOW : B_SLOW_NOW + N_SLOW]
    x0, x1, x2, x3, x4, x5, x6, x7, x8 = b[B_SLOW_NEXT : B_SLOW_NEXT + N_SLOW]
    pos0, pos1, pos2 = n0 + frac * (x0 - n0), n1 + frac * (x1 - n1), n2 + frac * (x2 - n2)
    vel0, vel1, vel2 = n3 + frac * (x3 - n3), n4 + frac * (x4 - n4), n5 + frac * (x5 - n5)
    yaw = n6 + frac * (x6 - n6)
    tilt0, tilt1 = n7 + frac * (x7 - n7), n8 + frac * (x8 - n8)
    a = 1.0 - math.exp(-(t_s - k * dt) / b[B_FIX_SMOOTHING])
    f0, f1, f2 = b[B_FIX_FILTERED : B_FIX_FILTERED + 3]
    w0, w1, w2 = b[B_FIX_TARGET : B_FIX_TARGET + 3]
    start0, start1 = b[B_TILT0 : B_TILT0 + 2]
    return (
        pos0 + f0 + a * (w0 - f0),
        pos1 + f1 + a * (w1 - f1),
        pos2 + f2 + a * (w2 - f2),
        vel0,
        vel1,
        vel2,
        start0 + tilt0,
        start1 + tilt1,
        yaw,
    )


@kernel
def estimate_kernel(
    t_s: float,
    k: float,
    b: Any,
    normals: Any,
    white: int,
    p0: float,
    p1: float,
    p2: float,
    v0: float,
    v1: float,
    v2: float,
    qw: float,
    qx: float,
    qy: float,
    qz: float,
    r0: float,
    r1: float,
    r2: float,
    a0: float,
    a1: float,
    a2: float,
) -> tuple[Vec3, Vec3, Quat, Vec3, Vec3]:
    """The estimate of the truth (p, v, q, Ω, specific force) at ``t_s``: the errors of
    :func:`errors_kernel`, the attitude error applied in NED (``R_est = R_err R``) and white
    noise on the rates and the specific force (``normals[white : white + 6]``). Returns p, v, q,
    Ω and the specific force, each a tuple (the BodyState's fields: no indexing in Python)."""
    dp0, dp1, dp2, dv0, dv1, dv2, da0, da1, da2 = errors_kernel(t_s, k, b)
    angle = math.sqrt(da0**2 + da1**2 + da2**2)
    kq = math.sin(0.5 * angle) / angle if angle > 0 else 0.5
    ew, ex, ey, ez = math.cos(0.5 * angle), kq * da0, kq * da1, kq * da2
    # the error rotates in the NED frame: q = q_err ⊗ q_truth
    w = ew * qw - ex * qx - ey * qy - ez * qz
    x = ew * qx + ex * qw + ey * qz - ez * qy
    y = ew * qy - ex * qz + ey * qw + ez * qx
    z = ew * qz + ex * qy - ey * qx + ez * qw
    n = math.sqrt(w * w + x * x + y * y + z * z)
    sr, sa = b[B_RATES_NOISE], b[B_ACCEL_NOISE]
    i = white
    return (
        (p0 + dp0, p1 + dp1, p2 + dp2),
        (v0 + dv0, v1 + dv1, v2 + dv2),
        (w / n, x / n, y / n, z / n),
        (r0 + sr * normals[i], r1 + sr * normals[i + 1], r2 + sr * normals[i + 2]),
        (a0 + sa * normals[i + 3], a1 + sa * normals[i + 4], a2 + sa * normals[i + 5]),
    )  # fmt: skip
