"""sitl_mock's MAVLink behaviour, rule by rule, over real UDP sockets (PX4 flavour by default)."""

from __future__ import annotations

import math
import os
import struct
import time

import pytest
from pymavlink import mavutil

from sitl_mock.mock import SitlMock
from sitl_mock.modes import Flavour
from tests.mock.client import Client
from tests.mock.conftest import SPEEDUP, make_mock, wait_ready, wait_sim

M = mavutil.mavlink
OFFBOARD, AUTO, LOITER, LAND = 6, 4, 3, 6


def _main_sub(custom_mode: int) -> tuple[int, int]:
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


def _prestream(client: Client, mock: SitlMock, thrust: float = 0.5) -> None:
    client.sp_thrust = thrust
    client.start_setpoints()
    wait_sim(mock, 1.2)


def test_heartbeat_px4_identity_and_custom_mode(px4) -> None:  # type: ignore[no-untyped-def]
    mock, c = px4
    hb = c.heartbeat()
    assert hb.autopilot == M.MAV_AUTOPILOT_PX4
    assert hb.type == M.MAV_TYPE_QUADROTOR
    assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert _main_sub(hb.custom_mode) == (AUTO, LOITER)  # Hold
    assert hb.system_status == M.MAV_STATE_STANDBY
    assert hb.get_srcSystem() == 1 and hb.get_srcComponent() == 1
    beats = c.of_type("HEARTBEAT")
    wait_sim(mock, 3.0)
    n = len(c.of_type("HEARTBEAT")) - len(beats)
    # 1 Hz: 3 in any 3 s of simulated time; the window is counted by arrival (the client's
    # clock), so a beat at either edge may fall in or out: 3 ± 1
    assert 2 <= n <= 4, f"{n} heartbeats in 3 simulated seconds"


def test_heartbeat_ardupilot_identity_and_guided_custom_mode(ardupilot) -> None:  # type: ignore[no-untyped-def]
    _, c = ardupilot
    hb = c.heartbeat()
    assert hb.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert c.command(M.MAV_CMD_DO_SET_MODE, 1, 4) == M.MAV_RESULT_ACCEPTED
    t0 = time.monotonic()
    hb = c.wait_for("HEARTBEAT", lambda m: m.custom_mode == 4, since=t0, timeout=2)
    assert hb.custom_mode == 4


def test_disarmed_may_select_offboard_without_setpoints_but_not_arm(px4) -> None:  # type: ignore[no-untyped-def]
    mock, c = px4
    assert c.set_mode_px4(OFFBOARD) == M.MAV_RESULT_ACCEPTED
    t0 = time.monotonic()
    # (a hang guard on the client's clock, as every wait_for timeout; the mode-change heartbeat
    # goes out on the next step. wait_for raises rather than return None: the assert repeats it)
    hb = c.wait_for("HEARTBEAT", lambda m: _main_sub(m.custom_mode)[0] == OFFBOARD, timeout=5)
    assert hb is not None
    assert c.arm() == M.MAV_RESULT_TEMPORARILY_REJECTED
    c.wait_for(
        "STATUSTEXT",
        lambda m: "offboard" in m.text.lower() and "denied" in m.text.lower(),
        since=t0,
    )
    assert not mock.autopilot.armed


def test_arming_in_offboard_with_setpoint_stream_is_accepted(px4) -> None:  # type: ignore[no-untyped-def]
    mock, c = px4
    assert c.set_mode_px4(OFFBOARD) == M.MAV_RESULT_ACCEPTED
    _prestream(c, mock)
    assert c.arm() == M.MAV_RESULT_ACCEPTED
    hb = c.wait_for("HEARTBEAT", lambda m: m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, timeout=5)
    assert hb.system_status == M.MAV_STATE_ACTIVE


def test_switching_to_offboard_while_armed_needs_the_stream(px4) -> None:  # type: ignore[no-untyped-def]
    mock, c = px4
    assert c.arm() == M.MAV_RESULT_ACCEPTED  # in Hold
    assert c.set_mode_px4(OFFBOARD) == M.MAV_RESULT_TEMPORARILY_REJECTED
    assert mock.autopilot.mode.name == "AUTO.LOITER"
    _prestream(c, mock)
    assert c.set_mode_px4(OFFBOARD) == M.MAV_RESULT_ACCEPTED


