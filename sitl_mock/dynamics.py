"""Rigid-body quadrotor dynamics, integrated natively in NED (inertial) and FRD (body).

Conventions (PX4's): position/velocity in local NED (m, m/s, z down, ground at z = 0);
attitude as the quaternion ``q_wxyz`` rotating body FRD into NED (``v_ned = R(q) v_frd``);
body rates ``rates_frd`` (rad/s: roll, pitch, yaw). Thrust acts along body −z (up).

Model (PX4 SIH's quadrotor, ``simulator_sih/sih.cpp``): 6-DOF rigid body with the gyroscopic term
``Ω × IΩ``; four rotors in PX4's quad-X layout (1 front-right CCW, 2 rear-left CCW, 3 front-left
CW, 4 rear-right CW), each ``roll_arm_m`` off the x axis and ``pitch_arm_m`` off the y axis; the
rotor state ``u ∈ [0, 1]`` follows the motor command with the first-order lag ``T_TAU``; per-rotor
thrust ``T(u)`` (SIH: ``T_max u``, see :meth:`VehicleParams.rotor_thrust_n`) and yaw torque
``Q_max T(u) / T_max``; linear drag ``−KDV (v − wind)``; angular damping ``−KDW Ω``; ground contact
at z = 0 (no sinking, no bouncing). Fixed-step classical RK4 with the
quaternion re-normalised after each step. Plain floats: a 17-element state is far faster in
scalar Python than in small numpy arrays.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sitl_mock.vehicle import GRAVITY, VehicleParams

#: Rotor positions (x forward, y right, in units of arm/√2) and yaw-torque signs (+ for CCW).
ROTORS: tuple[tuple[float, float, float], ...] = (
    (1.0, 1.0, 1.0),
    (-1.0, -1.0, 1.0),
    (1.0, -1.0, -1.0),
    (-1.0, 1.0, -1.0),
)


def _clip01(x: float) -> float:
    """``min(1, max(0, x))`` as comparisons: the same result without two builtin calls."""
    m = x if x > 0.0 else 0.0
    return m if m < 1.0 else 1.0


@dataclass(frozen=True, slots=True)
class BodyState:
    """A snapshot of the ground truth, NED/FRD, SI."""

    position_ned: tuple[float, float, float]
    velocity_ned: tuple[float, float, float]
    q_wxyz: tuple[float, float, float, float]
    rates_frd: tuple[float, float, float]
    #: The rotors' state ``u`` (0..1): the motor commands after their first-order lag.
    rotor_speed: tuple[float, float, float, float]
    accel_frd: tuple[float, float, float]
    on_ground: bool


def rotation_ned_frd(
    q: tuple[float, float, float, float],
) -> tuple[tuple[float, float, float], ...]:
    """``R`` with ``v_ned = R v_frd`` for the unit quaternion ``q_wxyz``."""
    w, x, y, z = q
    return (
        (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )


def euler_from_q(q: tuple[float, float, float, float]) -> tuple[float, float, float]:
    """Roll, pitch, yaw (rad, ZYX, as MAVLink's ATTITUDE) of ``q_wxyz``."""
    w, x, y, z = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def q_from_euler(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """``q_wxyz`` of ZYX Euler angles (rad)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


class Quadrotor:
    """The integrator of the rigid body, the rotors and the ground contact."""

    def __init__(self, params: VehicleParams, yaw_rad: float = 0.0) -> None:
        self.params = params
        # Layout of the flat state: p(0:3) v(3:6) q(6:10) Ω(10:13) s(13:17).
        self._x: list[float] = [0.0] * 6 + list(q_from_euler(0.0, 0.0, yaw_rad)) + [0.0] * 7
        self._accel_frd = (0.0, 0.0, -GRAVITY)
        self.on_ground = True
        lx, ly = params.pitch_arm_m, params.roll_arm_m
        self._rotor_xy = tuple((rx * lx, ry * ly, sgn) for rx, ry, sgn in ROTORS)
        P = params
        self._consts: tuple[float, ...] = (
            P.mass_kg,
            P.max_thrust_per_rotor_n,
            P.max_torque_per_rotor_nm,
            P.motor_time_constant_s,
            1.0 - P.thrust_curve_quadratic,
            P.thrust_curve_quadratic,
            P.linear_drag_n_per_m_s / P.mass_kg,
            P.angular_damping_nm_per_rad_s,
            *P.inertia_kg_m2,
        )
        #: the last snapshot, until the state moves (a step, a pose): a BodyState is immutable
        self._snapshot: BodyState | None = None

    # -- ground truth ---------------------------------------------------------------------------
    def state(self) -> BodyState:
        """A snapshot of the ground truth (the same object until the state moves)."""
        if self._snapshot is not None:
            return self._snapshot
        x = self._x
        self._snapshot = BodyState(
            (x[0], x[1], x[2]),
            (x[3], x[4], x[5]),
            (x[6], x[7], x[8], x[9]),
            (x[10], x[11], x[12]),
            (x[13], x[14], x[15], x[16]),
            self._accel_frd,
            self.on_ground,
        )
        return self._snapshot

    def set_pose(
        self, position_ned: tuple[float, float, float], q_wxyz: tuple[float, float, float, float]
    ) -> None:
        """Place the vehicle at rest (tests and initial conditions)."""
        self._snapshot = None
        self._x[0:3] = position_ned
        self._x[3:6] = (0.0, 0.0, 0.0)
        n = math.sqrt(sum(c * c for c in q_wxyz))
        self._x[6:10] = [c / n for c in q_wxyz]
        self._x[10:13] = (0.0, 0.0, 0.0)
        self.on_ground = position_ned[2] >= 0.0

    def set_rates(self, rates_frd: tuple[float, float, float]) -> None:
        """Set the body rates directly (tests: torque-free spin)."""
        self._snapshot = None
        self._x[10:13] = rates_frd

    # -- dynamics -------------------------------------------------------------------------------
    def _f(
        self,
        v0: float,
        v1: float,
        v2: float,
        w: float,
        qx: float,
        qy: float,
        qz: float,
        p: float,
        q: float,
        r: float,
        s0: float,
        s1: float,
        s2: float,
        s3: float,
        s_cmd: tuple[float, ...],
        wind: tuple[float, float, float],
    ) -> tuple[float, ...]:
        """The derivative at a state given by its components (the position does not enter).

        Scalar and unrolled over the four rotors (the hot loop of the mock: four calls per
        step); the arithmetic is term for term that of the loop it replaced, so the results
        are the same to the last bit."""
        (
            m,
            Tmax,
            Qmax,
            tau_m,
            k_lin,
            k_sq,
            kd,
            kw,
            Ix,
            Iy,
            Iz,
        ) = self._consts
        (rx0, ry0, g0), (rx1, ry1, g1), (rx2, ry2, g2), (rx3, ry3, g3) = self._rotor_xy
        f0 = k_lin * s0 + k_sq * s0 * s0  # T(u) / T_max
        f1 = k_lin * s1 + k_sq * s1 * s1
        f2 = k_lin * s2 + k_sq * s2 * s2
        f3 = k_lin * s3 + k_sq * s3 * s3
        T0, T1, T2, T3 = Tmax * f0, Tmax * f1, Tmax * f2, Tmax * f3
        F = 0.0 + T0 + T1 + T2 + T3
        tx = 0.0 - ry0 * T0 - ry1 * T1 - ry2 * T2 - ry3 * T3
        ty = 0.0 + rx0 * T0 + rx1 * T1 + rx2 * T2 + rx3 * T3
        tz = 0.0 + g0 * Qmax * f0 + g1 * Qmax * f1 + g2 * Qmax * f2 + g3 * Qmax * f3
        # third column of R: body z (down) in NED; thrust is along −z_body
        r13 = 2 * (qx * qz + w * qy)
        r23 = 2 * (qy * qz - w * qx)
        r33 = 1 - 2 * (qx * qx + qy * qy)
        return (
            v0,
            v1,
            v2,
            -F * r13 / m - kd * (v0 - wind[0]),
            -F * r23 / m - kd * (v1 - wind[1]),
            -F * r33 / m + GRAVITY - kd * (v2 - wind[2]),
            0.5 * (-qx * p - qy * q - qz * r),  # q̇ = ½ q ⊗ (0, Ω)
            0.5 * (w * p + qy * r - qz * q),
            0.5 * (w * q + qz * p - qx * r),
            0.5 * (w * r + qx * q - qy * p),
            (tx - kw * p - (Iz - Iy) * q * r) / Ix,  # I Ω̇ = τ − Ω × IΩ − k_w Ω
            (ty - kw * q - (Ix - Iz) * r * p) / Iy,
            (tz - kw * r - (Iy - Ix) * p * q) / Iz,
            (s_cmd[0] - s0) / tau_m,
            (s_cmd[1] - s1) / tau_m,
            (s_cmd[2] - s2) / tau_m,
            (s_cmd[3] - s3) / tau_m,
        )

    def step(
        self,
        dt_s: float,
        rotor_cmd: tuple[float, ...],
        wind_ned: tuple[float, float, float] = (0.0, 0.0, 0.0),
    ) -> None:
        """Advance by ``dt_s`` with normalised motor commands (clipped to [0, 1])."""
        self._snapshot = None
        s_cmd = tuple(_clip01(c) if math.isfinite(c) else 0.0 for c in rotor_cmd)
        x = self._x
        f, u, wd = self._f, s_cmd, wind_ned
        h2 = 0.5 * dt_s
        # RK4; a stage's state x + h k is formed only where the derivative reads it (not the
        # position), each component as the list comprehension it replaced formed it
        _, _, _, x3, x4, x5, x6, x7, x8, x9, x10, x11, x12, x13, x14, x15, x16 = x
        k1 = f(x3, x4, x5, x6, x7, x8, x9, x10, x11, x12, x13, x14, x15, x16, u, wd)
        _, _, _, a3, a4, a5, a6, a7, a8, a9, a10, a11, a12, a13, a14, a15, a16 = k1
        k2 = f(
            x3 + h2 * a3, x4 + h2 * a4, x5 + h2 * a5, x6 + h2 * a6, x7 + h2 * a7,
            x8 + h2 * a8, x9 + h2 * a9, x10 + h2 * a10, x11 + h2 * a11, x12 + h2 * a12,
            x13 + h2 * a13, x14 + h2 * a14, x15 + h2 * a15, x16 + h2 * a16, u, wd,
        )  # fmt: skip
        _, _, _, a3, a4, a5, a6, a7, a8, a9, a10, a11, a12, a13, a14, a15, a16 = k2
        k3 = f(
            x3 + h2 * a3, x4 + h2 * a4, x5 + h2 * a5, x6 + h2 * a6, x7 + h2 * a7,
            x8 + h2 * a8, x9 + h2 * a9, x10 + h2 * a10, x11 + h2 * a11, x12 + h2 * a12,
            x13 + h2 * a13, x14 + h2 * a14, x15 + h2 * a15, x16 + h2 * a16, u, wd,
        )  # fmt: skip
        _, _, _, a3, a4, a5, a6, a7, a8, a9, a10, a11, a12, a13, a14, a15, a16 = k3
        k4 = f(
            x3 + dt_s * a3, x4 + dt_s * a4, x5 + dt_s * a5, x6 + dt_s * a6, x7 + dt_s * a7,
            x8 + dt_s * a8, x9 + dt_s * a9, x10 + dt_s * a10, x11 + dt_s * a11,
            x12 + dt_s * a12, x13 + dt_s * a13, x14 + dt_s * a14, x15 + dt_s * a15,
            x16 + dt_s * a16, u, wd,
        )  # fmt: skip
        h6 = dt_s / 6.0
        xn = [
            a + h6 * (b + 2 * c + 2 * d + e)
            for a, b, c, d, e in zip(x, k1, k2, k3, k4, strict=True)
        ]
        qn = math.sqrt(xn[6] ** 2 + xn[7] ** 2 + xn[8] ** 2 + xn[9] ** 2)
        xn[6], xn[7], xn[8], xn[9] = xn[6] / qn, xn[7] / qn, xn[8] / qn, xn[9] / qn
        xn[13], xn[14], xn[15], xn[16] = (
            _clip01(xn[13]),
            _clip01(xn[14]),
            _clip01(xn[15]),
            _clip01(xn[16]),
        )
        # Specific force in body FRD (what an accelerometer reads): thrust + drag, no gravity.
        an = (xn[3] - x[3]) / dt_s
        ae = (xn[4] - x[4]) / dt_s
        ad = (xn[5] - x[5]) / dt_s - GRAVITY
        was_on_ground = self.on_ground
        self._x = xn
        self._ground_contact()
        if was_on_ground and self.on_ground:
            # static friction: a landed vehicle neither slides nor turns
            xn[0], xn[1] = x[0], x[1]
            xn[6:10] = x[6:10]
        R = rotation_ned_frd((xn[6], xn[7], xn[8], xn[9]))
        if self.on_ground:
            an, ae, ad = 0.0, 0.0, -GRAVITY
        self._accel_frd = (
            R[0][0] * an + R[1][0] * ae + R[2][0] * ad,
            R[0][1] * an + R[1][1] * ae + R[2][1] * ad,
            R[0][2] * an + R[1][2] * ae + R[2][2] * ad,
        )

    def _ground_contact(self) -> None:
        """At or below z = 0 moving down: sit on the ground, level, still (no sink, no bounce)."""
        x = self._x
        if x[2] < 0.0 or (x[2] == 0.0 and x[5] < 0.0):
            self.on_ground = False
            return
        _, _, yaw = euler_from_q((x[6], x[7], x[8], x[9]))
        x[2] = 0.0
        x[3:6] = (0.0, 0.0, 0.0)
        x[6:10] = q_from_euler(0.0, 0.0, yaw)
        x[10:13] = (0.0, 0.0, 0.0)
        self.on_ground = True
