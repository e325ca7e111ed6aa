"""THE frame boundary: MAVLink's NED (world) / FRD (body) ↔ the paper's z-up frame.

This is the only module that knows both conventions. The paper's frame here is **ENU** (x east,
y north, z up: ROS REP-103, what MAVROS uses) with the **FLU** body (x forward, y left, z up, the
thrust axis). ``C`` maps NED to ENU and ``B`` maps FRD to FLU; both are proper rotations and
their own inverses:

    C = [[0, 1, 0], [1, 0, 0], [0, 0, −1]]        B = diag(1, −1, −1)
    p_enu = C p_ned        R_enu_flu = C R_ned_frd B        Ω_flu = B Ω_frd

Then ``n = R_enu_flu e3`` (the paper's thrust axis) and the paper's angular velocity is
``ω = Π(n) R_enu_flu Ω_flu`` (Section V). A body-rate command is ``Ω_flu = R_enu_fluᵀ Π(n) ω_cmd``
plus a yaw rate about the thrust axis (body z), then back to FRD with ``B``.

Quaternions are ``q_wxyz`` (MAVLink's order) rotating FRD into NED. Yaw: MAVLink's ``yaw_ned``
is from north, clockwise seen from above; the paper frame's ``yaw_enu`` is from east,
counter-clockwise: ``yaw_enu = π/2 − yaw_ned``.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]

C_NED_ENU: Array = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
B_FRD_FLU: Array = np.diag([1.0, -1.0, -1.0])
_SQRT_HALF = math.sqrt(0.5)


def ned_to_enu(v_ned: ArrayLike) -> Array:
    """A world vector (position, velocity, acceleration) from NED to ENU; (3,) or (N, 3)."""
    v = np.asarray(v_ned, dtype=float)
    if v.shape == (3,):  # the per-cycle case: no stacking machinery
        return np.array([v[1], v[0], -v[2]])
    return np.stack([v[..., 1], v[..., 0], -v[..., 2]], axis=-1)


def enu_to_ned(v_enu: ArrayLike) -> Array:
    """A world vector from ENU to NED (the same swap: C is its own inverse)."""
    return ned_to_enu(v_enu)


def frd_to_flu(v_frd: ArrayLike) -> Array:
    """A body vector (rates, forces) from FRD to FLU; (3,) or (N, 3)."""
    v = np.asarray(v_frd, dtype=float)
    if v.shape == (3,):
        return np.array([v[0], -v[1], -v[2]])
    return np.stack([v[..., 0], -v[..., 1], -v[..., 2]], axis=-1)


def flu_to_frd(v_flu: ArrayLike) -> Array:
    """A body vector from FLU to FRD."""
    return frd_to_flu(v_flu)


def rotation_ned_frd(q_wxyz: ArrayLike) -> Array:
    """``R_ned_frd`` (``v_ned = R v_frd``) of unit q: (4,) → (3, 3), (N, 4) → (N, 3, 3)."""
    q = np.asarray(q_wxyz, dtype=float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=-1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=-1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1),
        ],
        axis=-2,
    )


def rotate_frd_to_ned(q_wxyz: ArrayLike, v_frd: ArrayLike) -> Array:
    """``R_ned_frd v`` for one (3,) vector: a body vector (FRD) into NED."""
    w, x, y, z = (float(c) for c in np.asarray(q_wxyz, dtype=float))
    return np.array(rotate_frd_to_ned_floats((w, x, y, z), floats3(v_frd)))


def rotate_frd_to_ned_floats(q_wxyz: tuple[float, float, float, float], v_frd: Vec3) -> Vec3:
    """:func:`rotate_frd_to_ned` on floats (unit ``q``): it runs on every ODOMETRY message."""
    w, x, y, z = q_wxyz
    a, b, c = v_frd
    return (
        (1 - 2 * (y * y + z * z)) * a + 2 * (x * y - w * z) * b + 2 * (x * z + w * y) * c,
        2 * (x * y + w * z) * a + (1 - 2 * (x * x + z * z)) * b + 2 * (y * z - w * x) * c,
        2 * (x * z - w * y) * a + 2 * (y * z + w * x) * b + (1 - 2 * (x * x + y * y)) * c,
    )


def rotation_enu_flu(q_wxyz_ned_frd: ArrayLike) -> Array:
    """``R_enu_flu = C R_ned_frd B`` (body FLU → world ENU) of a MAVLink attitude quaternion."""
    R = rotation_ned_frd(q_wxyz_ned_frd)
    return C_NED_ENU @ R @ B_FRD_FLU


def q_enu_flu_xyzw(w: float, x: float, y: float, z: float) -> tuple[float, float, float, float]:
    """The attitude FLU → ENU of a MAVLink ``q_wxyz`` (FRD → NED), in (x, y, z, w) order (the
    Foxglove view's): ``q_C ⊗ q_ned_frd ⊗ q_B = (w + z, x + y, x − y, w − z) / √2`` (w, x, y, z),
    with ``q_C = (0, 1, 1, 0)/√2`` (the half-turn about (1, 1, 0)/√2 that maps NED onto ENU) and
    ``q_B = (0, 1, 0, 0)`` (the half-turn about x that maps FRD onto FLU): the quaternion form of
    ``R_enu_flu = C R_ned_frd B`` (:func:`rotation_enu_flu`)."""
    s = _SQRT_HALF
    return (s * (x + y), s * (x - y), s * (w - z), s * (w + z))


def q_wxyz_from_euler_ned(roll: float, pitch: float, yaw: float) -> Array:
    """MAVLink ``q_wxyz`` (FRD → NED) of ZYX Euler angles (rad), as in ATTITUDE."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return np.array(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ]
    )