def test_one_setpoint_is_not_a_stream(px4) -> None:  # type: ignore[no-untyped-def]
    mock, c = px4
    assert c.set_mode_px4(OFFBOARD) == M.MAV_RESULT_ACCEPTED
    c.setpoint(0.5)
    wait_sim(mock, 0.2)
    assert c.arm() == M.MAV_RESULT_TEMPORARILY_REJECTED


@pytest.mark.parametrize(("action", "expected"), [(5, "AUTO.LOITER"), (4, "AUTO.LAND")])
def test_failsafe_after_the_offboard_loss_timeout(action: int, expected: str) -> None:
    with make_mock() as mock:
        c = Client(mock.address)
        try:
            wait_ready(mock)
            c.conn.mav.param_set_send(
                1,
                1,
                b"COM_OBL_RC_ACT",
                struct.unpack("<f", struct.pack("<i", action))[0],
                M.MAV_PARAM_TYPE_INT32,
            )
            c.wait_for("PARAM_VALUE", lambda m: m.param_id == "COM_OBL_RC_ACT")
            assert c.set_mode_px4(OFFBOARD) == M.MAV_RESULT_ACCEPTED
            _prestream(c, mock, thrust=0.6)
            assert c.arm() == M.MAV_RESULT_ACCEPTED
            wait_sim(mock, 1.5)  # airborne
            c.stop_setpoints()
            t_last = mock.autopilot.setpoint.t_s  # type: ignore[union-attr]
            while mock.autopilot.mode.name == "OFFBOARD":
                time.sleep(0.002)
            left_after = mock.autopilot.mode_since_s - t_last
            # COM_OF_LOSS_T = 1 s: the rule (t − t_last > 1 s) fires on the first physics step
            # past it, at most one 2.5 ms step late (1.0 + 4e-16 or 1.0025 in practice); 1e-9
            # for the rounding of simulated time
            assert 1.0 < left_after < 1.0 + 0.0025 + 1e-9, (
                f"left OFFBOARD {left_after:.3f} s after the last setpoint"
            )
            assert mock.autopilot.mode.name == expected
            c.wait_for("STATUSTEXT", lambda m: "failsafe" in m.text.lower())
            hb = c.wait_for(
                "HEARTBEAT", lambda m: m.system_status == M.MAV_STATE_CRITICAL, timeout=2
            )
            assert _main_sub(hb.custom_mode) == (AUTO, LOITER if action == 5 else LAND)
        finally:
            c.close()


def test_auto_disarm_when_armed_on_the_ground_without_takeoff(px4) -> None:  # type: ignore[no-untyped-def]
    mock, c = px4
    assert c.arm() == M.MAV_RESULT_ACCEPTED
    t_arm = mock.autopilot.armed_since_s
    while mock.autopilot.armed:
        time.sleep(0.01)
    # COM_DISARM_PRFLT = 10 s, checked on every 2.5 ms physics step (t − t_arm ≥ 10 s): 10.0
    # or 10.0025 s, as the rounding of simulated time lands; 1e-9 for that rounding
    assert mock.autopilot.armed_since_s - t_arm == pytest.approx(10.0, abs=0.0025 + 1e-9)
    c.wait_for("STATUSTEXT", lambda m: "disarmed" in m.text.lower())


def test_prearm_failure_is_refused_with_a_reason(px4) -> None:  # type: ignore[no-untyped-def]
    _, c = px4
    c.conn.mav.param_set_send(
        1,
        1,
        b"MOCK_PREARM_FAIL",
        struct.unpack("<f", struct.pack("<i", 1))[0],
        M.MAV_PARAM_TYPE_INT32,
    )
    c.wait_for("PARAM_VALUE", lambda m: m.param_id == "MOCK_PREARM_FAIL")
    t0 = time.monotonic()
    assert c.arm() == M.MAV_RESULT_TEMPORARILY_REJECTED
    c.wait_for("STATUSTEXT", lambda m: m.text.startswith("Arming denied"), since=t0)
    status = c.wait_for("SYS_STATUS", since=time.monotonic())
    assert not status.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK


