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
quaternion re-normalised after each step. Plain floats and tuples: a 17-element state is far
faster in scalar Python than in small numpy arrays, and the same code is the numba kernel of the
compiled path (:mod:`sitl_mock._jit`).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

from sitl_mock._jit import buffer, kernel
from sitl_mock.vehicle import GRAVITY, VehicleParams

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

#: Rotor positions (x forward, y right, in units of arm/√2) and yaw-torque signs (+ for CCW).
ROTORS: tuple[tuple[float, float, float], ...] = (
    (1.0, 1.0, 1.0),
    (-1.0, -1.0, 1.0),
    (1.0, -1.0, -1.0),
    (-1.0, 1.0, -1.0),
)


#: The flat state's layout, where each part starts (the kernels' buffer, :class:`Quadrotor`):
#: position NED (m), velocity NED (m/s), the attitude quaternion (w, x, y, z), body rates FRD
#: (rad/s), the rotors' states ``u`` (0..1); RK4 integrates these :data:`N_STATE` numbers. The
#: buffers then hold the specific force FRD (m/s²) the step leaves. Module constants: numba
#: compiles them in as literals.
POS = 0
VEL = 3
QUAT = 6
RATES = 10
ROTOR_STATE = 13
N_STATE = 17
ACCEL = 17
N_BUFFER = 20
# each component's place, for the kernels (one index per read, no addition: on the pure path an
# addition costs as much as the read)
PX, PY, PZ = POS, POS + 1, POS + 2
VX, VY, VZ = VEL, VEL + 1, VEL + 2
QW, QX, QY, QZ = QUAT, QUAT + 1, QUAT + 2, QUAT + 3
RATE_P, RATE_Q, RATE_R = RATES, RATES + 1, RATES + 2
U0, U1, U2, U3 = ROTOR_STATE, ROTOR_STATE + 1, ROTOR_STATE + 2, ROTOR_STATE + 3
AX, AY, AZ = ACCEL, ACCEL + 1, ACCEL + 2


