"""The law in the loop (:class:`FlightLaw`): an estimate (NED/FRD) in, a thrust + body-rate
command (FRD) out.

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

The models it runs live beside it: :mod:`~vt_offboard.flight.start` (the start segment),
:mod:`~vt_offboard.flight.observer` (ŵ), :mod:`~vt_offboard.flight.drag` (k̂_d) and
:mod:`~vt_offboard.flight.hover` (the hover thrust); its settings are
:class:`~vt_offboard.settings.flight.FlightConfig`.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from vt_offboard.control import LawOutput, VectorThrustController
from vt_offboard.errors import required
from vt_offboard.flight.drag import DragEstimator
from vt_offboard.flight.hover import HoverThrustKF
from vt_offboard.flight.observer import DisturbanceObserver
from vt_offboard.flight.start import StartSegment
from vt_offboard.frames import (
    Rows3,
    Vec3,
    body_rates_command_frd_floats,
    floats3,
    ned_to_enu_floats,
    paper_attitude_floats,
    paper_state_floats,
)
from vt_offboard.settings.flight import FlightConfig
from vt_offboard.trajectory import Reference, ReferenceFloats, Trajectory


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
        anchor = required(self._anchor, "the route's anchor (start() first)")
        cfg = self.cfg
        t_rel = elapsed_s(t_s, anchor.t0_s)
        r_p, r_v, r_a, r_j, r_s = self._reference_after(t_rel, anchor)
        pos, vel, n, omega, R, yaw = paper_state_floats(
            position_ned, velocity_ned, q_wxyz, rates_frd
        )
        g0 = self.ctrl.g
        # (conditional expressions, not min/max: a builtin call costs more than the comparison;
        # the same results, NaN included)
        # The filters' clock never runs back: a sample that arrives after a timer cycle has
        # already been computed past its instant (late telemetry: the bridge's clock model ran
        # ahead) advances them by nothing, and the next step by the time from the latest instant
        # they reached; had it been set back, the interval between would be integrated twice
        # (ArduCopter SITL at -s 4, one late sample in 8: the observer and the drag estimate
        # biased along the velocity, 7 cm of RMS on the paper route instead of 3).
        t_prev = self._t_prev
        d = 0.0 if t_prev is None else elapsed_s(t_s, t_prev)
        dt_raw = 0.0 if d < 0.0 else d
        dt = 0.05 if dt_raw > 0.05 else dt_raw
        if d >= 0.0 or t_prev is None:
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