def test_land_mode_lands_then_disarms(px4) -> None:  # type: ignore[no-untyped-def]
    mock, c = px4
    assert c.arm() == M.MAV_RESULT_ACCEPTED
    assert c.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 2.0) == M.MAV_RESULT_ACCEPTED
    wait_sim(mock, 5.0)
    # Takeoff hands over to Hold within 0.1 m of the altitude (Autopilot._control) and Hold
    # keeps the take-off's point, as PX4's Loiter: 1.9928 m after 5 s (the last 0.1 m still
    # settling on the cascade's slowest pole); 2 cm is 3× the 7 mm left, and a Hold at the
    # height it was caught at (1.90 m) fails
    assert mock.truth().position_ned[2] == pytest.approx(-2.0, abs=0.02)
    assert mock.autopilot.mode.name == "AUTO.LOITER"
    assert c.command(M.MAV_CMD_NAV_LAND) == M.MAV_RESULT_ACCEPTED
    c.wait_for("EXTENDED_SYS_STATE", lambda m: m.landed_state == M.MAV_LANDED_STATE_LANDING)
    deadline = time.monotonic() + 20
    while mock.autopilot.armed and time.monotonic() < deadline:
        time.sleep(0.02)
    assert not mock.autopilot.armed
    assert mock.truth().on_ground
    c.wait_for(
        "EXTENDED_SYS_STATE",
        lambda m: m.landed_state == M.MAV_LANDED_STATE_ON_GROUND,
        since=time.monotonic(),
    )


def test_hold_keeps_position_in_the_air(px4) -> None:  # type: ignore[no-untyped-def]
    mock, c = px4
    assert c.arm() == M.MAV_RESULT_ACCEPTED
    assert c.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 3.0) == M.MAV_RESULT_ACCEPTED
    wait_sim(mock, 8.0)
    a = mock.truth().position_ned
    wait_sim(mock, 3.0)
    b = mock.truth().position_ned
    # The ideal vehicle, no wind: only the cascade's slow settling of the take-off's last
    # 0.1 m moves it (its slowest pole 0.46 /s, position P 1 on velocity PI 4 / 2): 1.4 mm up
    # in these 3 s, later than 8 s after the take-off. 5 mm is 3.5× that; a hold that drifts
    # by 2 mm/s fails.
    assert math.dist(a, b) < 0.005
    # held at the take-off's point, as PX4's Loiter: 2.99952 m; 5 mm is 10× what is left, and
    # a Hold at the height Takeoff handed over at (2.90 m) fails
    assert b[2] == pytest.approx(-3.0, abs=0.005)


def _rate(c: Client, mock: SitlMock, kind: str, sim_s: float = 2.0) -> float:
    """Messages per simulated second of ``kind`` over ``sim_s``, from their own stamps."""
    t0 = time.monotonic()
    wait_sim(mock, sim_s)
    msgs = c.of_type(kind, since=t0)
    stamps = [m.time_boot_ms if hasattr(m, "time_boot_ms") else m.time_usec / 1000 for m in msgs]
    return (len(stamps) - 1) / ((stamps[-1] - stamps[0]) / 1000.0)


