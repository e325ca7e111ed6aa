"""The mock autopilot's own outer loops, for the modes it flies itself (Hold, Land, Takeoff,
attitude setpoints, ArduPilot's climb-rate thrust): PX4-style cascade in NED/FRD.

position P → velocity PID → acceleration → thrust vector (tilt-limited) → attitude quaternion →
attitude P on the quaternion error → body-rate setpoint for :mod:`sitl_mock.rate_loop`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from sitl_mock.dynamics import BodyState, euler_from_q
from sitl_mock.vehicle import GRAVITY

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


def q_mul(a: Quat, b: Quat) -> Quat:
    """Hamilton product ``a ⊗ b`` of ``q_wxyz`` quaternions."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def q_conj(q: Quat) -> Quat:
    """Conjugate (inverse of a unit quaternion)."""
    return (q[0], -q[1], -q[2], -q[3])


def attitude_rates(q: Quat, q_sp: Quat, gain: Vec3 = (6.5, 6.5, 2.8)) -> Vec3:
    """Body-rate setpoint (FRD, rad/s) from the quaternion error, as PX4's AttitudeControl (P)."""
    qe = q_mul(q_conj(q), q_sp)
    s = 2.0 if qe[0] >= 0 else -2.0
    return (gain[0] * s * qe[1], gain[1] * s * qe[2], gain[2] * s * qe[3])


def q_from_thrust_dir(body_z_ned: Vec3, yaw: float) -> Quat:
    """The attitude whose body z (down) is ``body_z_ned`` (unit) with heading ``yaw`` (rad)."""
    zb = body_z_ned
    yc = (-math.sin(yaw), math.cos(yaw), 0.0)
    xb = _cross(yc, zb)
    nx = math.sqrt(xb[0] * xb[0] + xb[1] * xb[1] + xb[2] * xb[2])
    xb = (math.cos(yaw), math.sin(yaw), 0.0) if nx < 1e-6 else (xb[0] / nx, xb[1] / nx, xb[2] / nx)
    yb = _cross(zb, xb)
    # rotation matrix columns xb, yb, zb → quaternion
    m00, m01, m02 = xb[0], yb[0], zb[0]
    m10, m11, m12 = xb[1], yb[1], zb[1]
    m20, m21, m22 = xb[2], yb[2], zb[2]
    tr = m00 + m11 + m22
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        q = (0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s)
    elif m00 > m11 and m00 > m22:
        s = math.sqrt(1.0 + m00 - m11 - m22) * 2
        q = ((m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s)
    elif m11 > m22:
        s = math.sqrt(1.0 + m11 - m00 - m22) * 2
        q = ((m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s)
    else:
        s = math.sqrt(1.0 + m22 - m00 - m11) * 2
        q = ((m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s)
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def _cross(a: Vec3, b: Vec3) -> Vec3:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@dataclass
class PositionController:
    """Position/velocity cascade in NED giving an attitude and a normalised thrust."""

    hover_thrust: float
    kp_pos: Vec3 = (0.95, 0.95, 1.0)
    kp_vel: Vec3 = (1.8, 1.8, 4.0)
    ki_vel: Vec3 = (0.4, 0.4, 2.0)
    max_vel_xy_m_s: float = 5.0
    max_vel_up_m_s: float = 3.0
    max_vel_down_m_s: float = 1.5
    max_tilt_rad: float = math.radians(35.0)
    _integ: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])

    def reset(self) -> None:
        """Clear the velocity integrators."""
        self._integ = [0.0, 0.0, 0.0]

    def update(
        self,
        dt_s: float,
        state: BodyState,
        pos_sp: Vec3 | None,
        vel_ff: Vec3,
        yaw_sp: float,
    ) -> tuple[Quat, float]:
        """``(q_sp, thrust_norm)``; ``pos_sp`` None on an axis means velocity control only."""
        p, v = state.position_ned, state.velocity_ned
        vel_sp = list(vel_ff)
        if pos_sp is not None:
            for i in range(3):
                if pos_sp[i] == pos_sp[i]:  # NaN: that axis is velocity-only
                    vel_sp[i] += self.kp_pos[i] * (pos_sp[i] - p[i])
        vxy = math.hypot(vel_sp[0], vel_sp[1])
        if vxy > self.max_vel_xy_m_s:
            vel_sp[0] *= self.max_vel_xy_m_s / vxy
            vel_sp[1] *= self.max_vel_xy_m_s / vxy
        vel_sp[2] = max(-self.max_vel_up_m_s, min(self.max_vel_down_m_s, vel_sp[2]))
        acc = []
        for i in range(3):
            e = vel_sp[i] - v[i]
            if not state.on_ground:
                self._integ[i] = max(-3.0, min(3.0, self._integ[i] + self.ki_vel[i] * e * dt_s))
            acc.append(self.kp_vel[i] * e + self._integ[i])
        # specific force wanted in NED: a − g e3, thrust along −body z
        f = (acc[0], acc[1], acc[2] - GRAVITY)
        fz = min(f[2], -0.2 * GRAVITY)  # always push up
        fxy_max = abs(fz) * math.tan(self.max_tilt_rad)
        fxy = math.hypot(f[0], f[1])
        fx, fy = f[0], f[1]
        if fxy > fxy_max:
            fx, fy = fx * fxy_max / fxy, fy * fxy_max / fxy
        norm = math.sqrt(fx * fx + fy * fy + fz * fz)
        body_z = (-fx / norm, -fy / norm, -fz / norm)  # thrust acts along −z_body
        q_sp = q_from_thrust_dir(body_z, yaw_sp)
        # collective projected on the current body z (R's third column), normalised by the
        # hover thrust
        w, x, y, z = state.q_wxyz
        proj = -(
            fx * (2 * (x * z + w * y)) + fy * (2 * (y * z - w * x)) + fz * (1 - 2 * (x * x + y * y))
        )
        thrust = max(0.0, min(1.0, proj / GRAVITY * self.hover_thrust))
        return q_sp, thrust


def heading(state: BodyState) -> float:
    """Yaw (rad) of the vehicle."""
    return euler_from_q(state.q_wxyz)[2]