class BodyState(NamedTuple):
    """A snapshot of the ground truth, NED/FRD, SI (immutable; a named tuple, which CPython
    builds several times faster than a frozen dataclass, and two are made every physics step)."""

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
        # the flat state and the kernel's output (POS … ACCEL above): at rest, level at yaw_rad,
        # the accelerometer reading −g (FRD)
        x0 = [0.0] * N_BUFFER
        x0[QUAT : QUAT + 4] = q_from_euler(0.0, 0.0, yaw_rad)
        x0[AZ] = -GRAVITY
        self._x: Any = buffer(x0)
        self._xn: Any = buffer([0.0] * N_BUFFER)
        self.on_ground = True
        lx, ly = params.pitch_arm_m, params.roll_arm_m
        #: (x, y, yaw sign) of each rotor, flat (the kernel's argument)
        self._rotors: Any = buffer(c for rx, ry, sgn in ROTORS for c in (rx * lx, ry * ly, sgn))
        P = params
        self._consts: Any = buffer(
            (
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
        )
        #: the last snapshot, until the state moves (a step, a pose): a BodyState is immutable
        self._snapshot: BodyState | None = None

    # -- ground truth ---------------------------------------------------------------------------
    def state(self) -> BodyState:
        """A snapshot of the ground truth (the same object until the state moves)."""
        if self._snapshot is not None:
            return self._snapshot
        p, v, q, w, s, a = _snapshot_k(self._x)
        # BodyState(...) without the named tuple's Python-level __new__: the same object
        snap: BodyState = tuple.__new__(BodyState, (p, v, q, w, s, a, self.on_ground))
        self._snapshot = snap
        return snap

    def set_pose(
        self, position_ned: tuple[float, float, float], q_wxyz: tuple[float, float, float, float]
    ) -> None:
        """Place the vehicle at rest (tests and initial conditions)."""
        self._snapshot = None
        n = math.sqrt(sum(c * c for c in q_wxyz))
        x = self._x
        x[PX], x[PY], x[PZ] = (float(c) for c in position_ned)
        x[VX], x[VY], x[VZ] = 0.0, 0.0, 0.0
        x[QW], x[QX], x[QY], x[QZ] = (c / n for c in q_wxyz)
        x[RATE_P], x[RATE_Q], x[RATE_R] = 0.0, 0.0, 0.0
        self.on_ground = position_ned[2] >= 0.0

    def set_rates(self, rates_frd: tuple[float, float, float]) -> None:
        """Set the body rates directly (tests: torque-free spin)."""
        self._snapshot = None
        x = self._x
        x[RATE_P], x[RATE_Q], x[RATE_R] = (float(c) for c in rates_frd)

    # -- dynamics -------------------------------------------------------------------------------
    def step(
        self,
        dt_s: float,
        rotor_cmd: tuple[float, ...],
        wind_ned: tuple[float, float, float] = (0.0, 0.0, 0.0),
    ) -> None:
        """Advance by ``dt_s`` with normalised motor commands (clipped to [0, 1]): one RK4 step
        of :func:`rk4_step`, ground contact included."""
        self._snapshot = None
        c0, c1, c2, c3 = rotor_cmd
        w0, w1, w2 = wind_ned
        x, xn = self._x, self._xn
        self.on_ground = rk4_step(
            x, float(c0), float(c1), float(c2), float(c3), float(w0), float(w1), float(w2),
            self._consts, self._rotors, dt_s, self.on_ground, xn,
        )  # fmt: skip
        self._x, self._xn = xn, x


# -- the kernels (sitl_mock._jit: compiled with numba when it is installed, plain Python else) ----
_euler_k = kernel(euler_from_q)
_q_from_euler_k = kernel(q_from_euler)


@kernel
def derivative(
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
    s_cmd: tuple[float, float, float, float],
    wind: tuple[float, float, float],
    consts: tuple[float, ...],
    rotors: tuple[float, ...],
) -> tuple[float, ...]:
    """The state's derivative at a state given by its components (the position does not enter):
    SIH's forces and moments (the module docstring), scalar and unrolled over the four rotors.
    ``consts``: (m, T_max, Q_max, τ_m, 1 − k, k, KDV/m, KDW, Ix, Iy, Iz); ``rotors``: (x, y,
    yaw sign) of each rotor, flat."""
    m, Tmax, Qmax, tau_m, k_lin, k_sq, kd, kw, Ix, Iy, Iz = consts
    rx0, ry0, g0, rx1, ry1, g1, rx2, ry2, g2, rx3, ry3, g3 = rotors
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


@kernel
def _snapshot_k(x: Any) -> tuple[Vec3, Vec3, Quat, Vec3, Quat, Vec3]:
    """The flat state buffer (see :class:`Quadrotor`) as the BodyState's tuples: position,
    velocity, attitude, rates, rotors, specific force (one call, not twenty Python indexings)."""
    return (
        (x[PX], x[PY], x[PZ]),
        (x[VX], x[VY], x[VZ]),
        (x[QW], x[QX], x[QY], x[QZ]),
        (x[RATE_P], x[RATE_Q], x[RATE_R]),
        (x[U0], x[U1], x[U2], x[U3]),
        (x[AX], x[AY], x[AZ]),
    )


@kernel
def _clip01_k(x: float) -> float:
    m = x if x > 0.0 else 0.0
    return m if m < 1.0 else 1.0


@kernel
def rk4_step(
    x: Any,
    u0: float,
    u1: float,
    u2: float,
    u3: float,
    w0: float,
    w1: float,
    w2: float,
    consts: Any,
    rotors: Any,
    dt_s: float,
    was_on_ground: bool,
    out: Any,
) -> bool:
    """One classical RK4 step of the flat state (:data:`POS` … :data:`N_STATE`: p, v, q, Ω, the
    rotors' states) under the motor commands ``u`` (clipped to [0, 1], NaN/inf: 0) and the wind
    ``w`` (NED), then the quaternion re-normalised, the rotor states clipped to [0, 1] and the
    ground contact (at or below z = 0 moving down: on the ground, level, still; landed before
    and after: no sliding or turning).
    Writes the new state and the specific force (FRD, at :data:`ACCEL`) to ``out``; returns
    whether the vehicle is on the ground. ``x``, ``out``: :func:`sitl_mock._jit.buffer` vectors
    of :data:`N_BUFFER`; ``consts``, ``rotors``: see :func:`derivative`."""
    f = derivative
    u = (
        _clip01_k(u0) if math.isfinite(u0) else 0.0,
        _clip01_k(u1) if math.isfinite(u1) else 0.0,
        _clip01_k(u2) if math.isfinite(u2) else 0.0,
        _clip01_k(u3) if math.isfinite(u3) else 0.0,
    )
    wd = (w0, w1, w2)
    h2 = 0.5 * dt_s
    # the state's components, numbered as the derivative's (x2, z, does not enter it)
    x0, x1 = x[PX], x[PY]
    x3, x4, x5 = x[VX], x[VY], x[VZ]
    x6, x7, x8, x9 = x[QW], x[QX], x[QY], x[QZ]
    x10, x11, x12 = x[RATE_P], x[RATE_Q], x[RATE_R]
    x13, x14 = x[U0], x[U1]
    x15, x16 = x[U2], x[U3]
    c = (
        consts[0], consts[1], consts[2], consts[3], consts[4], consts[5], consts[6],
        consts[7], consts[8], consts[9], consts[10],
    )  # fmt: skip
    r = (
        rotors[0], rotors[1], rotors[2], rotors[3], rotors[4], rotors[5], rotors[6],
        rotors[7], rotors[8], rotors[9], rotors[10], rotors[11],
    )  # fmt: skip
    k1 = f(x3, x4, x5, x6, x7, x8, x9, x10, x11, x12, x13, x14, x15, x16, u, wd, c, r)
    _, _, _, a3, a4, a5, a6, a7, a8, a9, a10, a11, a12, a13, a14, a15, a16 = k1
    k2 = f(
        x3 + h2 * a3, x4 + h2 * a4, x5 + h2 * a5, x6 + h2 * a6, x7 + h2 * a7,
        x8 + h2 * a8, x9 + h2 * a9, x10 + h2 * a10, x11 + h2 * a11, x12 + h2 * a12,
        x13 + h2 * a13, x14 + h2 * a14, x15 + h2 * a15, x16 + h2 * a16, u, wd, c, r,
    )  # fmt: skip
    _, _, _, a3, a4, a5, a6, a7, a8, a9, a10, a11, a12, a13, a14, a15, a16 = k2
    k3 = f(
        x3 + h2 * a3, x4 + h2 * a4, x5 + h2 * a5, x6 + h2 * a6, x7 + h2 * a7,
        x8 + h2 * a8, x9 + h2 * a9, x10 + h2 * a10, x11 + h2 * a11, x12 + h2 * a12,
        x13 + h2 * a13, x14 + h2 * a14, x15 + h2 * a15, x16 + h2 * a16, u, wd, c, r,
    )  # fmt: skip
    _, _, _, a3, a4, a5, a6, a7, a8, a9, a10, a11, a12, a13, a14, a15, a16 = k3
    k4 = f(
        x3 + dt_s * a3, x4 + dt_s * a4, x5 + dt_s * a5, x6 + dt_s * a6, x7 + dt_s * a7,
        x8 + dt_s * a8, x9 + dt_s * a9, x10 + dt_s * a10, x11 + dt_s * a11,
        x12 + dt_s * a12, x13 + dt_s * a13, x14 + dt_s * a14, x15 + dt_s * a15,
        x16 + dt_s * a16, u, wd, c, r,
    )  # fmt: skip
    h6 = dt_s / 6.0
    for i in range(N_STATE):  # the derivative's tuple is in the state's order
        out[i] = x[i] + h6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i])
    n2, n3, n4, n5 = out[PZ], out[VX], out[VY], out[VZ]
    n6, n7, n8, n9 = out[QW], out[QX], out[QY], out[QZ]
    qn = math.sqrt(n6**2 + n7**2 + n8**2 + n9**2)
    n6, n7, n8, n9 = n6 / qn, n7 / qn, n8 / qn, n9 / qn
    for i in range(ROTOR_STATE, ROTOR_STATE + 4):
        out[i] = _clip01_k(out[i])
    # Specific force in body FRD (what an accelerometer reads): thrust + drag, no gravity.
    an = (n3 - x3) / dt_s
    ae = (n4 - x4) / dt_s
    ad = (n5 - x5) / dt_s - GRAVITY
    on_ground = not (n2 < 0.0 or (n2 == 0.0 and n5 < 0.0))
    if on_ground:  # at or below z = 0 moving down: sit on the ground, level, still
        yaw = _euler_k((n6, n7, n8, n9))[2]
        n6, n7, n8, n9 = _q_from_euler_k(0.0, 0.0, yaw)
        out[PZ] = 0.0
        out[VX], out[VY], out[VZ] = 0.0, 0.0, 0.0
        out[RATE_P], out[RATE_Q], out[RATE_R] = 0.0, 0.0, 0.0
        if was_on_ground:  # static friction: a landed vehicle neither slides nor turns
            out[PX], out[PY] = x0, x1
            n6, n7, n8, n9 = x6, x7, x8, x9
        an, ae, ad = 0.0, 0.0, -GRAVITY
    out[QW], out[QX], out[QY], out[QZ] = n6, n7, n8, n9
    w, qx, qy, qz = n6, n7, n8, n9
    # Rᵀ (an, ae, ad) with R = rotation_ned_frd(q), column by column
    out[AX] = (
        (1 - 2 * (qy * qy + qz * qz)) * an + (2 * (qx * qy + w * qz)) * ae
        + (2 * (qx * qz - w * qy)) * ad
    )  # fmt: skip
    out[AY] = (
        (2 * (qx * qy - w * qz)) * an + (1 - 2 * (qx * qx + qz * qz)) * ae
        + (2 * (qy * qz + w * qx)) * ad
    )  # fmt: skip
    out[AZ] = (
        (2 * (qx * qz + w * qy)) * an + (2 * (qy * qz - w * qx)) * ae
        + (1 - 2 * (qx * qx + qy * qy)) * ad
    )  # fmt: skip
    return on_ground