@pytest.mark.parametrize(
    ("kind", "msg_id", "default_hz"),
    [
        ("ATTITUDE", 30, 100.0),
        ("ATTITUDE_QUATERNION", 31, 50.0),
        ("LOCAL_POSITION_NED", 32, 30.0),
        ("ODOMETRY", 331, 30.0),
        ("HIGHRES_IMU", 105, 50.0),
    ],
)
def test_stream_rates_before_and_after_set_message_interval(
    px4, kind: str, msg_id: int, default_hz: float
) -> None:  # type: ignore[no-untyped-def]
    mock, c = px4
    # The mock sends on the 5 ms grain of its 400 Hz steps (sitl_mock.clock.StepGrid), each
    # message on the first grain at or after its exact due time: 100, 50 and 20 Hz go every 10,
    # 20, 50 ms; 30 Hz (33.3 ms) 35, 35, 30 ms apart, 30 Hz on average. The rate is measured from
    # the messages' stamps (simulated time) over 2 s: the grain delays each end's stamp by
    # under 5 ms, 0.25 % of the span; a lost datagram costs 1/(n − 1) (2.6 % at 20 Hz, 1.7 %
    # at 30 Hz). rel 0.06 is two lost datagrams with that (a loopback socket loses some when
    # the reader is starved on a loaded machine); any period one grain off fails (≥ 9 %). The
    # exact schedule, and that 30 Hz is not the 35 ms (28.57 Hz) of a period rounded to whole
    # grains, is pinned without sockets in tests/mock/test_stream_table.py.
    assert _rate(c, mock, kind) == pytest.approx(default_hz, rel=0.06)
    assert c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / 20.0) == M.MAV_RESULT_ACCEPTED
    assert _rate(c, mock, kind) == pytest.approx(20.0, rel=0.06)
    assert c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 0) == M.MAV_RESULT_ACCEPTED  # default
    assert _rate(c, mock, kind) == pytest.approx(default_hz, rel=0.06)
    assert c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, -1) == M.MAV_RESULT_ACCEPTED  # off
    t0 = time.monotonic()
    wait_sim(mock, 0.5)
    # none after the ACK (one socket, in order); the 0.1 s of the client's clock only leaves out
    # what was already in flight
    assert len(c.of_type(kind, since=t0 + 0.1)) == 0


def test_set_message_interval_of_an_unknown_stream_is_unsupported(px4) -> None:  # type: ignore[no-untyped-def]
    _, c = px4
    assert c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, 9999, 1e5) == M.MAV_RESULT_UNSUPPORTED


def test_request_message_autopilot_version_and_home(px4) -> None:  # type: ignore[no-untyped-def]
    _, c = px4
    t0 = time.monotonic()
    assert (
        c.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        == M.MAV_RESULT_ACCEPTED
    )
    v = c.wait_for("AUTOPILOT_VERSION", since=t0)
    assert v.capabilities & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert v.capabilities & M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    assert (
        c.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION)
        == M.MAV_RESULT_ACCEPTED
    )
    c.wait_for("HOME_POSITION", since=t0)
    assert c.command(M.MAV_CMD_REQUEST_MESSAGE, 12345) == M.MAV_RESULT_UNSUPPORTED


def test_unknown_command_is_unsupported(px4) -> None:  # type: ignore[no-untyped-def]
    _, c = px4
    assert c.command(M.MAV_CMD_DO_SET_SERVO, 1, 1500) == M.MAV_RESULT_UNSUPPORTED


def test_timesync_is_answered(px4) -> None:  # type: ignore[no-untyped-def]
    _, c = px4
    t0 = time.monotonic()
    c.conn.mav.timesync_send(0, 123456789)
    ts = c.wait_for("TIMESYNC", lambda m: m.ts1 == 123456789, since=t0)
    assert ts.tc1 > 0


def test_parameters_list_read_set(px4) -> None:  # type: ignore[no-untyped-def]
    mock, c = px4
    t0 = time.monotonic()
    c.conn.mav.param_request_list_send(1, 1)
    wait_sim(mock, 0.5)
    names = {m.param_id for m in c.of_type("PARAM_VALUE", since=t0)}
    assert {"MPC_THR_HOVER", "COM_OF_LOSS_T", "COM_OBL_RC_ACT"} <= names
    t0 = time.monotonic()
    c.conn.mav.param_request_read_send(1, 1, b"MPC_THR_HOVER", -1)
    pv = c.wait_for("PARAM_VALUE", lambda m: m.param_id == "MPC_THR_HOVER", since=t0)
    # PARAM_VALUE's float32 rounds to nearest: within 2⁻²⁴ relative
    assert pv.param_value == pytest.approx(mock.config.vehicle.hover_thrust, rel=2**-24)
    t0 = time.monotonic()
    c.conn.mav.param_set_send(1, 1, b"COM_OF_LOSS_T", 2.5, M.MAV_PARAM_TYPE_REAL32)
    pv = c.wait_for("PARAM_VALUE", lambda m: m.param_id == "COM_OF_LOSS_T", since=t0)
    assert pv.param_value == pytest.approx(2.5)  # exact in float32
    t0 = time.monotonic()
    c.conn.mav.param_set_send(1, 1, b"COM_OF_LOSS_T", 1e6, M.MAV_PARAM_TYPE_REAL32)
    c.wait_for("STATUSTEXT", lambda m: "COM_OF_LOSS_T" in m.text, since=t0)
    assert mock.autopilot.params["COM_OF_LOSS_T"] == 2.5


