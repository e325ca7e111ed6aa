"""frames.py pins every sign: hover, roll right, pitch nose-up, yaw right, each both ways."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vt_offboard.frames import (
    body_rates_command_frd,
    enu_to_ned,
    floats3,
    flu_to_frd,
    frd_to_flu,
    ned_to_enu,
    paper_attitude,
    paper_attitude_batch,
    paper_attitude_floats,
    paper_state_floats,
    q_enu_flu_xyzw,
    q_wxyz_from_euler_ned,
    rotation_enu_flu,
    wrap_pi,
    yaw_enu_from_ned,
    yaw_ned_from_q,
)

A = math.radians(20)


def test_hover_thrust_axis_is_up_and_omega_zero() -> None:
    att = paper_attitude([1, 0, 0, 0], [0, 0, 0])
    np.testing.assert_allclose(att.n, [0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(att.omega, 0, atol=1e-15)


def test_position_north_east_down_maps_to_enu() -> None:
    np.testing.assert_allclose(ned_to_enu([1.0, 2.0, -3.0]), [2.0, 1.0, 3.0])  # 3 m up
    np.testing.assert_allclose(enu_to_ned(ned_to_enu([1.0, 2.0, -3.0])), [1.0, 2.0, -3.0])
    batch = ned_to_enu(np.array([[0, 0, 1.0], [1, 0, 0]]))
    np.testing.assert_allclose(batch, [[0, 0, -1.0], [0, 1, 0]])


@pytest.mark.parametrize("sign", [1, -1])
def test_the_cycles_way_in_maps_every_sign(sign: int) -> None:
    """Hand-worked: 1 m north, 2 m east, 3 m up, climbing at 0.5 m/s while moving east, rolled
    right by A while facing north: ENU p = (2, 1, 3), v = (1, 0, 0.5), n toward east, yaw π/2,
    and a roll rate about the body's forward axis (north) turns n about +y ENU (north)."""
    q = q_wxyz_from_euler_ned(sign * A, 0, 0)
    p, v, n, omega, _R, yaw = paper_state_floats(
        np.array([1.0, 2.0, -3.0]), np.array([0.0, 1.0, -0.5]), q, np.array([sign * 0.3, 0, 0])
    )
    assert p == (2.0, 1.0, 3.0) and v == (1.0, 0.0, 0.5)
    np.testing.assert_allclose(n, [sign * math.sin(A), 0, math.cos(A)], atol=1e-12)
    assert yaw == pytest.approx(math.pi / 2)
    np.testing.assert_allclose(omega, [0, sign * 0.3, 0], atol=1e-12)


@pytest.mark.parametrize("sign", [1, -1])
def test_roll_right_tilts_thrust_to_the_right(sign: int) -> None:
    """Facing north, a roll to the right (positive FRD roll) tilts n toward east (+x ENU)."""
    att = paper_attitude(q_wxyz_from_euler_ned(sign * A, 0, 0), [0, 0, 0])
    np.testing.assert_allclose(att.n, [sign * math.sin(A), 0, math.cos(A)], atol=1e-12)


@pytest.mark.parametrize("sign", [1, -1])
def test_pitch_nose_up_tilts_thrust_backwards(sign: int) -> None:
    """Facing north, nose up (positive FRD pitch) tilts n toward south (−y ENU)."""
    att = paper_attitude(q_wxyz_from_euler_ned(0, sign * A, 0), [0, 0, 0])
    np.testing.assert_allclose(att.n, [0, -sign * math.sin(A), math.cos(A)], atol=1e-12)


@pytest.mark.parametrize("sign", [1, -1])
def test_yaw_right_is_clockwise_seen_from_above(sign: int) -> None:
    q = q_wxyz_from_euler_ned(0, 0, sign * A)
    assert yaw_ned_from_q(q) == pytest.approx(sign * A)
    att = paper_attitude(q, [0, 0, sign * 0.5])  # positive FRD yaw rate = turning right
    assert att.yaw == pytest.approx(math.pi / 2 - sign * A)
    np.testing.assert_allclose(att.omega_world, [0, 0, -sign * 0.5], atol=1e-12)  # clockwise: −z up
    np.testing.assert_allclose(att.omega, 0, atol=1e-12)  # about the thrust axis: not the paper's ω


