"""The mock autopilot's own outer loops, for the modes it flies itself (Hold, Land, Takeoff,
attitude setpoints, ArduPilot's climb-rate thrust): PX4-style cascade in NED/FRD.

position P → velocity PID → acceleration → thrust vector (tilt-limited) → attitude quaternion →
attitude P on the quaternion error → body-rate setpoint for :mod:`sitl_mock.rate_loop`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from sitl_mock._jit import buffer, kernel
from sitl_mock.dynamics import BodyState, euler_from_q
from sitl_mock.vehicle import GRAVITY

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

# The gains buffer of :func:`position_step`, where each part starts (module constants: numba
# compiles them in as literals); three per part where per axis (NED):
G_KP_POS = 0  # position P (1/s)
G_KP_VEL = 3  # velocity P (1/s)
G_KI_VEL = 6  # velocity I (1/s²)
G_MAX_VEL_XY = 9  # the speed limits (m/s): horizontal, up, down
G_MAX_VEL_UP = 10
G_MAX_VEL_DOWN = 11
G_MAX_TILT = 12  # the tilt limit (rad)
G_HOVER_THRUST = 13  # the hover thrust (normalised)
N_G = 14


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
    """Body-rate setpoint (FRD, rad/s) from the quaternion error, as PX4's AttitudeControl (P).

    ``q_mul(q_conj(q), q_sp)`` written out (every physics step calls it: two calls fewer), the
    very same floating-point operations in the same order."""
    aw, ax, ay, az = q[0], -q[1], -q[2], -q[3]  # q_conj(q)
    bw, bx, by, bz = q_sp
    ew = aw * bw - ax * bx - ay * by - az * bz  # q_mul
    ex = aw * bx + ax * bw + ay * bz - az * by
    ey = aw * by - ax * bz + ay * bw + az * bx
    ez = aw * bz + ax * by - ay * bx + az * bw
    s = 2.0 if ew >= 0 else -2.0
    return (gain[0] * s * ex, gain[1] * s * ey, gain[2] * s * ez)


@kernel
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


@kernel
def _cross(a: Vec3, b: Vec3) -> Vec3:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@kernel
def _pmin(a: float, b: float) -> float:
    """Python's ``min(a, b)`` (``a`` unless ``b < a``: the same NaN behaviour in both paths)."""
    return b if b < a else a


@kernel
def _pmax(a: float, b: float) -> float:
    """Python's ``max(a, b)`` (``a`` unless ``b > a``)."""
    return b if b > a else a