def test_statustext_on_mode_change(px4) -> None:  # type: ignore[no-untyped-def]
    _, c = px4
    t0 = time.monotonic()
    assert c.set_mode_px4(OFFBOARD) == M.MAV_RESULT_ACCEPTED
    c.wait_for("STATUSTEXT", lambda m: "OFFBOARD" in m.text, since=t0)


def test_mode_change_is_visible_in_a_heartbeat_at_once(px4) -> None:  # type: ignore[no-untyped-def]
    mock, c = px4
    t0 = time.monotonic()
    assert c.set_mode_px4(OFFBOARD) == M.MAV_RESULT_ACCEPTED
    hb = c.wait_for(
        "HEARTBEAT", lambda m: _main_sub(m.custom_mode)[0] == OFFBOARD, since=t0, timeout=5
    )
    # "At once" in simulated time, not the client's: the heartbeat goes out on the step after
    # the change, before that step's ATTITUDE, so every ATTITUDE that arrived before it (one
    # socket, in order) is stamped at the change or earlier. Left to the 1 Hz schedule it would
    # follow up to 100 later ATTITUDEs (a 0.5 s wall-clock deadline could not tell: at 5× the
    # next scheduled heartbeat comes within 0.2 s).
    received = [m for _, m in list(c.msgs)]
    before = received[: next(i for i, m in enumerate(received) if m is hb)]
    stamps = [m.time_boot_ms for m in before if m.get_type() == "ATTITUDE"]
    # the change's time in whole ms (time_boot_ms floors); 1e-6 for float rounding
    assert stamps and max(stamps) <= mock.autopilot.mode_since_s * 1000 + 1e-6


def test_rate_setpoint_type_mask_128_is_flown_as_body_rates(px4) -> None:  # type: ignore[no-untyped-def]
    mock, c = px4
    assert c.set_mode_px4(OFFBOARD) == M.MAV_RESULT_ACCEPTED
    _prestream(c, mock, thrust=0.6)
    assert c.arm() == M.MAV_RESULT_ACCEPTED
    wait_sim(mock, 1.5)
    c.sp_thrust = mock.config.vehicle.hover_thrust
    c.sp_rates = (0.0, 0.0, 0.5)  # yaw right at 0.5 rad/s
    wait_sim(mock, 1.0)
    att = c.wait_for("ATTITUDE", since=time.monotonic())
    # The stiff ideal yaw loop (PI 6 /s, 0.5 /s², :meth:`RateGains.ideal`): the error of a step
    # is 1.0145 e^(−5.92 t) − 0.0145 e^(−0.085 t) of it, so 1 s on the yaw rate sits 1.3 %
    # (0.0067 rad/s, seen) above 0.5, decaying over 12 s. 0.05 covers that plus the fast mode of a
    # setpoint reaching the mock late: up to 0.6 s of simulated time (the client streams at
    # 50 Hz of its own clock, 0.1 s simulated at 5×). A wrong sign or scale fails.
    assert att.yawspeed == pytest.approx(0.5, abs=0.05)


def test_attitude_setpoint_is_honoured_when_attitude_is_not_ignored(px4) -> None:  # type: ignore[no-untyped-def]
    mock, c = px4
    assert c.set_mode_px4(OFFBOARD) == M.MAV_RESULT_ACCEPTED
    _prestream(c, mock, thrust=0.6)
    assert c.arm() == M.MAV_RESULT_ACCEPTED
    wait_sim(mock, 1.0)
    c.stop_setpoints()
    roll = 0.2
    q = [math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0]
    end = time.monotonic() + 1.5 / SPEEDUP * 2
    while time.monotonic() < end:
        c.conn.mav.set_attitude_target_send(0, 1, 1, 7, q, 0, 0, 0, 0.55)
        time.sleep(0.01)
    att = c.wait_for("ATTITUDE", since=time.monotonic())
    # the attitude P (6.5 /s) leaves 0.2 e^(−6.5 t): 0.02 after 0.35 s of simulated time; the
    # loop above sends for 0.6 s of the client's clock (3 s simulated; 4e-5 rad seen), so this
    # holds unless load slows the mock's clock more than 8×
    assert att.roll == pytest.approx(roll, abs=0.02)