@pytest.mark.parametrize("sign", [1, -1])
def test_roll_rate_moves_n_like_the_paper_omega(sign: int) -> None:
    """ṅ = ω × n: a right roll rate facing north moves n toward east."""
    att = paper_attitude([1, 0, 0, 0], [sign * 0.3, 0, 0])
    n_dot = np.cross(att.omega, att.n)
    assert np.sign(n_dot[0]) == sign
    np.testing.assert_allclose(n_dot, [sign * 0.3, 0, 0], atol=1e-12)


def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of two q_wxyz (written out; independent of frames.py)."""
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def _qrot(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """q ⊗ (0, v) ⊗ q*: the body vector v (FRD) in NED, by quaternion algebra alone."""
    conj = np.array([q[0], -q[1], -q[2], -q[3]])
    return _qmul(_qmul(q, np.array([0.0, *v])), conj)[1:]


def _axis_angle(axis: list[float], angle: float) -> np.ndarray:
    return np.array([math.cos(angle / 2), *(math.sin(angle / 2) * np.asarray(axis, float))])


def _n_enu_by_hand(q: np.ndarray) -> np.ndarray:
    """The thrust axis (body up = −FRD z) in ENU: rotate −e3 by q, then (N, E, D) → (E, N, −D)."""
    n_ned = _qrot(q, np.array([0.0, 0.0, -1.0]))
    return np.array([n_ned[1], n_ned[0], -n_ned[2]])


def test_body_rate_command_moves_n_as_the_paper_omega_by_quaternion_kinematics() -> None:
    """Fly the command: integrate q̇ = ½ q ⊗ (0, Ω_frd) over ±h (quaternion algebra only) and
    differentiate the thrust axis numerically. ṅ must be ω_cmd × n (25), and the spin about n
    must be the yaw rate asked for (counter-clockwise seen from above is positive)."""
    rng = np.random.default_rng(3)
    h = 1e-5
    for _ in range(30):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        omega_cmd = rng.normal(size=3)
        yaw_up = float(rng.normal())
        R = rotation_enu_flu(q)
        cmd_frd = body_rates_command_frd(R, omega_cmd, yaw_up)
        rate = float(np.linalg.norm(cmd_frd))
        axis = cmd_frd / rate

        def n_at(
            t: float, q: np.ndarray = q, axis: np.ndarray = axis, rate: float = rate
        ) -> np.ndarray:
            return _n_enu_by_hand(_qmul(q, _axis_angle(list(axis), rate * t)))  # body-fixed axis

        n = n_at(0.0)
        n_dot = (n_at(h) - n_at(-h)) / (2 * h)
        np.testing.assert_allclose(n_dot, np.cross(omega_cmd, n), atol=1e-8)
        # spin about the thrust axis: the world angular velocity is q (0, Ω_frd) q*, in ENU
        w_ned = _qrot(q, cmd_frd)
        w_enu = np.array([w_ned[1], w_ned[0], -w_ned[2]])
        assert w_enu @ n == pytest.approx(yaw_up, abs=1e-12)


@pytest.mark.parametrize("sign", [1, -1])
def test_yaw_rate_command_sign(sign: int) -> None:
    R = rotation_enu_flu([1, 0, 0, 0])
    cmd = body_rates_command_frd(R, [0, 0, 0], sign * 0.4)  # counter-clockwise up = yaw left
    np.testing.assert_allclose(cmd, [0, 0, -sign * 0.4], atol=1e-15)


def test_command_drops_the_component_of_omega_along_n() -> None:
    R = rotation_enu_flu(q_wxyz_from_euler_ned(0.3, -0.2, 1.0))
    n = R[:, 2]
    cmd = body_rates_command_frd(R, 0.7 * n, 0.0)
    np.testing.assert_allclose(cmd, 0, atol=1e-12)


def test_yaw_conversions_and_wrap() -> None:
    assert yaw_enu_from_ned(0.0) == pytest.approx(math.pi / 2)  # north is +90° from east
    assert yaw_enu_from_ned(math.pi / 2) == pytest.approx(0.0)  # east
    # arrays: north, east, south-west (π/2 + 3π/4 = 5π/4 → −3π/4, wrapped)
    np.testing.assert_allclose(
        yaw_enu_from_ned(np.array([0.0, math.pi / 2, -0.75 * math.pi])),
        [math.pi / 2, 0.0, -0.75 * math.pi],
        atol=1e-12,
    )
    assert wrap_pi(3 * math.pi) == pytest.approx(math.pi)
    assert wrap_pi(-3.5 * math.pi) == pytest.approx(0.5 * math.pi)
    np.testing.assert_allclose(wrap_pi(np.array([4.0, -4.0])), [4 - 2 * math.pi, -4 + 2 * math.pi])


def test_paper_attitude_agrees_with_quaternion_algebra() -> None:
    """n = −(q e3 q*) and ω_world = q Ω_frd q* (NED, then (N, E, D) → (E, N, −D)), ω = Π(n) ω_world,
    at random attitudes and rates: every term of paper_attitude (and of its batch form)."""
    from vt_offboard.frames import paper_attitude_batch

    rng = np.random.default_rng(7)
    qs, rates = rng.normal(size=(25, 4)), rng.normal(size=(25, 3))
    qs /= np.linalg.norm(qs, axis=1, keepdims=True)
    n_b, w_b, _ = paper_attitude_batch(qs, rates)
    for k, (q, rate) in enumerate(zip(qs, rates, strict=True)):
        n = _n_enu_by_hand(q)
        w_ned = _qrot(q, rate)
        w_world = np.array([w_ned[1], w_ned[0], -w_ned[2]])
        omega = w_world - n * (n @ w_world)
        att = paper_attitude(q, rate)
        np.testing.assert_allclose(att.n, n, atol=1e-12)
        np.testing.assert_allclose(att.omega_world, w_world, atol=1e-12)
        np.testing.assert_allclose(att.omega, omega, atol=1e-12)
        np.testing.assert_allclose(n_b[k], n, atol=1e-12)
        np.testing.assert_allclose(w_b[k], omega, atol=1e-12)
        fwd_ned = _qrot(q, np.array([1.0, 0.0, 0.0]))  # heading of body x, ENU: atan2(N, E)
        assert att.yaw == pytest.approx(math.atan2(fwd_ned[0], fwd_ned[1]), abs=1e-12)


def test_rotations_agree_with_quaternion_algebra() -> None:
    """rotation_ned_frd and rotate_frd_to_ned against q ⊗ (0, v) ⊗ q*, and q_wxyz_from_euler_ned
    against the ZYX product q_yaw ⊗ q_pitch ⊗ q_roll of axis-angle quaternions."""
    from vt_offboard.frames import rotate_frd_to_ned, rotation_ned_frd

    rng = np.random.default_rng(5)
    for _ in range(20):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        v = rng.normal(size=3)
        np.testing.assert_allclose(rotation_ned_frd(q) @ v, _qrot(q, v), atol=1e-12)
        np.testing.assert_allclose(rotate_frd_to_ned(q, v), _qrot(q, v), atol=1e-12)
        roll, pitch, yaw = rng.uniform(-1.5, 1.5, size=3)
        q_zyx = _qmul(
            _qmul(_axis_angle([0, 0, 1], yaw), _axis_angle([0, 1, 0], pitch)),
            _axis_angle([1, 0, 0], roll),
        )
        np.testing.assert_allclose(q_wxyz_from_euler_ned(roll, pitch, yaw), q_zyx, atol=1e-12)
        assert yaw_ned_from_q(q_zyx) == pytest.approx(yaw, abs=1e-12)  # |pitch| < π/2


# -- hand-worked rotations, every component ------------------------------------------------------
H = math.sqrt(0.5)  # cos 45° = sin 45°
C30, S30 = math.sqrt(3) / 2, 0.5
HAND = {
    # yaw 90° (facing east): q = (cos 45°, 0, 0, sin 45°). FRD x (forward) → east, y (right) →
    # south, z → down. FLU in ENU: forward = east = x, left = north = y, up = z: R_enu_flu = I.
    "yaw90": {
        "q": [H, 0.0, 0.0, H],
        "R_ned_frd": [[0, -1, 0], [1, 0, 0], [0, 0, 1]],
        "R_enu_flu": [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
        "n": [0, 0, 1],
        "yaw_enu": 0.0,
        # FRD rates (p, q, r) = (0.3, 0.2, 0.5) → FLU (0.3, −0.2, −0.5) = R Ω (R = I);
        # Π(e3) drops the yaw: ω = (0.3, −0.2, 0). ṅ = ω × e3 = (ω_y, −ω_x, 0) = (−0.2, −0.3, 0):
        # roll right facing east tilts n south (−y), nose up tilts it west (−x, backwards).
        "rates_frd": [0.3, 0.2, 0.5],
        "omega_world": [0.3, -0.2, -0.5],
        "omega": [0.3, -0.2, 0.0],
        "n_dot": [-0.2, -0.3, 0.0],
        # (1, 2, 3) FRD = 1 east + 2 south + 3 down: NED (−2, 1, 3)
        "v_frd": [1, 2, 3],
        "v_ned": [-2, 1, 3],
        # command ω = (0.1, 0.2, 0.3) ENU, yaw 0.4 up: Π(e3) ω = (0.1, 0.2, 0) = FLU (R = I);
        # body z = 0.4 (yaw up); FRD = (0.1, −0.2, −0.4)
        "omega_cmd": [0.1, 0.2, 0.3],
        "yaw_up": 0.4,
        "cmd_frd": [0.1, -0.2, -0.4],
    },
    # roll 90° right, facing north: q = (cos 45°, sin 45°, 0, 0). FRD x → north, y (right) →
    # down, z (down) → west. R_ned_frd columns: (1,0,0), (0,0,1), (0,−1,0). In ENU: forward =
    # north = (0,1,0), left = −right = up = (0,0,1), up = −(west) = east = (1,0,0): n = east.
    "roll90": {
        "q": [H, H, 0.0, 0.0],
        "R_ned_frd": [[1, 0, 0], [0, 0, -1], [0, 1, 0]],
        "R_enu_flu": [[0, 0, 1], [1, 0, 0], [0, 1, 0]],
        "n": [1, 0, 0],
        "yaw_enu": math.pi / 2,
        # FRD (0, −0.5, 0) → FLU (0, 0.5, 0): 0.5 × left axis = 0.5 × up: ω_world = (0, 0, 0.5),
        # orthogonal to n = east, so ω = ω_world; ṅ = (0,0,0.5) × (1,0,0) = (0, 0.5, 0): n swings
        # from east to north (counter-clockwise seen from above)
        "rates_frd": [0.0, -0.5, 0.0],
        "omega_world": [0, 0, 0.5],
        "omega": [0, 0, 0.5],
        "n_dot": [0, 0.5, 0],
        # (1, 2, 3) FRD = 1 north + 2 down + 3 west: NED (1, −3, 2)
        "v_frd": [1, 2, 3],
        "v_ned": [1, -3, 2],
        # ω = (0, 0.3, 0.2): ⊥ n already. FLU = Rᵀ ω = (fwd·ω, left·ω, up·ω) = (0.3, 0.2, 0);
        # body z ← yaw 0.1: FLU (0.3, 0.2, 0.1) → FRD (0.3, −0.2, −0.1)
        "omega_cmd": [0, 0.3, 0.2],
        "yaw_up": 0.1,
        "cmd_frd": [0.3, -0.2, -0.1],
    },
    # pitch 30° nose up, facing north: q = (cos 15°, 0, sin 15°, 0). R_ned_frd = Ry(30°) =
    # [[c, 0, s], [0, 1, 0], [−s, 0, c]]: forward → (c, 0, −s) (north and up), z → (s, 0, c).
    # In ENU: forward = (0, c, s), left = −east = (−1, 0, 0), up = −(s, 0, c)_NED → (0, −s, c).
    "pitch30": {
        "q": [math.cos(math.radians(15)), 0.0, math.sin(math.radians(15)), 0.0],
        "R_ned_frd": [[C30, 0, S30], [0, 1, 0], [-S30, 0, C30]],
        "R_enu_flu": [[0, -1, 0], [C30, 0, -S30], [S30, 0, C30]],
        "n": [0, -S30, C30],
        "yaw_enu": math.pi / 2,
        # FRD pitch rate 0.2 → FLU (0, −0.2, 0) = −0.2 × left = −0.2 (−1, 0, 0) = (0.2, 0, 0) ENU;
        # n·ω = 0; ṅ = (0.2,0,0) × (0, −s, c) = (0, −0.2 c, −0.2 s): more nose up, n further south
        "rates_frd": [0.0, 0.2, 0.0],
        "omega_world": [0.2, 0, 0],
        "omega": [0.2, 0, 0],
        "n_dot": [0, -0.2 * C30, -0.2 * S30],
        # (1, 2, 3) FRD = 1 (c, 0, −s) + 2 (0, 1, 0) + 3 (s, 0, c) = (c + 1.5, 2, −0.5 + 3c) NED
        "v_frd": [1, 2, 3],
        "v_ned": [C30 + 1.5, 2, -0.5 + 3 * C30],
        # ω = (0, 0, 1): Π(n) ω = e3 − c n = (0, c s, 1 − c²) = (0, c s, s²);
        # FLU = (fwd·, left·, up·) = (c·cs + s·s², 0, −s·cs + c·s²) = (s (c² + s²), 0, 0)
        #     = (s, 0, 0)
        # then body z ← yaw 0: FRD (0.5, 0, 0): a pure roll rate
        "omega_cmd": [0, 0, 1],
        "yaw_up": 0.0,
        "cmd_frd": [S30, 0, 0],
    },
}


@pytest.mark.parametrize("case", list(HAND))
def test_hand_worked_rotation_every_component(case: str) -> None:
    from vt_offboard.frames import (
        body_rates_command_frd_batch,
        paper_attitude_batch,
        rotate_frd_to_ned,
        rotation_ned_frd,
    )

    c = HAND[case]
    q = np.array(c["q"])
    roll, pitch, yaw = {"yaw90": (0, 0, 90), "roll90": (90, 0, 0), "pitch30": (0, 30, 0)}[case]
    atol = 1e-12
    q_euler = q_wxyz_from_euler_ned(math.radians(roll), math.radians(pitch), math.radians(yaw))
    np.testing.assert_allclose(q_euler, q, atol=atol)
    np.testing.assert_allclose(rotation_ned_frd(q), c["R_ned_frd"], atol=atol)
    np.testing.assert_allclose(rotation_enu_flu(q), c["R_enu_flu"], atol=atol)
    np.testing.assert_allclose(rotate_frd_to_ned(q, c["v_frd"]), c["v_ned"], atol=atol)
    att = paper_attitude(q, c["rates_frd"])
    np.testing.assert_allclose(att.R, c["R_enu_flu"], atol=atol)
    np.testing.assert_allclose(att.n, c["n"], atol=atol)
    np.testing.assert_allclose(att.omega_world, c["omega_world"], atol=atol)
    np.testing.assert_allclose(att.omega, c["omega"], atol=atol)
    np.testing.assert_allclose(np.cross(att.omega, att.n), c["n_dot"], atol=atol)
    assert att.yaw == pytest.approx(c["yaw_enu"], abs=atol)
    assert yaw_enu_from_ned(yaw_ned_from_q(q)) == pytest.approx(c["yaw_enu"], abs=atol)
    cmd = body_rates_command_frd(att.R, c["omega_cmd"], c["yaw_up"])
    np.testing.assert_allclose(cmd, c["cmd_frd"], atol=atol)
    # the vectorised forms (replay) on the same rows
    n_b, w_b, R_b = paper_attitude_batch(q[None], np.array([c["rates_frd"]], float))
    np.testing.assert_allclose(n_b[0], c["n"], atol=atol)
    np.testing.assert_allclose(w_b[0], c["omega"], atol=atol)
    np.testing.assert_allclose(R_b[0], c["R_enu_flu"], atol=atol)
    cmd_b = body_rates_command_frd_batch(R_b, np.array([c["omega_cmd"]], float))
    np.testing.assert_allclose(cmd_b[0], [c["cmd_frd"][0], c["cmd_frd"][1], 0.0], atol=atol)


# -- issue 23 item 6: what mutation testing showed untested ---------------------------------------
def test_body_vectors_frd_to_flu_one_and_many_by_hand() -> None:
    """B = diag(1, −1, −1): forward stays, right becomes left, down becomes up; B is its own
    inverse; rows of an (N, 3) array map the same way."""
    np.testing.assert_array_equal(frd_to_flu([1.0, 2.0, 3.0]), [1.0, -2.0, -3.0])
    np.testing.assert_array_equal(flu_to_frd([1.0, -2.0, -3.0]), [1.0, 2.0, 3.0])
    many = frd_to_flu(np.array([[1.0, 2.0, 3.0], [-4.0, 5.0, -6.0]]))
    np.testing.assert_array_equal(many, [[1.0, -2.0, -3.0], [-4.0, -5.0, 6.0]])


def test_heading_of_many_quaternions_is_an_array_and_of_one_a_float() -> None:
    qs = np.array([q_wxyz_from_euler_ned(0.0, 0.0, y) for y in (0.0, 0.5, -2.0)])
    yaw = yaw_ned_from_q(qs)
    assert isinstance(yaw, np.ndarray)
    np.testing.assert_allclose(yaw, [0.0, 0.5, -2.0], atol=1e-12)
    one = yaw_ned_from_q(qs[1])
    assert type(one) is float and one == pytest.approx(0.5)


@pytest.mark.parametrize(
    "v",
    [(1, 2.0, 3.0), (1.0, 2, 3.0), (1.0, 2.0, 3), np.array([1, 2, 3]), np.float32([1, 2, 3])],
)
def test_floats3_makes_three_python_floats_of_anything(v: object) -> None:
    out = floats3(v)
    assert out == (1.0, 2.0, 3.0) and all(type(c) is float for c in out)


@pytest.mark.parametrize(
    "v",
    [
        np.zeros((3, 2)),
        np.zeros((3, 1)),
        np.zeros(4),
        [1.0, 2.0],
        (1.0, 2.0),
        (1.0, 2.0, 3.0, 4.0),
        [1.0, "x", 2.0],
        [None, None, None],
        (None, 0.0, 0.0),
        [[1.0], 2.0, 3.0],
    ],
)
def test_floats3_refuses_what_is_no_3_vector_by_its_shape(v: object) -> None:
    """A (3, k) array once unpacked into its rows (and (3, 1) passed unnoticed); a None is no
    number (np.asarray(..., dtype=float) would make it NaN)."""
    with pytest.raises(ValueError, match="3-vector"):
        floats3(v)


def test_paper_attitude_floats_refuses_a_quaternion_of_another_shape() -> None:
    with pytest.raises(ValueError, match=r"4-vector.*\(4, 1\)"):
        paper_attitude_floats(np.ones((4, 1)), (0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match=r"3-vector.*\(3, 2\)"):
        paper_attitude_floats((1.0, 0.0, 0.0, 0.0), np.zeros((3, 2)))
    with pytest.raises(ValueError, match="4-vector of numbers"):
        paper_attitude_floats((1.0, None, 0.0, 0.0), (0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match=r"4-vector.*\(3,\)"):
        paper_attitude_floats((1.0, 0.0, 0.0), (0.0, 0.0, 0.0))


def test_an_integer_quaternion_tuple_is_read_as_floats() -> None:
    """(1, 0, 0, 0) as ints is the identity: n = e3, heading north (ENU yaw π/2)."""
    n, omega, _, _, yaw = paper_attitude_floats((1, 0, 0, 0), (0.0, 0.0, 0.0))
    assert n == (0.0, 0.0, 1.0) and omega == (0.0, 0.0, 0.0)
    assert yaw == pytest.approx(math.pi / 2)


def test_the_batch_attitude_normalises_its_quaternions() -> None:
    """2 × (a 20° roll quaternion) is the same attitude: n = (sin 20°, 0, cos 20°) ENU."""
    q = 2.0 * q_wxyz_from_euler_ned(A, 0.0, 0.0)
    n, omega, R = paper_attitude_batch(q[None, :], np.zeros((1, 3)))
    np.testing.assert_allclose(n[0], [math.sin(A), 0.0, math.cos(A)], atol=1e-12)
    np.testing.assert_allclose(R[0] @ R[0].T, np.eye(3), atol=1e-12)  # a rotation
    np.testing.assert_allclose(omega, 0.0, atol=1e-15)


def test_the_foxglove_attitude_is_r_enu_flu_as_a_quaternion() -> None:
    """Hand-worked: level facing north, body x (forward) is ENU y and body z is up, a +90° turn
    about z: (x, y, z, w) = (0, 0, √½, √½). Then, for random attitudes, the quaternion rotates
    each FLU axis where the MAVLink attitude puts it: FLU → FRD (y, z negated), FRD → NED by
    ``q`` (quaternion algebra, :func:`_qrot`), NED → ENU (x, y swapped, z negated), by hand."""
    s = math.sqrt(0.5)
    np.testing.assert_allclose(q_enu_flu_xyzw(1.0, 0.0, 0.0, 0.0), (0, 0, s, s), atol=1e-15)
    rng = np.random.default_rng(11)
    for _ in range(20):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        x, y, z, w = q_enu_flu_xyzw(*(float(c) for c in q))
        for axis in np.eye(3):
            ned = _qrot(q, axis * [1.0, -1.0, -1.0])
            enu = np.array([ned[1], ned[0], -ned[2]])
            np.testing.assert_allclose(_qrot(np.array([w, x, y, z]), axis), enu, atol=1e-12)