def yaw_ned_from_q(q_wxyz: ArrayLike) -> float | Array:
    """Heading (rad, from north, clockwise) of MAVLink attitude quaternions."""
    q = np.asarray(q_wxyz, dtype=float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return float(yaw) if yaw.ndim == 0 else yaw


def yaw_enu_from_ned(yaw_ned: float | Array) -> float | Array:
    """``yaw_enu = π/2 − yaw_ned``, wrapped to (−π, π]."""
    return (
        wrap_pi(np.pi / 2 - np.asarray(yaw_ned))
        if np.ndim(yaw_ned)
        else wrap_pi(math.pi / 2 - yaw_ned)
    )


def wrap_pi(a: float | Array) -> float | Array:
    """An angle wrapped to (−π, π]."""
    if np.ndim(a):
        wrapped: Array = -((np.pi - np.asarray(a, dtype=np.float64)) % (2 * np.pi)) + np.pi
        return wrapped
    return -((math.pi - float(a)) % (2 * math.pi)) + math.pi


class PaperAttitude(NamedTuple):
    """The paper's attitude variables of a MAVLink attitude (ENU/FLU).

    ``n`` is the thrust axis ``R e3``, ``omega`` the paper's ``Π(n) R Ω`` (rad/s, world ENU),
    ``omega_world`` the full ``R Ω``, ``R`` is ``R_enu_flu``, ``yaw`` the ENU heading of body x.
    """

    n: Array
    omega: Array
    omega_world: Array
    R: Array
    yaw: float


Vec3 = tuple[float, float, float]
#: a rotation matrix as its rows of floats
Rows3 = tuple[Vec3, Vec3, Vec3]


_F64 = np.dtype(np.float64)


def floats3(v: Any) -> Vec3:
    """A 3-vector as three Python floats (the per-cycle path: no numpy arithmetic after)."""
    if type(v) is tuple and len(v) == 3:
        a, b, c = v
        if type(a) is float and type(b) is float and type(c) is float:
            return (a, b, c)  # (three floats: a Vec3 already)
    elif type(v) is np.ndarray and v.dtype is _F64 and v.shape == (3,):
        a, b, c = v.tolist()
        return (a, b, c)
    a, b, c = _checked_vector(v, 3)
    return (a, b, c)


def _checked_vector(v: Any, n: int) -> list[float]:
    """``v`` as ``n`` Python floats, or ValueError naming what it is (off the per-cycle path:
    a (3, k) array would otherwise unpack into rows, a (3, 1) one pass unnoticed, and a None
    become NaN)."""
    try:
        arr = np.asarray(v)
    except (TypeError, ValueError) as exc:  # ragged
        raise ValueError(f"a {n}-vector of numbers was expected, got {v!r}") from exc
    if arr.shape != (n,):
        raise ValueError(f"a {n}-vector was expected, got an array of shape {arr.shape}")
    if arr.dtype.kind not in "iuf":
        raise ValueError(f"a {n}-vector of numbers was expected, got {v!r}")
    out: list[float] = arr.astype(float).tolist()
    return out


def ned_to_enu_floats(v_ned: ArrayLike) -> Vec3:
    """:func:`ned_to_enu` of one vector, as floats."""
    n, e, d = floats3(v_ned)
    return (e, n, -d)


def paper_attitude_floats(
    q_wxyz: ArrayLike, rates_frd: ArrayLike
) -> tuple[Vec3, Vec3, Vec3, Rows3, float]:
    """:func:`paper_attitude` as floats: ``(n, ω, R Ω, R_enu_flu rows, yaw)``.

    Scalar arithmetic: this runs on every control cycle, where small numpy calls dominate."""
    q: Any = q_wxyz
    if type(q) is tuple and len(q) == 4:
        w, x, y, z = q
        if not (type(w) is float and type(x) is float and type(y) is float and type(z) is float):
            w, x, y, z = _checked_vector(q, 4)
    elif type(q) is np.ndarray and q.dtype is _F64 and q.shape == (4,):
        w, x, y, z = q.tolist()
    else:
        w, x, y, z = _checked_vector(q, 4)
    k = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w * k, x * k, y * k, z * k
    r00, r01, r02 = 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)
    r10, r11, r12 = 2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)
    r20, r21, r22 = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
    # R_enu_flu = C R_ned_frd B: rows 0 and 1 swapped, row 2 negated; columns 1 and 2 negated
    R = ((r10, -r11, -r12), (r00, -r01, -r02), (-r20, r21, r22))
    p, q, r = floats3(rates_frd)
    wx, wy, wz = (
        r10 * p + r11 * q + r12 * r,
        r00 * p + r01 * q + r02 * r,
        -(r20 * p + r21 * q + r22 * r),
    )
    nx, ny, nz = -r12, -r02, r22
    d = nx * wx + ny * wy + nz * wz
    return (
        (nx, ny, nz),
        (wx - d * nx, wy - d * ny, wz - d * nz),
        (wx, wy, wz),
        R,
        math.atan2(r00, r10),
    )