def test_ardupilot_thrust_is_a_climb_rate_unless_guid_options_bit3(ardupilot) -> None:  # type: ignore[no-untyped-def]
    mock, c = ardupilot
    assert c.command(M.MAV_CMD_DO_SET_MODE, 1, 4) == M.MAV_RESULT_ACCEPTED
    c.sp_thrust = 0.8  # climb at (0.8 − 0.5)·2·2.5 = 1.5 m/s
    c.start_setpoints()
    assert c.arm() == M.MAV_RESULT_ACCEPTED
    wait_sim(mock, 4.0)
    # The vertical velocity PI (4 /s, 2 /s²) has a slow pole at 2 − √2 = 0.59 /s: 4 s after
    # the arming it climbs at 1.529 m/s (in-process; 1.528–1.529 over UDP), its overshoot
    # decaying; 0.1 is 3× that, and the descent rate's scale (0.9 m/s) fails
    assert -mock.truth().velocity_ned[2] == pytest.approx(1.5, abs=0.1)
    c.sp_thrust = 0.5  # hold altitude
    wait_sim(mock, 3.0)
    # the same slow pole 3 s after the 1.5 m/s step to 0: 0.046 m/s down-going left, 0.049
    # with the 0.1 s the new setpoint takes to be sent (+3 mm/s per 0.1 s later; in-process
    # runs of this sequence; 0.047–0.048 over UDP). 0.08 allows it to reach the mock 0.9 s of
    # simulated time late (was 0.05: failed at 0.2 s late, a loaded machine)
    assert mock.truth().velocity_ned[2] == pytest.approx(0.0, abs=0.08)
    c.conn.mav.param_set_send(1, 1, b"GUID_OPTIONS", 8.0, M.MAV_PARAM_TYPE_INT32)  # by value
    c.wait_for("PARAM_VALUE", lambda m: m.param_id == "GUID_OPTIONS")
    c.sp_thrust = mock.config.vehicle.hover_thrust * 1.2  # thrust as thrust: accelerates up
    v0 = mock.truth().velocity_ned[2]
    wait_sim(mock, 1.0)
    # 1.2 × hover: 0.2 g = 1.96 m/s² up, 1.85–1.90 m/s in 1 s (the new setpoint ~0.1 s
    # later); 1.0 allows it to reach the mock 0.45 s late; 0.588 read as a climb rate instead
    # (0.44 m/s) fails
    assert mock.truth().velocity_ned[2] < v0 - 1.0


def test_ardupilot_guided_timeout_levels_and_holds_altitude(ardupilot) -> None:  # type: ignore[no-untyped-def]
    mock, c = ardupilot
    assert c.command(M.MAV_CMD_DO_SET_MODE, 1, 4) == M.MAV_RESULT_ACCEPTED
    c.sp_thrust = 0.8
    c.start_setpoints()
    assert c.arm() == M.MAV_RESULT_ACCEPTED
    wait_sim(mock, 2.0)
    c.stop_setpoints()
    wait_sim(mock, 3.5)
    assert mock.autopilot.mode.name == "GUIDED"
    c.wait_for("STATUSTEXT", lambda m: "timeout" in m.text.lower())
    wait_sim(mock, 2.0)
    # GUID_TIMEOUT = 3 s after the last setpoint, then a velocity hold: the vertical PI's slow
    # pole (0.59 /s) leaves 0.06 m/s of the 1.5 m/s climb 2.5 s later (in-process, and
    # 0.060–0.062 over UDP); the last setpoint cannot reach the mock later than the stop, only
    # earlier (less left). A timeout that keeps climbing, or levels without holding, fails.
    assert abs(mock.truth().velocity_ned[2]) < 0.1


