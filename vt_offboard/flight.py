"""The law in the loop: an estimate (NED/FRD) in, a thrust + body-rate command (FRD) out.

Pure: no I/O and no clock; time is the autopilot's, handed in. It anchors the trajectory where
the flight starts (origin at the vehicle, x along its heading; or the autopilot's local frame),
forms the paper's tracking error ``p = p_Q − p_d``, ``v = v_Q − ṗ_d``, ``g = g e3 + p̈_d``
(Section V), evaluates the law, and turns ``T^cl`` and ``ω^cl`` (or ``τ^cl`` integrated) into
MAVLink's normalised thrust and FRD body rates, with a yaw-rate law about the thrust axis and
an online hover-thrust estimate.

Deviation from the paper: on a real vehicle ``v̇ = T n − g e3`` is not the whole story (drag,
thrust-model error, wind, a biased attitude estimate). These enter the law through the paper's
own ``g(t)`` channel, as in Section V's ``g = g e3 + p̈_d``: with the vehicle model
``v̇_Q = T n − g e3 − k_d v_Q + w`` (linear drag ``k_d`` per unit mass, a slowly varying rest
``w``), the tracking error obeys system (1) with

    g(t) = g e3 + p̈_d + k_d ṗ_d − ŵ,   ġ = p_d⁽³⁾ + k_d p̈_d − ŵ̇,   g̈ = p_d⁽⁴⁾ + k_d p_d⁽³⁾ − ŵ̈

plus the residual ``−k_d v + (w − ŵ)`` (``−k_d v`` is damping on the error). ``k_d ṗ_d`` is the
drag feed-forward along the reference (its derivatives from the reference's jerk and snap);
``ŵ`` is :class:`DisturbanceObserver`'s estimate, whose ``ŵ̇`` and ``ŵ̈`` come from its filter
state, so ``g, ġ, g̈`` are exact derivatives of one signal and (19)–(31) hold as written for the
estimated system. With ``drag_per_mass = 0`` and the observer off, ``g, ġ, g̈`` are the paper's.

The drag need not be known (``drag_max > 0``): :class:`DragEstimator` identifies ``k_d`` in
flight from the IMU across the thrust axis (where the thrust drops out), within
``[0, drag_max]``, and ``g`` carries ``k̂_d ṗ_d`` with the estimate's own rate,

    ġ ∋ k̂_d p̈_d + k̂̇_d ṗ_d,   g̈ ∋ k̂_d p_d⁽³⁾ + 2 k̂̇_d p̈_d + k̂̈_d ṗ_d

(``k̂̇_d, k̂̈_d`` from the estimator's smoothing stages: exact, as ŵ's). The observer's and the
hover-thrust filter's drag is then ``k̂_d`` too. With ``drag_max = 0`` the law is the one above,
to the bit.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vt_offboard.control import LawOutput, VectorThrustController
from vt_offboard.errors import ConfigError
from vt_offboard.frames import (
    Rows3,
    Vec3,
    body_rates_command_frd_floats,
    floats3,
    ned_to_enu_floats,
    paper_attitude_floats,
    paper_state_floats,
)
from vt_offboard.trajectory import Reference, ReferenceFloats, Trajectory, sample_floats

Array = NDArray[np.float64]


def elapsed_s(t_s: float, t0_s: float) -> float:
    """``t − t0`` (s) rounded to the microsecond, MAVLink's finest time unit.

    Autopilot times are whole milliseconds or microseconds, but ``2.235 − 2.225`` and
    ``2.195 − 2.185`` differ in the last bit. Rounded, an interval is the same number wherever
    the clock stood when it began, so a lockstep flight computes bit-identical commands from
    identical samples however long the autopilot ran before it (a 1-bit difference can flip a
    float32 setpoint and grow). Non-finite differences pass through unchanged.
    """
    d = t_s - t0_s
    return round(d * 1e6) / 1e6 if math.isfinite(d) else d


@dataclass(frozen=True, slots=True)
class FlightConfig:
    """How the law's outputs become a MAVLink command.

    ``hover_thrust`` (0..1) is the normalised thrust that balances gravity; ``thrust_norm =
    T / g × hover_thrust`` (clipped to ``thrust_limits``). With ``estimate_hover`` it is refined
    in flight by :class:`HoverThrustKF` (``hover_drift_per_s``: how fast the true value may drift,
    relative, per √s; ``imu_noise_m_s2``: the accelerometer's noise per sample).
    ``rate_source``: ``omega-cl`` sends ``ω^cl`` (25); ``tau-cl`` integrates ``τ^cl`` (31) into
    a rate reference. ``yaw``: ``hold`` the start heading or ``follow`` the reference velocity,
    with a P law (``yaw_gain``, 1/s) and a rate limit (rad/s). ``frame``: ``start`` anchors the
    trajectory at the vehicle; ``local`` reads it in the autopilot's local frame (ENU of its NED
    origin). ``takeoff_s`` and ``ramp_s``: the :class:`StartSegment` (a transfer to the route's
    first point, then a gentle start along it).

    Flight extensions (deviation from the paper, module docstring): ``drag_per_mass`` (1/s) is
    the linear drag per unit mass fed forward along the reference; with ``drag_max`` > 0 (1/s)
    it is only where :class:`DragEstimator` starts, and the drag is estimated in flight within
    ``[0, drag_max]`` (``drag_tau_s`` its smoothing stages, ``drag_drift_per_s`` how fast it may
    drift, per √s, ``drag_min_speed_m_s`` the horizontal speed of the reference from which it
    learns); ``disturbance_bw`` (rad/s, 0 = off) the bandwidth of
    :class:`DisturbanceObserver`, ``disturbance_tau_s`` its smoothing stages and
    ``disturbance_max`` (xy, z; m/s²) the bound of its estimate.
    """

    hover_thrust: float = 0.5
    estimate_hover: bool = True
    hover_bounds: tuple[float, float] = (0.1, 0.9)
    hover_drift_per_s: float = 0.001
    imu_noise_m_s2: float = 1.0
    thrust_limits: tuple[float, float] = (0.0, 1.0)
    rate_source: Literal["omega-cl", "tau-cl"] = "omega-cl"
    yaw: Literal["hold", "follow"] = "hold"
    yaw_gain: float = 1.0
    max_yaw_rate: float = 1.0
    max_rate: float = 3.0
    frame: Literal["start", "local"] = "start"
    takeoff_s: float = 5.0
    ramp_s: float = 4.0
    drag_per_mass: float = 0.0
    drag_max: float = 0.0
    drag_tau_s: float = 0.3
    drag_drift_per_s: float = 0.01
    drag_min_speed_m_s: float = 0.3
    disturbance_bw: float = 0.0
    disturbance_tau_s: float = 0.2
    disturbance_max: tuple[float, float] = (3.0, 3.0)

    def __post_init__(self) -> None:
        lo, hi = self.hover_bounds
        if not 0 < lo < hi < 1:
            raise ConfigError(
                f"hover thrust bounds must satisfy 0 < lo < hi < 1, got {self.hover_bounds}"
            )
        if not lo <= self.hover_thrust <= hi:
            raise ConfigError(
                f"hover thrust {self.hover_thrust} outside its bounds {self.hover_bounds}"
            )
        if not 0 <= self.thrust_limits[0] < self.thrust_limits[1] <= 1:
            raise ConfigError(f"thrust limits must lie in [0, 1], got {self.thrust_limits}")
        if self.rate_source not in ("omega-cl", "tau-cl"):
            raise ConfigError(f"rate source must be omega-cl or tau-cl, got {self.rate_source!r}")
        if self.yaw not in ("hold", "follow"):
            raise ConfigError(f"yaw mode must be hold or follow, got {self.yaw!r}")
        if self.frame not in ("start", "local"):
            raise ConfigError(f"trajectory frame must be start or local, got {self.frame!r}")
        if not (math.isfinite(self.takeoff_s) and self.takeoff_s > 0):
            raise ConfigError(f"takeoff (transfer) duration must be > 0 s, got {self.takeoff_s}")
        if not (math.isfinite(self.ramp_s) and self.ramp_s >= 0):
            raise ConfigError(f"ramp duration must be ≥ 0 s, got {self.ramp_s}")
        if not (
            self.yaw_gain >= 0
            and self.max_yaw_rate > 0
            and self.max_rate > 0
            and self.hover_drift_per_s > 0
            and self.imu_noise_m_s2 > 0
        ):
            raise ConfigError(
                "yaw gain ≥ 0, rate limits > 0 and the hover estimator's noises > 0 are required"
            )
        if not (math.isfinite(self.drag_per_mass) and self.drag_per_mass >= 0):
            raise ConfigError(f"drag per unit mass must be ≥ 0 (1/s), got {self.drag_per_mass}")
        if not (math.isfinite(self.drag_max) and self.drag_max >= 0):
            raise ConfigError(f"the drag estimate's bound must be ≥ 0 (1/s), got {self.drag_max}")
        if self.drag_max > 0 and self.drag_per_mass > self.drag_max:
            raise ConfigError(
                f"the drag estimate starts at the drag per unit mass ({self.drag_per_mass:g}/s), "
                f"which must lie within its bound [0, {self.drag_max:g}]/s"
            )
        if not (
            self.drag_tau_s >= 0.05 and self.drag_drift_per_s > 0 and self.drag_min_speed_m_s >= 0
        ):
            raise ConfigError(
                "the drag estimate's smoothing must be ≥ 0.05 s, its drift > 0 (1/s per √s) and "
                "its least speed ≥ 0 m/s"
            )
        if not (math.isfinite(self.disturbance_bw) and self.disturbance_bw >= 0):
            raise ConfigError(f"disturbance bandwidth must be ≥ 0 rad/s, got {self.disturbance_bw}")
        if not (self.disturbance_tau_s > 0 and min(self.disturbance_max) >= 0):
            raise ConfigError("disturbance smoothing must be > 0 s and its bounds ≥ 0 m/s²")


@dataclass(frozen=True, slots=True)
class Anchor:
    """Where the route lives: ``p_world = origin + Rz(yaw) p_traj(t − t0)`` (ENU, m, rad, s)."""

    origin_enu: tuple[float, float, float]
    yaw_enu: float
    t0_s: float


class Cycle(NamedTuple):
    """One evaluation: the law's inputs and outputs (paper frame) and the command (MAVLink).

    ``t_traj_s`` is the route's clock: negative during the transfer, 0 where the route begins.
    ``k_d`` is the drag per unit mass in ``g`` (1/s: the setting, or its estimate).
    Vectors are float 3-tuples (``np.asarray`` where an array is wanted).
    """

    t_traj_s: float
    p: Vec3
    v: Vec3
    n: Vec3
    omega: Vec3
    g: Vec3
    g_dot: Vec3
    g_ddot: Vec3
    p_ref_enu: Vec3
    position_enu: Vec3
    law: LawOutput
    thrust_norm: float
    rates_frd: Vec3
    yaw_rate_up: float
    hover_thrust: float
    w_hat: Vec3
    k_d: float


_new_cycle = functools.partial(tuple.__new__, Cycle)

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


class FlightLaw:
    """State → command for one flight. ``start`` anchors it; ``step`` evaluates it."""

    def __init__(
        self, controller: VectorThrustController, trajectory: Trajectory, config: FlightConfig
    ) -> None:
        self.ctrl = controller
        self.traj = trajectory
        self.cfg = config
        self._anchor: Anchor | None = None
        self._k = config.hover_thrust / controller.g  # normalised thrust per m/s² of thrust
        self._kf = HoverThrustKF(
            config.hover_thrust, controller.g, config.hover_drift_per_s, config.imu_noise_m_s2
        )
        self._dob = (
            DisturbanceObserver(
                config.disturbance_bw,
                config.disturbance_tau_s,
                config.disturbance_max,
                config.drag_per_mass,
            )
            if config.disturbance_bw > 0
            else None
        )
        self._drag = (
            DragEstimator(
                config.drag_per_mass,
                config.drag_max,
                config.drag_tau_s,
                config.drag_drift_per_s,
                config.imu_noise_m_s2,
            )
            if config.drag_max > 0
            else None
        )
        self._last_imu: Vec3 | None = None
        self._cos_sin = (1.0, 0.0)
        self._dt_since_imu = 0.0
        self._omega_ref: Vec3 | None = None
        self._t_prev: float | None = None
        self._thrust_lag = config.hover_thrust
        self._last_thrust = config.hover_thrust
        self._start = StartSegment(trajectory, config.takeoff_s, config.ramp_s)
        self._yaw_follow = config.yaw == "follow"
        self._drag_min_speed2 = config.drag_min_speed_m_s**2

    @property
    def anchor(self) -> Anchor | None:
        """Where the route lives (None before :meth:`start`); settable (replay rebuilds it)."""
        return self._anchor

    @anchor.setter
    def anchor(self, anchor: Anchor | None) -> None:
        self._anchor = anchor
        # the rotation Rz(yaw) of every reference sample: its cos and sin, once per anchor
        yaw = 0.0 if anchor is None else anchor.yaw_enu
        self._cos_sin = (math.cos(yaw), math.sin(yaw))

    def start(self, t_s: float, position_ned: ArrayLike, q_wxyz: ArrayLike) -> Anchor:
        """Start the trajectory clock at autopilot time ``t_s`` and anchor the trajectory."""
        if self.cfg.frame == "local":
            anchor = Anchor((0.0, 0.0, 0.0), 0.0, t_s)
        else:
            p = ned_to_enu_floats(position_ned)
            yaw = paper_attitude_floats(q_wxyz, (0.0, 0.0, 0.0))[4]
            anchor = Anchor(p, yaw, t_s)
        self.anchor = anchor
        self._omega_ref = None
        self._t_prev = None
        return anchor

    def reference(self, t_s: float) -> Reference:
        """``p_d`` and derivatives in the world (ENU) at autopilot time ``t_s``."""
        return Reference(*(np.array(x) for x in self.reference_floats(t_s)))

    def reference_floats(self, t_s: float) -> ReferenceFloats:
        """:meth:`reference` as float 3-tuples: ``origin + Rz(yaw) p_traj``, ``Rz(yaw) ṗ_traj``…"""
        a = self.anchor
        if a is None:
            raise RuntimeError("FlightLaw.start() must be called before step()")
        return self._reference_after(elapsed_s(t_s, a.t0_s), a)

    def _reference_after(self, t_rel_s: float, a: Anchor) -> ReferenceFloats:
        """The reference ``t_rel_s`` after the anchor ``a``, in the world (floats)."""
        st = self._start
        t = t_rel_s - st.T1
        if t >= st.T2 and t_rel_s >= st.T1:  # on the route: StartSegment.sample_floats' last case
            p, v, acc, j, sn = st._route_floats(st.sigma_end + (t - st.T2))
        else:
            p, v, acc, j, sn = st.sample_floats(t_rel_s)
        c, s = self._cos_sin
        ox, oy, oz = a.origin_enu
        px, py, pz = p
        vx, vy, vz = v
        ax, ay, az = acc
        jx, jy, jz = j
        sx, sy, sz = sn
        return (
            (c * px - s * py + ox, s * px + c * py + oy, pz + oz),
            (c * vx - s * vy, s * vx + c * vy, vz),
            (c * ax - s * ay, s * ax + c * ay, az),
            (c * jx - s * jy, s * jx + c * jy, jz),
            (c * sx - s * sy, s * sx + c * sy, sz),
        )

    def step(
        self,
        t_s: float,
        position_ned: ArrayLike,
        velocity_ned: ArrayLike,
        q_wxyz: ArrayLike,
        rates_frd: ArrayLike,
        accel_frd: ArrayLike | None = None,
        airborne: bool = True,
    ) -> Cycle:
        """Evaluate the law at autopilot time ``t_s`` (raises InvalidStateError on a bad state).

        One state on floats throughout (float 3-tuples in the :class:`Cycle`): a small numpy
        array costs more to make than the arithmetic done with it."""
        anchor = self._anchor
        assert anchor is not None, "start() first"
        cfg = self.cfg
        t_rel = elapsed_s(t_s, anchor.t0_s)
        r_p, r_v, r_a, r_j, r_s = self._reference_after(t_rel, anchor)
        pos, vel, n, omega, R, yaw = paper_state_floats(
            position_ned, velocity_ned, q_wxyz, rates_frd
        )
        g0 = self.ctrl.g
        # (conditional expressions, not min/max: a builtin call costs more than the comparison;
        # the same results, NaN included)
        t_prev = self._t_prev
        d = 0.0 if t_prev is None else elapsed_s(t_s, t_prev)
        dt_raw = 0.0 if d < 0.0 else d
        dt = 0.05 if dt_raw > 0.05 else dt_raw
        self._t_prev = t_s
        drag = self._drag
        kd = cfg.drag_per_mass if drag is None else drag.value()[0]
        dob = self._dob
        vd = dob.v_floats if dob is not None and dob.started else vel
        self._update_models(dt, n, R, vd, r_v, accel_frd if airborne else None, kd)
        kd_dot = kd_ddot = 0.0
        if drag is not None:
            drag.advance(dt)
            kd, kd_dot, kd_ddot = drag.value()
        # Section V: g = g e3 + p̈_d, ġ = p_d⁽³⁾, g̈ = p_d⁽⁴⁾; deviation from the paper: plus the
        # drag feed-forward k_d ṗ_d and minus the disturbance estimate ŵ (module docstring)
        g: Vec3 = (r_a[0] + 0.0, r_a[1] + 0.0, r_a[2] + g0)
        g_dot, g_ddot = r_j, r_s
        if kd > 0:
            g = (g[0] + kd * r_v[0], g[1] + kd * r_v[1], g[2] + kd * r_v[2])
            g_dot = (g_dot[0] + kd * r_a[0], g_dot[1] + kd * r_a[1], g_dot[2] + kd * r_a[2])
            g_ddot = (g_ddot[0] + kd * r_j[0], g_ddot[1] + kd * r_j[1], g_ddot[2] + kd * r_j[2])
        if kd_dot != 0.0 or kd_ddot != 0.0:
            # the estimate's own rate (DragEstimator): d/dt (k̂ ṗ_d) = k̂ p̈_d + k̂̇ ṗ_d, and
            # d²/dt² = k̂ p_d⁽³⁾ + 2 k̂̇ p̈_d + k̂̈ ṗ_d (Leibniz)
            g_dot = (
                g_dot[0] + kd_dot * r_v[0],
                g_dot[1] + kd_dot * r_v[1],
                g_dot[2] + kd_dot * r_v[2],
            )
            g_ddot = (
                g_ddot[0] + 2.0 * kd_dot * r_a[0] + kd_ddot * r_v[0],
                g_ddot[1] + 2.0 * kd_dot * r_a[1] + kd_ddot * r_v[1],
                g_ddot[2] + 2.0 * kd_dot * r_a[2] + kd_ddot * r_v[2],
            )
        w_hat: Vec3 = (0.0, 0.0, 0.0)
        if dob is not None:
            dob.kd = kd  # the observer's model has the drag the law has
            if airborne:
                # the thrust made: the command as the motors lag it, through the thrust model
                f = self._thrust_lag / self._k
                dob.update(min(dt_raw, 0.5), pos, (f * n[0], f * n[1], f * n[2]), g0)
            else:
                dob.reset(pos, vel)
            # deviation from the paper: the law's velocity is the observer's (class docstring)
            vel = dob.v_floats
            w_hat, w_dot, w_ddot = dob.value_floats()
            g = (g[0] - w_hat[0], g[1] - w_hat[1], g[2] - w_hat[2])
            g_dot = (g_dot[0] - w_dot[0], g_dot[1] - w_dot[1], g_dot[2] - w_dot[2])
            g_ddot = (g_ddot[0] - w_ddot[0], g_ddot[1] - w_ddot[1], g_ddot[2] - w_ddot[2])
        p = (pos[0] - r_p[0], pos[1] - r_p[1], pos[2] - r_p[2])
        v = (vel[0] - r_v[0], vel[1] - r_v[1], vel[2] - r_v[2])
        out = self.ctrl.evaluate(p, v, n, omega, g, g_dot, g_ddot)
        lo, hi = cfg.thrust_limits
        thrust = out.thrust * self._k
        thrust = hi if thrust > hi else (lo if thrust < lo else thrust)  # NaN stays NaN, as clip
        self._last_thrust = thrust
        w_cmd: Vec3
        if cfg.rate_source == "tau-cl":
            wr = omega if self._omega_ref is None else self._omega_ref
            t0, t1, t2 = out.tau
            nt = n[0] * t0 + n[1] * t1 + n[2] * t2
            w0 = wr[0] + dt * (t0 - n[0] * nt)
            w1 = wr[1] + dt * (t1 - n[1] * nt)
            w2 = wr[2] + dt * (t2 - n[2] * nt)
            nw = n[0] * w0 + n[1] * w1 + n[2] * w2
            w_cmd = (w0 - n[0] * nw, w1 - n[1] * nw, w2 - n[2] * nw)
            self._omega_ref = w_cmd
        else:
            w_cmd = out.omega_cl
        yaw_rate = self._yaw_rate(yaw, r_v, r_a, anchor.yaw_enu)
        b0, b1, b2 = body_rates_command_frd_floats(R, w_cmd, yaw_rate)
        m = cfg.max_rate
        rates = (
            m if b0 > m else (-m if b0 < -m else b0),
            m if b1 > m else (-m if b1 < -m else b1),
            m if b2 > m else (-m if b2 < -m else b2),
        )
        return _new_cycle(  # Cycle(...) without its Python-level __new__
            (
                t_rel - cfg.takeoff_s,
                p,
                v,
                n,
                omega,
                g,
                g_dot,
                g_ddot,
                r_p,
                pos,
                out,
                thrust,
                rates,
                yaw_rate,
                self._k * g0,
                w_hat,
                kd,
            )
        )

    def _yaw_rate(
        self, yaw: float, ref_velocity: Vec3, ref_acceleration: Vec3, anchor_yaw: float
    ) -> float:
        """Yaw rate about the thrust axis (rad/s, counter-clockwise seen from above): towards
        the anchor's heading ``anchor_yaw`` (ENU, rad), or along the route (``yaw`` follow)."""
        target = anchor_yaw
        ff = 0.0
        vx, vy = ref_velocity[0], ref_velocity[1]
        if self._yaw_follow and vx * vx + vy * vy > 0.04:  # moving faster than 0.2 m/s
            target = math.atan2(vy, vx)
            ax, ay = ref_acceleration[0], ref_acceleration[1]
            ff = (vx * ay - vy * ax) / (vx * vx + vy * vy)
        # frames.wrap_pi on a float, written out (it also takes arrays, at a cost per call)
        err = -((math.pi - (target - yaw)) % (2 * math.pi)) + math.pi
        r = self.cfg.yaw_gain * err + ff
        m = self.cfg.max_yaw_rate
        x = r if r < m else m  # max(-m, min(m, r)) written out, the same for NaN
        return x if x > -m else -m

    def thrust_flown(self, thrust_norm: float) -> None:
        """The normalised thrust (0..1) the vehicle was commanded since the last step, when that
        was not this law's own command (``shadow``: the autopilot flies, the law only watches):
        the motor lag, the hover-thrust estimator and the disturbance observer then model the
        thrust that was flown, not the one the law would have sent. Call before :meth:`step`."""
        if math.isfinite(thrust_norm):
            self._last_thrust = thrust_norm

    @property
    def hover(self) -> float:
        """The hover thrust in use (normalised, at the law's ``g``)."""
        return self._k * self.ctrl.g

    def _update_models(
        self,
        dt: float,
        n: Vec3,
        R: Rows3,
        v: Vec3,
        v_ref: Vec3,
        accel_frd: ArrayLike | None,
        kd: float,
    ) -> None:
        """The vehicle's models from the IMU, on new samples only: the thrust model
        (:class:`HoverThrustKF`) and the drag (:class:`DragEstimator`, when on).

        ``f`` is the specific force along the thrust axis the IMU measures; estimating
        ``k = thrust_norm / f`` (not ``h = k g``) keeps the estimate unbiased when the law's ``g``
        differs from the local gravity. The accelerometer feels the drag too: along the thrust
        axis ``f = T − k_d vᵀn``, so ``k_d vᵀn`` (m/s²) is added back (in PX4 SIH a fit of its own
        log gives ``f ≈ 20.07 u − 0.96 vᵀn``: without it the estimate reads ~1.5 % high on the
        paper's route). Across the axis the IMU reads the drag alone: ``R`` (the attitude,
        ENU ← FLU, as rows) brings the velocity ``v`` (m/s, ENU) into the body axes there; the
        drag is learnt while the reference ``v_ref`` moves at ``drag_min_speed`` or faster.
        """
        # the motors lag the command: compare the IMU with the command low-passed by ~50 ms
        a = dt / 0.05
        lag = self._thrust_lag
        self._thrust_lag = lag + (a if a < 1.0 else 1.0) * (self._last_thrust - lag)
        self._dt_since_imu += dt
        drag = self._drag
        if accel_frd is None or dt <= 0 or not (self.cfg.estimate_hover or drag is not None):
            return
        imu = floats3(accel_frd)
        if imu == self._last_imu:
            return  # the same sample again (the IMU streams slower than the loop runs)
        dt_imu = min(self._dt_since_imu, 0.1)
        self._last_imu = imu
        self._dt_since_imu = 0.0
        f = -imu[2] + kd * (v[0] * n[0] + v[1] * n[1] + v[2] * n[2])  # thrust per unit mass
        if f < 0.5 * self.ctrl.g or n[2] < _COS_35 or self._thrust_lag < 0.05:
            return  # on the ground, in free fall or steeply tilted: no information
        if drag is not None:
            # body FLU: x = FRD x, y = −FRD y; v_body = Rᵀ v
            v_fwd = R[0][0] * v[0] + R[1][0] * v[1] + R[2][0] * v[2]
            v_left = R[0][1] * v[0] + R[1][1] * v[1] + R[2][1] * v[2]
            moving = v_ref[0] * v_ref[0] + v_ref[1] * v_ref[1] >= self._drag_min_speed2
            drag.update(dt_imu, (imu[0], -imu[1]), (v_fwd, v_left), moving)
        if not self.cfg.estimate_hover:
            return
        self._kf.update(dt_imu, self._thrust_lag, f)
        g0 = self.ctrl.g
        lo, hi = self.cfg.hover_bounds[0] / g0, self.cfg.hover_bounds[1] / g0
        self._k = min(max(1.0 / self._kf.theta, lo), hi)

    @property
    def drag_per_mass(self) -> float:
        """The drag per unit mass in use (1/s): the setting, or its estimate in flight."""
        return self.cfg.drag_per_mass if self._drag is None else self._drag.value()[0]


_COS_35 = math.cos(math.radians(35))
