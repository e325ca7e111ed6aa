"""The law in the loop: an estimate (NED/FRD) in, a thrust + body-rate command (FRD) out.

Pure: no I/O and no clock; time is the autopilot's, handed in. It anchors the trajectory where
the flight starts (origin at the vehicle, x along its heading; or the autopilot's local frame),
forms the paper's tracking error ``p = p_Q − p_d``, ``v = v_Q − ṗ_d``, ``g = g e3 + p̈_d``
(Section V), evaluates the law, and turns ``T^cl`` and ``ω^cl`` (or ``τ^cl`` integrated) into
MAVLink's normalised thrust and FRD body rates, with a yaw-rate law about the thrust axis and
an online hover-thrust estimate.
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


@dataclass(frozen=True, slots=True)
class FlightConfig:
    """How the law's outputs become a MAVLink command.

    ``hover_thrust`` (0..1) is the normalised thrust that balances gravity; ``thrust_norm =
    T / g × hover_thrust`` (clipped to ``thrust_limits``). ``rate_source``: ``omega-cl`` sends
    ``ω^cl`` (25); ``tau-cl`` integrates ``τ^cl`` (31) into a rate reference. ``yaw``: ``hold`` the
    start heading or ``follow`` the reference velocity, with a P law (``yaw_gain``, 1/s) and a rate
    limit (rad/s). ``frame``: ``start`` anchors the trajectory at the vehicle; ``local`` reads it
    in the autopilot's local frame (ENU of its NED origin). ``takeoff_s``: the route is preceded
    by a :class:`RunUp` of that length from rest at the start point (0: none).
    """

    hover_thrust: float = 0.5
    estimate_hover: bool = True
    hover_bounds: tuple[float, float] = (0.1, 0.9)
    hover_tau_s: float = 2.0
    thrust_limits: tuple[float, float] = (0.0, 1.0)
    rate_source: Literal["omega-cl", "tau-cl"] = "omega-cl"
    yaw: Literal["hold", "follow"] = "hold"
    yaw_gain: float = 1.0
    max_yaw_rate: float = 1.0
    max_rate: float = 3.0
    frame: Literal["start", "local"] = "start"
    takeoff_s: float = 6.0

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
        if not (math.isfinite(self.takeoff_s) and self.takeoff_s >= 0):
            raise ConfigError(f"takeoff duration must be ≥ 0 s, got {self.takeoff_s}")
        if not (
            self.yaw_gain >= 0
            and self.max_yaw_rate > 0
            and self.max_rate > 0
            and self.hover_tau_s > 0
        ):
            raise ConfigError(
                "yaw gain ≥ 0, rate limits > 0 and the hover time constant > 0 are required"
            )


@dataclass(frozen=True, slots=True)
class Anchor:
    """Where the route lives: ``p_world = origin + Rz(yaw) p_traj(t − t0)`` (ENU, m, rad, s)."""

    origin_enu: tuple[float, float, float]
    yaw_enu: float
    t0_s: float


class Cycle(NamedTuple):
    """One evaluation: the law's inputs and outputs (paper frame) and the command (MAVLink).

    ``t_traj_s`` is the route's clock: negative during the run-up, 0 where the route begins.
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


class RunUp:
    """A C⁴ run-up from rest at the anchor into the route's initial state.

    One degree-9 polynomial per axis on ``[0, T]`` with value and derivatives 1..4 zero at 0 and
    equal to ``p_d⁽ᵏ⁾(0)``, k = 0..4, at ``T``: the reference is C⁴ everywhere, so neither the
    take-off nor the hand-over to a route that starts moving (the paper's ``ṗ_d(0) = [2, 0, 0]``)
    asks for a jump in velocity (which ``ω^cl`` would turn into a burst of body rate).
    """

    def __init__(self, traj: Trajectory, duration_s: float) -> None:
        self.T = duration_s
        ref0 = traj.sample(0.0)
        end = np.stack(
            [ref0.position, ref0.velocity, ref0.acceleration, ref0.jerk, ref0.snap]
        )  # (5, 3)
        A = np.zeros((10, 10))
        for d in range(5):  # rows: derivative d at 0 and at T of Σ c_k t^k
            for k in range(10):
                A[d, k] = math.perm(k, d) * (0.0 ** (k - d) if k >= d else 0.0)
                A[5 + d, k] = math.perm(k, d) * duration_s ** (k - d) if k >= d else 0.0
        rhs = np.vstack([np.zeros((5, 3)), end])
        self.coef = np.linalg.solve(A, rhs)  # (10, 3)

    def sample(self, t_s: float) -> Reference:
        """Position and derivatives at ``t_s ∈ [0, T]`` (clamped)."""
        t = min(max(t_s, 0.0), self.T)
        out = []
        for d in range(5):
            w = np.array([math.perm(k, d) * t ** (k - d) if k >= d else 0.0 for k in range(10)])
            out.append(w @ self.coef)
        return Reference(*out)