def test_reboot_restarts_the_clock(px4) -> None:  # type: ignore[no-untyped-def]
    mock, c = px4
    wait_sim(mock, 1.0)
    assert c.command(M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1) == M.MAV_RESULT_ACCEPTED
    t0 = time.monotonic()
    # before the reboot the clock was past 2 s (EKF start-up, then 1 s); after it restarts at 0.
    # The check is wait_for's condition (a TimeoutError if no such sample); the assert repeats it.
    att = c.wait_for("ATTITUDE", lambda m: m.time_boot_ms < 500, since=t0, timeout=3)
    assert att.time_boot_ms < 500


# -- bad input -----------------------------------------------------------------------------------
def _still_alive(mock: SitlMock, c: Client) -> None:
    t0 = time.monotonic()
    c.wait_for("ATTITUDE", since=t0, timeout=2)
    s = mock.truth()
    assert all(
        math.isfinite(x) for x in (*s.position_ned, *s.velocity_ned, *s.q_wxyz, *s.rates_frd)
    )
    assert mock.endpoint.counters["crashes"] == 0


def test_random_bytes_and_corrupt_frames_are_ignored(px4) -> None:  # type: ignore[no-untyped-def]
    mock, c = px4
    import random
    import socket

    rng = random.Random(7)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    good = c.conn.mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(c.conn.mav)
    for i in range(300):
        kind = i % 4
        if kind == 0:
            data = os.urandom(rng.randint(1, 300))
        elif kind == 1:
            data = good[: rng.randint(1, len(good) - 1)]  # truncated
        elif kind == 2:
            b = bytearray(good)
            b[rng.randint(10, len(b) - 3)] ^= 0xFF  # corrupt: CRC fails
            data = bytes(b)
        else:
            data = b"\xfd\x05\x00\x00\x00\x01\x01\x39\x30\x00" + os.urandom(7)  # unknown id 12345
        sock.sendto(data, mock.address)
    sock.close()
    wait_sim(mock, 0.5)
    _still_alive(mock, c)
    assert not mock.autopilot.armed, "a corrupted arm command must not arm"
    assert mock.endpoint.counters["rx_bad"] > 0


def test_commands_for_another_system_are_ignored(px4) -> None:  # type: ignore[no-untyped-def]
    mock, c = px4
    with pytest.raises(TimeoutError):  # no ACK in 1 s of the client's clock: 5 s simulated
        c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, 0, target=42, timeout=1.0)
    assert not mock.autopilot.armed
    assert c.set_mode_px4(OFFBOARD) == M.MAV_RESULT_ACCEPTED
    for _ in range(20):
        c.setpoint(0.9, target=42)
        time.sleep(0.01)
    assert mock.autopilot.setpoint is None


@pytest.mark.parametrize(
    ("thrust", "rates", "reason"),
    [
        (math.nan, (0, 0, 0), "non-finite"),
        (0.5, (math.inf, 0, 0), "non-finite"),
        (1.5, (0, 0, 0), "thrust"),
    ],
)
def test_invalid_setpoints_are_rejected_with_a_statustext(px4, thrust, rates, reason) -> None:  # type: ignore[no-untyped-def]
    mock, c = px4
    assert c.set_mode_px4(OFFBOARD) == M.MAV_RESULT_ACCEPTED
    t0 = time.monotonic()
    for _ in range(10):
        c.setpoint(thrust, rates)
        time.sleep(0.01)
    c.wait_for(
        "STATUSTEXT", lambda m: "rejected" in m.text.lower() and reason in m.text.lower(), since=t0
    )
    assert mock.autopilot.setpoint is None
    assert c.arm() == M.MAV_RESULT_TEMPORARILY_REJECTED
    _still_alive(mock, c)


def test_nan_command_params_are_handled(px4) -> None:  # type: ignore[no-untyped-def]
    mock, c = px4
    assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, math.nan) == M.MAV_RESULT_DENIED
    assert (
        c.command(M.MAV_CMD_DO_SET_MODE, 1, OFFBOARD) == M.MAV_RESULT_ACCEPTED
    )  # param3 NaN → sub 0
    _still_alive(mock, c)


def test_flavour_enum_round_trip() -> None:
    assert Flavour("ardupilot") is Flavour.ARDUPILOT