def enu_to_ned_floats(v_enu: ArrayLike) -> Vec3:
    """:func:`enu_to_ned` of one vector, as floats."""
    e, n, u = floats3(v_enu)
    return (n, e, -u)


def q_wxyz_of_thrust_axis(n_enu: Vec3) -> tuple[float, float, float, float]:
    """The MAVLink ``q_wxyz`` (FRD → NED) of the attitude whose thrust axis (body FLU z) is the
    unit ``n_enu``, reached from level at ENU heading 0 (body x east) by the shortest rotation
    (about ``e3 × n``; about x when ``n = −e3``): the attitude of a model that carries ``n``
    alone, without a heading (the campaign's reduced state).

    ``q_enu_flu = (cos θ/2, sin θ/2 · a)`` with ``cos θ = n_z``, ``a = e3 × n / ‖e3 × n‖``; then
    the inverse of :func:`q_enu_flu_xyzw`'s map: ``w = (W + Z)/√2``, ``x = (X + Y)/√2``,
    ``y = (X − Y)/√2``, ``z = (W − Z)/√2``."""
    nx, ny, nz = n_enu
    s_axis = math.sqrt(nx * nx + ny * ny)  # ‖e3 × n‖ = sin θ
    c_half = math.sqrt(max(0.0, 0.5 * (1.0 + nz)))
    s_half = math.sqrt(max(0.0, 0.5 * (1.0 - nz)))
    if s_axis > 1e-12:
        ax, ay = -ny / s_axis, nx / s_axis  # e3 × n = (−n_y, n_x, 0)
    else:
        ax, ay = (1.0, 0.0) if nz < 0 else (0.0, 0.0)
    W, X, Y, Z = c_half, s_half * ax, s_half * ay, 0.0
    r = _SQRT_HALF
    return (r * (W + Z), r * (X + Y), r * (X - Y), r * (W - Z))


def body_frd_to_world_enu_floats(R_enu_flu: Rows3, v_frd: Vec3) -> Vec3:
    """A body vector (FRD) in the world's ENU axes: ``R B v`` (:func:`world_enu_to_body_frd_floats`
    undone), ``R`` the rows of ``R_enu_flu``."""
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = R_enu_flu
    x, y, z = v_frd[0], -v_frd[1], -v_frd[2]
    return (
        a00 * x + a01 * y + a02 * z,
        a10 * x + a11 * y + a12 * z,
        a20 * x + a21 * y + a22 * z,
    )


def world_enu_to_body_frd_floats(R_enu_flu: Rows3, v_enu: Vec3) -> Vec3:
    """A world vector (ENU) in the body's FRD axes: ``B Rᵀ v`` (a specific force as the IMU
    reads it), ``R`` the rows of ``R_enu_flu``."""
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = R_enu_flu
    v0, v1, v2 = v_enu
    return (
        a00 * v0 + a10 * v1 + a20 * v2,
        -(a01 * v0 + a11 * v1 + a21 * v2),
        -(a02 * v0 + a12 * v1 + a22 * v2),
    )