class FlightLaw:
    """State → command for one flight. ``start`` anchors it; ``step`` evaluates it."""

    def __init__(
        self, controller: VectorThrustController, trajectory: Trajectory, config: FlightConfig
    ) -> None:
        self.ctrl = controller
        self.traj = trajectory
        self.cfg = config
        self.anchor: Anchor | None = None
        self.hover = config.hover_thrust
        self._omega_ref: Array | None = None
        self._t_prev: float | None = None
        self._thrust_lag = config.hover_thrust
        self._last_thrust = config.hover_thrust
        self._runup = RunUp(trajectory, config.takeoff_s) if config.takeoff_s > 0 else None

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
        tt = t_s - a.t0_s - self.cfg.takeoff_s
        if tt >= 0 or self._runup is None:
            ref = self.traj.sample(max(0.0, tt))
        else:
            ref = self._runup.sample(tt + self.cfg.takeoff_s)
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
        p = pos - ref.position
        v = ned_to_enu(velocity_ned) - ref.velocity
        g0 = self.ctrl.g
        g = ref.acceleration + np.array([0.0, 0.0, g0])
        out = self.ctrl.evaluate(p, v, att.n, att.omega, g, ref.jerk, ref.snap)
        dt = 0.0 if self._t_prev is None else min(max(t_s - self._t_prev, 0.0), 0.05)
        self._t_prev = t_s
        self._update_hover(dt, att.n, accel_frd if airborne else None)
        lo, hi = self.cfg.thrust_limits
        thrust = float(np.clip(out.thrust / g0 * self.hover, lo, hi))
        self._last_thrust = thrust
        if self.cfg.rate_source == "tau-cl":
            if self._omega_ref is None:
                self._omega_ref = att.omega.copy()
            w = self._omega_ref + dt * (out.tau - att.n * (att.n @ out.tau))
            self._omega_ref = w - att.n * (att.n @ w)
            w_cmd = self._omega_ref
        else:
            w_cmd = out.omega_cl
        yaw_rate = self._yaw_rate(att.yaw, ref)
        rates = body_rates_command_frd(att.R, w_cmd, yaw_rate)
        rates = np.clip(rates, -self.cfg.max_rate, self.cfg.max_rate)
        return Cycle(
            t_s - self.anchor.t0_s - self.cfg.takeoff_s,
            p,
            v,
            att.n,
            att.omega,
            g,
            ref.jerk,
            ref.snap,
            ref.position,
            pos,
            out,
            thrust,
            rates,
            yaw_rate,
            self.hover,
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

    def _update_hover(self, dt: float, n: Array, accel_frd: Array | None) -> None:
        """Hover-thrust estimate from the IMU: ``h ≈ thrust_norm · g / f_thrust`` (low-passed)."""
        # the motors lag the command: compare the IMU with the command low-passed by ~50 ms
        self._thrust_lag += min(1.0, dt / 0.05) * (self._last_thrust - self._thrust_lag)
        if not self.cfg.estimate_hover or accel_frd is None or dt <= 0:
            return
        f = -float(accel_frd[2])  # specific force along the thrust axis, m/s²
        if f < 0.5 * self.ctrl.g or n[2] < math.cos(math.radians(35)):
            return  # on the ground, in free fall or steeply tilted: no information
        h_meas = self._thrust_lag * self.ctrl.g / f
        lo, hi = self.cfg.hover_bounds
        self.hover = float(
            np.clip(self.hover + dt / self.cfg.hover_tau_s * (h_meas - self.hover), lo, hi)
        )
