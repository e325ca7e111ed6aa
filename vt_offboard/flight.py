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
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np
from numpy.typing import NDArray

from vt_offboard.control import LawOutput, VectorThrustController
from vt_offboard.errors import ConfigError
from vt_offboard.frames import body_rates_command_frd, ned_to_enu, paper_attitude, wrap_pi
from vt_offboard.trajectory import Reference, Trajectory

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
    the linear drag per unit mass fed forward along the reference; ``disturbance_bw`` (rad/s,
    0 = off) the bandwidth of :class:`DisturbanceObserver`, ``disturbance_tau_s`` its smoothing
    stages and ``disturbance_max`` (xy, z; m/s²) the bound of its estimate.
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
    """

    t_traj_s: float
    p: Array
    v: Array
    n: Array
    omega: Array
    g: Array
    g_dot: Array
    g_ddot: Array
    p_ref_enu: Array
    position_enu: Array
    law: LawOutput
    thrust_norm: float
    rates_frd: Array
    yaw_rate_up: float
    hover_thrust: float
    w_hat: Array


_SMOOTH = (126.0, -420.0, 540.0, -315.0, 70.0)  # s(x) = Σ c_k x^(k+5): s⁽¹⁻⁴⁾ = 0 at 0 and 1


def _smoothstep(x: float, order: int) -> float:
    """The ``order``-th derivative (in x) of the degree-9 smoothstep, for x ∈ [0, 1]."""
    return sum(
        c * math.perm(k + 5, order) * x ** (k + 5 - order)
        for k, c in enumerate(_SMOOTH)
        if k + 5 >= order
    )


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
        if t_s < self.T1:
            x = max(t_s, 0.0) / self.T1
            return Reference(*(self.p0 * (_smoothstep(x, d) / self.T1**d) for d in range(5)))
        t = t_s - self.T1
        if t >= self.T2:
            return self.traj.sample(self.route_time(t_s))
        x = t / self.T2
        s1 = self.T2 * _smoothstep_integral(x)
        # σ⁽ᵏ⁾ = s⁽ᵏ⁻¹⁾(x) / T2^(k−1) for k ≥ 1
        d1, d2, d3, d4 = (_smoothstep(x, k - 1) / self.T2 ** (k - 1) for k in range(1, 5))
        f = self.traj.sample(s1)
        f1, f2, f3, f4 = f.velocity, f.acceleration, f.jerk, f.snap
        return Reference(
            f.position,
            f1 * d1,
            f2 * d1**2 + f1 * d2,
            f3 * d1**3 + 3 * f2 * d1 * d2 + f1 * d3,
            f4 * d1**4 + 6 * f3 * d1**2 * d2 + f2 * (4 * d1 * d3 + 3 * d2**2) + f1 * d4,
        )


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
        self.bound = np.array([bound[0], bound[0], bound[1]])
        self.p_hat: Array | None = None
        self.v_hat = np.zeros(3)
        self.z = np.zeros((3, 3))  # rows z1, z2, z3

    def reset(self, p_meas: Array, v_meas: Array) -> None:
        """Start again (on the ground, where contact forces act): ``ŵ = 0``."""
        self.p_hat = np.array(p_meas, dtype=float)
        self.v_hat = np.array(v_meas, dtype=float)
        self.z[:] = 0.0

    def update(self, dt: float, p_meas: Array, thrust_accel: Array, g0: float) -> None:
        """Advance by ``dt`` s (Euler sub-steps of ≤ 10 ms) with the measured position and the
        thrust acceleration ``T n`` (m/s², ENU), both held over the interval."""
        if self.p_hat is None:
            self.reset(p_meas, np.zeros(3))
            return
        # 1e-6 of slack: a sample period of 0.01 s arrives as 0.010000000000000009 or
        # 0.009999999999999995 after t − t_prev, and must not flip between 1 and 2 sub-steps
        steps = max(1, math.ceil(dt / 0.01 - 1e-6))
        h = dt / steps
        p, v = self.p_hat, self.v_hat
        z1, z2, z3 = self.z
        gvec = np.array([0.0, 0.0, g0])
        for _ in range(steps):
            e = p_meas - p
            a = thrust_accel - gvec - self.kd * v
            p = p + h * (v + self.l1 * e)
            v = v + h * (a + z1 + self.l2 * e)
            z1, z2, z3 = (
                np.minimum(np.maximum(z1 + h * self.l3 * e, -self.bound), self.bound),
                z2 + h * (z1 - z2) / self.tau,
                z3 + h * (z2 - z3) / self.tau,
            )
        self.p_hat, self.v_hat = p, v
        self.z = np.stack([z1, z2, z3])

    def value(self) -> tuple[Array, Array, Array]:
        """``(ŵ, ŵ̇, ŵ̈)`` (m/s², m/s³, m/s⁴)."""
        z1, z2, z3 = self.z
        return z3.copy(), (z2 - z3) / self.tau, (z1 - 2.0 * z2 + z3) / self.tau**2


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
        self.anchor: Anchor | None = None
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
        self._last_imu: Array | None = None
        self._dt_since_imu = 0.0
        self._omega_ref: Array | None = None
        self._t_prev: float | None = None
        self._thrust_lag = config.hover_thrust
        self._last_thrust = config.hover_thrust
        self._start = StartSegment(trajectory, config.takeoff_s, config.ramp_s)

    def start(self, t_s: float, position_ned: Array, q_wxyz: Array) -> Anchor:
        """Start the trajectory clock at autopilot time ``t_s`` and anchor the trajectory."""
        if self.cfg.frame == "local":
            self.anchor = Anchor((0.0, 0.0, 0.0), 0.0, t_s)
        else:
            p = ned_to_enu(position_ned)
            yaw = paper_attitude(q_wxyz, np.zeros(3)).yaw
            self.anchor = Anchor((float(p[0]), float(p[1]), float(p[2])), yaw, t_s)
        self._omega_ref = None
        self._t_prev = None
        return self.anchor

    def reference(self, t_s: float) -> Reference:
        """``p_d`` and derivatives in the world (ENU) at autopilot time ``t_s``."""
        a = self.anchor
        if a is None:
            raise RuntimeError("FlightLaw.start() must be called before step()")
        ref = self._start.sample(elapsed_s(t_s, a.t0_s))
        c, s = math.cos(a.yaw_enu), math.sin(a.yaw_enu)
        Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return Reference(
            Rz @ ref.position + np.asarray(a.origin_enu),
            Rz @ ref.velocity,
            Rz @ ref.acceleration,
            Rz @ ref.jerk,
            Rz @ ref.snap,
        )

    def step(
        self,
        t_s: float,
        position_ned: Array,
        velocity_ned: Array,
        q_wxyz: Array,
        rates_frd: Array,
        accel_frd: Array | None = None,
        airborne: bool = True,
    ) -> Cycle:
        """Evaluate the law at autopilot time ``t_s`` (raises InvalidStateError on a bad state)."""
        assert self.anchor is not None, "start() first"
        ref = self.reference(t_s)
        att = paper_attitude(q_wxyz, rates_frd)
        pos = ned_to_enu(position_ned)
        vel = ned_to_enu(velocity_ned)
        g0 = self.ctrl.g
        dt_raw = 0.0 if self._t_prev is None else max(elapsed_s(t_s, self._t_prev), 0.0)
        dt = min(dt_raw, 0.05)
        self._t_prev = t_s
        kd = self.cfg.drag_per_mass
        v_drag = self._dob.v_hat if self._dob is not None and self._dob.p_hat is not None else vel
        self._update_hover(dt, att.n, accel_frd if airborne else None, kd * float(v_drag @ att.n))
        # Section V: g = g e3 + p̈_d, ġ = p_d⁽³⁾, g̈ = p_d⁽⁴⁾; deviation from the paper: plus the
        # drag feed-forward k_d ṗ_d and minus the disturbance estimate ŵ (module docstring)
        g = ref.acceleration + np.array([0.0, 0.0, g0])
        g_dot, g_ddot = ref.jerk, ref.snap
        if kd > 0:
            g = g + kd * ref.velocity
            g_dot = g_dot + kd * ref.acceleration
            g_ddot = g_ddot + kd * ref.jerk
        w_hat = np.zeros(3)
        if self._dob is not None:
            if airborne:
                # the thrust made: the command as the motors lag it, through the thrust model
                self._dob.update(min(dt_raw, 0.5), pos, (self._thrust_lag / self._k) * att.n, g0)
            else:
                self._dob.reset(pos, vel)
            # deviation from the paper: the law's velocity is the observer's (class docstring)
            vel = self._dob.v_hat
            w_hat, w_dot, w_ddot = self._dob.value()
            g, g_dot, g_ddot = g - w_hat, g_dot - w_dot, g_ddot - w_ddot
        p = pos - ref.position
        v = vel - ref.velocity
        out = self.ctrl.evaluate(p, v, att.n, att.omega, g, g_dot, g_ddot)
        lo, hi = self.cfg.thrust_limits
        thrust = float(np.clip(out.thrust * self._k, lo, hi))
        self._last_thrust = thrust
        if self.cfg.rate_source == "tau-cl":
            if self._omega_ref is None:
                self._omega_ref = att.omega.copy()
            w = self._omega_ref + dt * (out.tau - att.n * (att.n @ out.tau))
            self._omega_ref = w - att.n * (att.n @ w)
            w_cmd = self._omega_ref
        else:
            w_cmd = np.asarray(out.omega_cl)  # the law gives float 3-tuples
        yaw_rate = self._yaw_rate(att.yaw, ref)
        rates = body_rates_command_frd(att.R, w_cmd, yaw_rate)
        rates = np.clip(rates, -self.cfg.max_rate, self.cfg.max_rate)
        return Cycle(
            elapsed_s(t_s, self.anchor.t0_s) - self.cfg.takeoff_s,
            p,
            v,
            att.n,
            att.omega,
            g,
            g_dot,
            g_ddot,
            ref.position,
            pos,
            out,
            thrust,
            rates,
            yaw_rate,
            self.hover,
            w_hat,
        )

    def _yaw_rate(self, yaw: float, ref: Reference) -> float:
        """Yaw rate about the thrust axis (rad/s, counter-clockwise seen from above)."""
        assert self.anchor is not None
        target = self.anchor.yaw_enu
        ff = 0.0
        vx, vy = float(ref.velocity[0]), float(ref.velocity[1])
        if self.cfg.yaw == "follow" and math.hypot(vx, vy) > 0.2:
            target = math.atan2(vy, vx)
            ax, ay = float(ref.acceleration[0]), float(ref.acceleration[1])
            ff = (vx * ay - vy * ax) / (vx * vx + vy * vy)
        r = self.cfg.yaw_gain * float(wrap_pi(target - yaw)) + ff
        return max(-self.cfg.max_yaw_rate, min(self.cfg.max_yaw_rate, r))

    @property
    def hover(self) -> float:
        """The hover thrust in use (normalised, at the law's ``g``)."""
        return self._k * self.ctrl.g

    def _update_hover(
        self, dt: float, n: Array, accel_frd: Array | None, drag_along_n: float = 0.0
    ) -> None:
        """Thrust-model estimate from the IMU (:class:`HoverThrustKF`), on new samples only.

        ``f`` is the specific force along the thrust axis the IMU measures; estimating
        ``k = thrust_norm / f`` (not ``h = k g``) keeps the estimate unbiased when the law's ``g``
        differs from the local gravity. The accelerometer feels the drag too: along the thrust
        axis ``f = T − k_d vᵀn``, so ``drag_along_n = k_d vᵀn`` (m/s²) is added back (in PX4 SIH
        a fit of its own log gives ``f ≈ 20.07 u − 0.96 vᵀn``: without it the estimate reads
        ~1.5 % high on the paper's route).
        """
        # the motors lag the command: compare the IMU with the command low-passed by ~50 ms
        self._thrust_lag += min(1.0, dt / 0.05) * (self._last_thrust - self._thrust_lag)
        self._dt_since_imu += dt
        if not self.cfg.estimate_hover or accel_frd is None or dt <= 0:
            return
        if self._last_imu is not None and np.array_equal(accel_frd, self._last_imu):
            return  # the same sample again (the IMU streams slower than the loop runs)
        dt_imu = min(self._dt_since_imu, 0.1)
        self._last_imu = np.array(accel_frd, dtype=float)
        self._dt_since_imu = 0.0
        f = -float(accel_frd[2]) + drag_along_n  # thrust per unit mass along the axis, m/s²
        if f < 0.5 * self.ctrl.g or n[2] < math.cos(math.radians(35)) or self._thrust_lag < 0.05:
            return  # on the ground, in free fall or steeply tilted: no information
        self._kf.update(dt_imu, self._thrust_lag, f)
        g0 = self.ctrl.g
        lo, hi = self.cfg.hover_bounds[0] / g0, self.cfg.hover_bounds[1] / g0
        self._k = float(np.clip(1.0 / self._kf.theta, lo, hi))