def paper_state_floats(
    position_ned: ArrayLike, velocity_ned: ArrayLike, q_wxyz: ArrayLike, rates_frd: ArrayLike
) -> tuple[Vec3, Vec3, Vec3, Vec3, Rows3, float]:
    """One estimate in the paper's frame, as floats: ``(p, v, n, ω, R_enu_flu rows, yaw)``
    (:func:`ned_to_enu_floats` of the position and the velocity, m and m/s, and
    :func:`paper_attitude_floats`), in one call: the control cycle's whole way in."""
    n, omega, _, R, yaw = paper_attitude_floats(q_wxyz, rates_frd)
    pn, pe, pd = floats3(position_ned)
    vn, ve, vd = floats3(velocity_ned)
    return (pe, pn, -pd), (ve, vn, -vd), n, omega, R, yaw


def paper_attitude(q_wxyz: ArrayLike, rates_frd: ArrayLike) -> PaperAttitude:
    """``n = R e3`` and ``ω = Π(n) R Ω`` (Section V) of a MAVLink quaternion and FRD body rates."""
    n, omega, omega_world, R, yaw = paper_attitude_floats(q_wxyz, rates_frd)
    return PaperAttitude(np.array(n), np.array(omega), np.array(omega_world), np.array(R), yaw)


def body_rates_command_frd_floats(R_enu_flu: Rows3, omega_cmd: Vec3, yaw_rate_up: float) -> Vec3:
    """:func:`body_rates_command_frd` with R as rows of floats and ``ω_cmd`` as floats."""
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = R_enu_flu
    w0, w1, w2 = omega_cmd
    d = a02 * w0 + a12 * w1 + a22 * w2  # nᵀω_cmd, n = R e3
    p0, p1, p2 = w0 - a02 * d, w1 - a12 * d, w2 - a22 * d  # Π(n) ω_cmd
    # Ω_flu = Rᵀ Π(n) ω_cmd with its z replaced by the yaw rate; Ω_frd = B Ω_flu
    return (a00 * p0 + a10 * p1 + a20 * p2, -(a01 * p0 + a11 * p1 + a21 * p2), -yaw_rate_up)


def body_rates_command_frd(R_enu_flu: Array, omega_cmd: ArrayLike, yaw_rate_up: float) -> Array:
    """FRD body-rate command (rad/s) for the paper's ``ω_cmd`` (world ENU) and a yaw rate.

    ``Ω_flu = Rᵀ Π(n) ω_cmd + yaw_rate_up e3``: only ``Π(n) ω_cmd`` moves the thrust axis (the
    paper's note under (25)); the rate about the thrust axis is the separate yaw law
    (``yaw_rate_up`` > 0 turns counter-clockwise seen from above). Then ``Ω_frd = B Ω_flu``.
    """
    R = np.asarray(R_enu_flu, dtype=float).tolist()
    rows: Rows3 = (floats3(R[0]), floats3(R[1]), floats3(R[2]))
    return np.array(body_rates_command_frd_floats(rows, floats3(omega_cmd), yaw_rate_up))


def q_wxyz_level(yaw_ned: float) -> Array:
    """MAVLink quaternion of a level attitude at a heading (fallback setpoints)."""
    return q_wxyz_from_euler_ned(0.0, 0.0, yaw_ned)


def paper_attitude_batch(q_wxyz: ArrayLike, rates_frd: ArrayLike) -> tuple[Array, Array, Array]:
    """Vectorised :func:`paper_attitude`: ``(n, ω, R_enu_flu)`` for (N, 4) and (N, 3) inputs."""
    q = np.asarray(q_wxyz, dtype=float)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    R = C_NED_ENU @ rotation_ned_frd(q) @ B_FRD_FLU
    n = R[:, :, 2]
    w = np.einsum("nij,nj->ni", R, frd_to_flu(rates_frd))
    omega = w - n * np.einsum("ni,ni->n", n, w)[:, None]
    return n, omega, R


def body_rates_command_frd_batch(R_enu_flu: Array, omega_cmd: ArrayLike) -> Array:
    """Vectorised :func:`body_rates_command_frd` without the yaw term (roll/pitch rates, FRD)."""
    n = R_enu_flu[:, :, 2]
    w = np.asarray(omega_cmd, dtype=float)
    w_perp = w - n * np.einsum("ni,ni->n", n, w)[:, None]
    body = np.einsum("nji,nj->ni", R_enu_flu, w_perp)
    body[:, 2] = 0.0
    return frd_to_flu(body)