@kernel
def position_step(
    dt_s: float,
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
    on_ground: bool,
    has_pos: bool,
    sp0: float,
    sp1: float,
    sp2: float,
    ff0: float,
    ff1: float,
    ff2: float,
    yaw_sp: float,
    g: Any,
    integ: Any,
) -> tuple[float, float, float, float, float]:
    """One step of the position/velocity cascade (NED): position P → velocity PI → specific
    force (always up, tilt-limited) → attitude with the heading ``yaw_sp`` and the collective
    projected on the current body z, normalised by the hover thrust. A NaN setpoint axis (or no
    position setpoint, ``has_pos`` false) is velocity-only. ``g``: the gains and limits (``G_*``
    above); ``integ``: the velocity integrators (NED), updated in the air.
    Returns ``q_sp`` (w, x, y, z) and the thrust."""
    vel_sp0, vel_sp1, vel_sp2 = ff0, ff1, ff2
    if has_pos:
        if not math.isnan(sp0):  # NaN: that axis is velocity-only
            vel_sp0 += g[G_KP_POS] * (sp0 - p0)
        if not math.isnan(sp1):
            vel_sp1 += g[G_KP_POS + 1] * (sp1 - p1)
        if not math.isnan(sp2):
            vel_sp2 += g[G_KP_POS + 2] * (sp2 - p2)
    vxy = math.hypot(vel_sp0, vel_sp1)
    max_xy = g[G_MAX_VEL_XY]
    if vxy > max_xy:
        vel_sp0 *= max_xy / vxy
        vel_sp1 *= max_xy / vxy
    vel_sp2 = _pmax(-g[G_MAX_VEL_UP], _pmin(g[G_MAX_VEL_DOWN], vel_sp2))
    e0, e1, e2 = vel_sp0 - v0, vel_sp1 - v1, vel_sp2 - v2
    if not on_ground:
        integ[0] = _pmax(-3.0, _pmin(3.0, integ[0] + g[G_KI_VEL] * e0 * dt_s))
        integ[1] = _pmax(-3.0, _pmin(3.0, integ[1] + g[G_KI_VEL + 1] * e1 * dt_s))
        integ[2] = _pmax(-3.0, _pmin(3.0, integ[2] + g[G_KI_VEL + 2] * e2 * dt_s))
    acc0 = g[G_KP_VEL] * e0 + integ[0]
    acc1 = g[G_KP_VEL + 1] * e1 + integ[1]
    acc2 = g[G_KP_VEL + 2] * e2 + integ[2]
    # specific force wanted in NED: a − g e3, thrust along −body z
    fz = _pmin(acc2 - GRAVITY, -0.2 * GRAVITY)  # always push up
    fxy_max = abs(fz) * math.tan(g[G_MAX_TILT])
    fxy = math.hypot(acc0, acc1)
    fx, fy = acc0, acc1
    if fxy > fxy_max:
        fx, fy = fx * fxy_max / fxy, fy * fxy_max / fxy
    norm = math.sqrt(fx * fx + fy * fy + fz * fz)
    body_z = (-fx / norm, -fy / norm, -fz / norm)  # thrust acts along −z_body
    q_sp = q_from_thrust_dir(body_z, yaw_sp)
    # collective projected on the current body z (R's third column), normalised by the hover
    # thrust
    w, x, y, z = qw, qx, qy, qz
    proj = -(
        fx * (2 * (x * z + w * y)) + fy * (2 * (y * z - w * x)) + fz * (1 - 2 * (x * x + y * y))
    )
    thrust = _pmax(0.0, _pmin(1.0, proj / GRAVITY * g[G_HOVER_THRUST]))
    return q_sp[0], q_sp[1], q_sp[2], q_sp[3], thrust


@dataclass
class PositionController:
    """Position/velocity cascade in NED giving an attitude and a normalised thrust
    (:func:`position_step`). The gains are read when the controller is made."""

    hover_thrust: float
    kp_pos: Vec3 = (0.95, 0.95, 1.0)
    kp_vel: Vec3 = (1.8, 1.8, 4.0)
    ki_vel: Vec3 = (0.4, 0.4, 2.0)
    max_vel_xy_m_s: float = 5.0
    max_vel_up_m_s: float = 3.0
    max_vel_down_m_s: float = 1.5
    max_tilt_rad: float = math.radians(35.0)
    _integ: Any = field(init=False)
    _g: Any = field(init=False)

    def __post_init__(self) -> None:
        self._g = buffer(
            (
                *self.kp_pos, *self.kp_vel, *self.ki_vel, self.max_vel_xy_m_s,
                self.max_vel_up_m_s, self.max_vel_down_m_s, self.max_tilt_rad,
                self.hover_thrust,
            )
        )  # fmt: skip
        self._integ = buffer((0.0, 0.0, 0.0))

    def reset(self) -> None:
        """Clear the velocity integrators."""
        self._integ[0] = self._integ[1] = self._integ[2] = 0.0

    def update(
        self,
        dt_s: float,
        state: BodyState,
        pos_sp: Vec3 | None,
        vel_ff: Vec3,
        yaw_sp: float,
    ) -> tuple[Quat, float]:
        """``(q_sp, thrust_norm)``; ``pos_sp`` None on an axis means velocity control only."""
        sp0, sp1, sp2 = pos_sp if pos_sp is not None else (0.0, 0.0, 0.0)
        ff0, ff1, ff2 = vel_ff
        # the state's p, v, q spread into the arguments (in C, not by ten Python unpackings)
        w, x, y, z, thrust = position_step(
            dt_s, *state.position_ned, *state.velocity_ned, *state.q_wxyz, state.on_ground,
            pos_sp is not None, float(sp0), float(sp1), float(sp2), float(ff0), float(ff1),
            float(ff2), float(yaw_sp), self._g, self._integ,
        )  # fmt: skip
        return (w, x, y, z), thrust


def heading(state: BodyState) -> float:
    """Yaw (rad) of the vehicle."""
    return euler_from_q(state.q_wxyz)[2]
