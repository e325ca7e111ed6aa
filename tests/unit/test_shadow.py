"""Shadow's parts without sockets: the listen-only link (judged by the bytes that reach the
transport, decoded by pymavlink), the setpoint reference (against the analytic motion it was
sampled from) and the comparison (against hand-computed differences)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from vt_offboard.errors import ConfigError
from vt_offboard.flightlog import COLUMNS
from vt_offboard.mavlink.signing import LinkSecurity
from vt_offboard.replay.shadow import MAX_GAP_S, compare
from vt_offboard.shadow import SHADOW_COLUMNS, ListenOnlyLink, SetpointReference, ShadowConfig

M = mavlink


class _Wire:
    """A transport that keeps every frame handed to it."""

    def __init__(self) -> None:
        self.frames: list[bytes] = []

    def send(self, data: bytes) -> None:
        self.frames.append(data)

    def recv(self, timeout_s: float) -> bytes:
        del timeout_s
        return b""

    def close(self) -> None:
        pass


def _decoded(frames: list[bytes]) -> list[Any]:
    rx = M.MAVLink(None)
    return [m for f in frames for m in (rx.parse_buffer(f) or [])]


def _forbidden(tx: Any) -> list[Any]:
    return [
        tx.set_attitude_target_encode(0, 1, 1, 128, [1, 0, 0, 0], 0.1, 0, 0, 0.5),
        tx.set_position_target_local_ned_encode(0, 1, 1, 1, 0, *([0.0] * 11)),
        tx.command_long_encode(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0),
        tx.command_long_encode(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 21196, 0, 0, 0, 0, 0),
        tx.command_long_encode(1, 1, M.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0),
        tx.param_set_encode(1, 1, b"MPC_THR_HOVER", 0.4, M.MAV_PARAM_TYPE_REAL32),
        tx.set_mode_encode(1, 1, 6 << 16),
    ]


def test_the_listen_only_link_refuses_every_command_and_passes_what_shadow_may_send() -> None:
    wire = _Wire()
    link = ListenOnlyLink(wire)
    tx = link.mav
    for msg in _forbidden(tx):
        assert link.send(msg) is False, msg.get_type()
    assert wire.frames == []  # nothing reached the transport
    assert link.counters["tx_refused_shadow"] == 7
    allowed = [
        tx.heartbeat_encode(M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID, 0, 0, 4),
        tx.command_long_encode(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 83, 2e4, 0, 0, 0, 0, 0),
        tx.param_request_read_encode(1, 1, b"MPC_THR_HOVER", -1),
    ]
    for msg in allowed:
        assert link.send(msg) is True
    got = _decoded(wire.frames)
    assert [m.get_type() for m in got] == ["HEARTBEAT", "COMMAND_LONG", "PARAM_REQUEST_READ"]
    assert got[1].command == M.MAV_CMD_SET_MESSAGE_INTERVAL
    assert dict(link.sent) == {"HEARTBEAT": 1, "COMMAND_LONG(511)": 1, "PARAM_REQUEST_READ": 1}


def test_shadow_refuses_to_hand_over_a_signing_key() -> None:
    with pytest.raises(ConfigError, match="SETUP_SIGNING"):
        ShadowConfig(security=LinkSecurity(signing_key=b"k" * 32, setup_signing=True))


def _motion(t: float) -> tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
    """An NED setpoint of constant acceleration: p0 + v t + a t² / 2."""
    p0, v, a = (1.0, -2.0, -3.0), (0.5, 1.5, -0.2), (0.3, -0.4, 0.1)
    pos = tuple(p0[i] + v[i] * t + 0.5 * a[i] * t * t for i in range(3))
    vel = tuple(v[i] + a[i] * t for i in range(3))
    return pos, vel, a


def _enu(x: tuple[float, ...]) -> tuple[float, float, float]:
    return (x[1], x[0], -x[2])


def test_the_fit_recovers_a_constant_acceleration_from_jittered_setpoints() -> None:
    """Setpoints at irregular times (a 50 Hz topic seen through a stream that skips and
    jitters), velocity and acceleration ignored: the fit's p, v, a at a later instant (15 ms
    after the newest) are the motion's, in ENU; jerk and snap are zero."""
    ref = SetpointReference("fit", window_s=0.3)
    rng = np.random.default_rng(3)
    t = 10.0
    ignore = M.POSITION_TARGET_TYPEMASK_VX_IGNORE | M.POSITION_TARGET_TYPEMASK_AX_IGNORE
    while t < 11.0:
        pos, _, _ = _motion(t)
        assert ref.add(t, ignore, pos, (math.nan,) * 3, (math.nan,) * 3)  # type: ignore[arg-type]
        t += float(rng.choice([0.02, 0.02, 0.04, 0.019, 0.021]))
    t_eval = ref.latest.t_s + 0.015  # type: ignore[union-attr]
    p, v, a, j, s = ref.at(t_eval)
    pos, vel, acc = _motion(t_eval)
    np.testing.assert_allclose(p, _enu(pos), atol=1e-9)
    np.testing.assert_allclose(v, _enu(vel), atol=1e-8)
    np.testing.assert_allclose(a, _enu(acc), atol=1e-6)
    assert j == (0.0, 0.0, 0.0) and s == (0.0, 0.0, 0.0)


def test_message_derivatives_are_the_fields_given_and_move_the_position_with_them() -> None:
    ref = SetpointReference("message", window_s=0.3)
    assert ref.add(5.0, 0, (1.0, 2.0, -3.0), (0.5, 0.0, -1.0), (0.0, 0.2, 0.0))
    p, v, a, _, _ = ref.at(5.1)
    assert v == pytest.approx(_enu((0.5, 0.0, -1.0)))
    assert a == pytest.approx(_enu((0.0, 0.2, 0.0)))
    moved = (1.0 + 0.05, 2.0 + 0.5 * 0.2 * 0.01, -3.0 - 0.1)
    assert p == pytest.approx(_enu(moved))


def test_setpoints_without_a_whole_position_or_out_of_order_are_refused() -> None:
    ref = SetpointReference("fit", window_s=0.3)
    nan3 = (math.nan,) * 3
    assert not ref.add(1.0, M.POSITION_TARGET_TYPEMASK_Z_IGNORE, (0.0, 0.0, -1.0), nan3, nan3)
    assert not ref.add(1.0, 0, (0.0, 0.0, math.nan), nan3, nan3)
    assert ref.add(2.0, 0, (0.0, 0.0, -1.0), nan3, nan3)
    assert not ref.add(2.0, 0, (0.0, 0.0, -1.0), nan3, nan3)
    assert dict(ref.refused) == {"no position": 2, "out of order": 1}


def test_as_a_trajectory_it_runs_on_the_route_clock_in_the_anchor_frame() -> None:
    """Anchored at t0 = 7 s, turned by 90° (the vehicle faces north): a setpoint 1 m north of
    the origin is 1 m ahead (x) on the route, at route time t − t0."""
    ref = SetpointReference("fit", window_s=0.3)
    ref.anchor(7.0, math.pi / 2)
    nan3 = (math.nan,) * 3
    ref.add(7.5, 0, (1.0, 0.0, -2.0), nan3, nan3)
    p, *_ = ref.sample_floats(0.5)
    assert p == pytest.approx((1.0, 0.0, 2.0))
    assert ref.sample(np.array([0.5, 0.6])).position.shape == (2, 3)


def _columns(t: Any) -> dict[str, Any]:
    n = len(t)
    c: dict[str, Any] = {k: np.full(n, np.nan) for k in (*COLUMNS, *SHADOW_COLUMNS)}
    c["t_s"] = t
    c["action"] = np.zeros(n)
    c["armed"] = np.ones(n)
    c["thrust_norm"] = 0.5 + 0.1 * (t - 100.0)
    for k, a in enumerate("xyz"):
        c[f"rate_cmd_{a}"] = (k + 1) * 0.2 * (t - 100.0)
    return c


def test_compare_takes_each_target_once_at_its_instant_and_skips_gaps_and_fallbacks() -> None:
    """Our command linear in time; the autopilot's targets half-way between cycles, 0.02 below
    ours in thrust and 0.1 rad/s below in roll: every difference is exactly that. A target in a
    gap longer than MAX_GAP_S, one next to a fallback cycle and one while disarmed are not
    compared."""
    n = 400
    t = 100.0 + 0.01 * np.arange(n)
    t[301:] += 2 * MAX_GAP_S  # a gap between rows 300 and 301
    c = _columns(t)
    c["action"][200] = 1.0  # a fallback
    c["armed"][100] = 0.0
    # a target every 5 rows, stamped half-way to the next row; rows repeat it until the next
    for i in range(0, n - 1, 5):
        tk = 0.5 * (t[i] + t[i + 1])
        ours_T = 0.5 + 0.1 * (tk - 100.0)
        ours_roll = 0.2 * (tk - 100.0)
        c["ap_t_s"][i + 1 : i + 6] = tk
        c["ap_thrust_norm"][i + 1 : i + 6] = ours_T - 0.02
        c["ap_rate_x"][i + 1 : i + 6] = ours_roll - 0.1
        c["ap_rate_y"][i + 1 : i + 6] = 0.4 * (tk - 100.0)
        c["ap_rate_z"][i + 1 : i + 6] = 0.6 * (tk - 100.0)
    out = compare(c, {"first_verdicts": {"fallback": {"t_s": t[200], "reason": "stale"}}})
    assert out["targets"] == 80
    # targets sit between rows i and i + 1 (i = 0, 5, …): skipped are i = 300 (the gap),
    # i = 200 (row 200 a fallback) and i = 100 (row 100 disarmed)
    assert out["compared"] == 80 - 3
    assert out["thrust_diff"]["mean"] == pytest.approx(0.02, abs=1e-9)
    assert out["thrust_diff"]["rms"] == pytest.approx(0.02, abs=1e-9)
    assert out["rate_diff_rad_s"]["roll"]["max_abs"] == pytest.approx(0.1, abs=1e-9)
    assert out["rate_diff_rad_s"]["pitch"]["max_abs"] == pytest.approx(0.0, abs=1e-9)
    assert out["fallback_cycles"] == 1 and out["law_cycles"] == n - 1
    assert out["first_verdicts"]["fallback"]["reason"] == "stale"
