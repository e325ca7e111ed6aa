"""The mock's health streams against its options (--battery-pct, --battery-drain-s,
--ekf-fail-at, --gps-fix): first socket-free, each encoder at a chosen simulated time with the
numbers worked by hand; then over UDP, the options from MockConfig to the wire, judged by the
messages' own time stamps (ESTIMATOR_STATUS, GPS_RAW_INT, LOCAL_POSITION_NED) or by the mock's
simulated clock read before and after a message arrived. Every wait has a deadline."""

from __future__ import annotations

import collections
import itertools
import time
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as apm

from sitl_mock.autopilot import Autopilot
from sitl_mock.cli import main as mock_main
from sitl_mock.dynamics import BodyState
from sitl_mock.link import Link
from sitl_mock.modes import Flavour
from sitl_mock.streams import EKF_STATUS_REPORT, Frame, HealthFaults, Telemetry
from sitl_mock.vehicle import VehicleParams
from tests.mock.client import Client
from tests.mock.conftest import make_mock, wait_ready, wait_sim

M = apm  # ardupilotmega: common and EKF_STATUS_REPORT
GOOD = 0x1 | 0x2 | 0x4 | 0x8 | 0x10 | 0x20 | 0x100 | 0x200  # 0x33F
HORIZ = 0x2 | 0x8 | 0x10 | 0x100 | 0x200
CONST_POS = 0x80
REST = BodyState((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0,) * 3,
                 (0.5,) * 4, (0.0, 0.0, -9.80665), True)  # fmt: skip


def _decode(msg_id: int, faults: HealthFaults, flavour: Flavour, t_s: float) -> Any:
    """What the mock's encoder sends at simulated ``t_s``, parsed back by pymavlink."""
    ap = Autopilot(VehicleParams(), flavour)
    ap.t_s = t_s
    tel = Telemetry((0.0, 0.0, 0.0), collections.Counter(), faults)
    packed = tel.encoders[msg_id](Frame(ap, int(t_s * 1000), int(t_s * 1e6), REST))
    assert packed is not None
    link = Link(("127.0.0.1", 0), None, 1, 1)
    try:
        (m,) = M.MAVLink(None).parse_buffer(link.frame(*packed)) or []
    finally:
        link.close()
    return m


def test_battery_drain_hand_worked() -> None:
    """80 % draining 100 % per 100 s: at 50.2 s, 29.8 %. PX4 reports ⌈29.8⌉ = 30, ArduPilot
    ⌊29.8⌋ = 29; a cell at 3.5 + 0.7 × 0.298 = 3.7086 V → 3709 mV, the 4S pack 14836 mV."""
    faults = HealthFaults(battery_pct=80.0, battery_drain_s=100.0)
    s = _decode(M.MAVLINK_MSG_ID_SYS_STATUS, faults, Flavour.PX4, 50.2)
    assert (s.battery_remaining, s.voltage_battery) == (30, 14836)
    assert s.onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_BATTERY  # 29.8 ≥ 15
    s = _decode(M.MAVLINK_MSG_ID_SYS_STATUS, faults, Flavour.ARDUPILOT, 50.2)
    assert s.battery_remaining == 29
    b = _decode(M.MAVLINK_MSG_ID_BATTERY_STATUS, faults, Flavour.PX4, 50.2)
    assert b.voltages[:5] == [3709, 3709, 3709, 3709, 0xFFFF] and b.battery_remaining == 30
    assert b.charge_state == M.MAV_BATTERY_CHARGE_STATE_OK
    # at 70 s: 10 % (below PX4's 15 % low threshold); at 90 s: empty, not negative
    s = _decode(M.MAVLINK_MSG_ID_SYS_STATUS, faults, Flavour.PX4, 70.0)
    assert s.battery_remaining == 10
    assert not s.onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_BATTERY
    b = _decode(M.MAVLINK_MSG_ID_BATTERY_STATUS, faults, Flavour.PX4, 90.0)
    assert (b.battery_remaining, b.voltages[0]) == (0, 3500)
    assert b.charge_state == M.MAV_BATTERY_CHARGE_STATE_EMERGENCY


def test_ekf_failure_and_gps_fix_hand_worked() -> None:
    """On the ground (PX4 adds CONST_POS_MODE at rest): 0x3BF before the failure at 5 s, then
    attitude, vertical velocity and height with constant-position mode: 0x1|0x4|0x20|0x80."""
    faults = HealthFaults(ekf_fail_at_s=5.0)
    e = _decode(M.MAVLINK_MSG_ID_ESTIMATOR_STATUS, faults, Flavour.PX4, 4.999)
    assert e.flags == GOOD | CONST_POS
    e = _decode(M.MAVLINK_MSG_ID_ESTIMATOR_STATUS, faults, Flavour.PX4, 5.0)
    assert e.flags == 0x1 | 0x4 | 0x20 | CONST_POS
    s = _decode(M.MAVLINK_MSG_ID_SYS_STATUS, faults, Flavour.PX4, 5.0)
    assert not s.onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    r = _decode(EKF_STATUS_REPORT, faults, Flavour.ARDUPILOT, 4.0)
    # EKF3: none at rest; 0.1 through the message's float32 (1.5e-8 relative, approx's default
    # rel 1e-6 is above that and far below the 1.0 of a failure)
    assert (r.flags, r.pos_horiz_variance) == (GOOD, pytest.approx(0.1))
    r = _decode(EKF_STATUS_REPORT, faults, Flavour.ARDUPILOT, 6.0)
    assert (r.flags, r.pos_horiz_variance) == (0x1 | 0x4 | 0x20 | CONST_POS, 1.0)
    s = _decode(M.MAVLINK_MSG_ID_SYS_STATUS, faults, Flavour.ARDUPILOT, 6.0)
    assert not s.onboard_control_sensors_health & M.MAV_SYS_STATUS_AHRS
    no_fix = HealthFaults(gps_fix_type=1)
    g = _decode(M.MAVLINK_MSG_ID_GPS_RAW_INT, no_fix, Flavour.PX4, 4.0)
    assert (g.fix_type, g.satellites_visible, g.lat, g.lon) == (1, 3, 0, 0)
    s = _decode(M.MAVLINK_MSG_ID_SYS_STATUS, no_fix, Flavour.PX4, 4.0)
    assert not s.onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_GPS
    e = _decode(M.MAVLINK_MSG_ID_ESTIMATOR_STATUS, no_fix, Flavour.PX4, 4.0)
    assert not e.flags & HORIZ


@pytest.mark.parametrize(
    ("argv", "why"),
    [
        (["--battery-pct", "101"], "--battery-pct must be in [0, 100] percent, got 101"),
        (["--battery-drain-s", "0"], "--battery-drain-s must be in (0, 10000000] s, got 0"),
        (["--ekf-fail-at", "-1"], "--ekf-fail-at must be in [0, 10000000] s, got -1"),
        (["--gps-fix", "9"], "--gps-fix must be in [0, 8], got 9"),
    ],
)
def test_bad_health_options_are_one_line(
    argv: list[str], why: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert mock_main([*argv, "--bind", "127.0.0.1:0", "--no-target", "--duration", "0.1"]) == 2
    assert capsys.readouterr().err == f"sitl-mock: {why}\n"


def _wait(cond: Any, what: str, timeout_s: float = 20.0) -> None:
    end = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() > end:
            raise TimeoutError(what)
        time.sleep(0.01)


def test_px4_streams_what_px4_streams_and_refuses_ekf_status_report() -> None:
    with make_mock() as mock:
        c = Client(mock.address)
        try:
            wait_ready(mock)
            e = c.wait_for("ESTIMATOR_STATUS", lambda m: m.time_usec >= 4_000_000, timeout=20)
            assert e.flags == GOOD | CONST_POS  # on the ground, at rest
            g = c.wait_for("GPS_RAW_INT", timeout=10)
            assert (g.fix_type, g.satellites_visible) == (3, 10)
            b = c.wait_for("BATTERY_STATUS", timeout=20)
            assert b.battery_remaining == 100 and b.id == 0
            assert c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, EKF_STATUS_REPORT, 1e6) == (
                M.MAV_RESULT_UNSUPPORTED
            )
            # honoured like the other streams: 5 Hz, one sample every 200 000 µs of its time
            assert c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, 230, 200_000) == M.MAV_RESULT_ACCEPTED
            t0 = time.monotonic()
            _wait(lambda: len(c.of_type("ESTIMATOR_STATUS", t0)) >= 6, "5 Hz ESTIMATOR_STATUS")
            stamps = [m.time_usec for m in c.of_type("ESTIMATOR_STATUS", t0)][1:6]
            assert {b - a for a, b in itertools.pairwise(stamps)} == {200_000}
            assert not c.of_type("EKF_STATUS_REPORT")
        finally:
            c.close()


def test_ekf_fail_at_clears_the_position_flags_and_positions_keep_coming() -> None:
    with make_mock(ekf_fail_at_s=6.0) as mock:
        c = Client(mock.address)
        try:
            c.wait_for("ESTIMATOR_STATUS", lambda m: m.time_usec >= 8_000_000, timeout=30)
            est = c.of_type("ESTIMATOR_STATUS")
            ready = [m for m in est if 4_000_000 <= m.time_usec < 6_000_000]  # past EKF init
            failed = [m for m in est if m.time_usec >= 6_000_000]
            assert ready and all(m.flags & HORIZ == HORIZ for m in ready)
            assert failed and all(m.flags & HORIZ == 0 for m in failed)
            assert all(m.flags & CONST_POS for m in failed)
            positions = c.of_type("LOCAL_POSITION_NED")
            # as a real EKF's keep coming: a second past the failure (waited to 8 s simulated)
            assert any(m.time_boot_ms >= 7000 for m in positions)
        finally:
            c.close()


def test_ardupilot_sends_ekf_status_report_not_estimator_status() -> None:
    with make_mock(Flavour.ARDUPILOT, ekf_fail_at_s=0.0, gps_fix_type=2) as mock:
        c = Client(mock.address)
        try:
            wait_ready(mock)
            t0 = time.monotonic()
            r = c.wait_for("EKF_STATUS_REPORT", timeout=20, since=t0)
            assert r.flags == 0x1 | 0x4 | 0x20 | CONST_POS  # failed from the start
            g = c.wait_for("GPS_RAW_INT", timeout=10, since=t0)
            assert (g.fix_type, g.satellites_visible) == (2, 5)
            assert c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, 230, 1e6) == M.MAV_RESULT_UNSUPPORTED
            assert not c.of_type("ESTIMATOR_STATUS")
        finally:
            c.close()


def test_battery_drain_reaches_the_wire_bounded_by_the_simulated_clock() -> None:
    """90 % draining over 20 s: a SYS_STATUS sent at simulated t reports ⌈90 − 5 t⌉; it was sent
    after we saw t_a and before we saw t_b, so ⌈90 − 5 t_b⌉ ≤ level ≤ ⌈90 − 5 t_a⌉."""
    with make_mock(battery_pct=90.0, battery_drain_s=20.0) as mock:
        c = Client(mock.address)
        try:
            for target_s in (4.0, 8.0, 12.0):
                wait_sim(mock, target_s - mock.sim_time_s)
                t_a, since = mock.sim_time_s, time.monotonic()
                s = c.wait_for("SYS_STATUS", timeout=10, since=since)
                t_b = mock.sim_time_s
                hi = -(-(90 - 5 * t_a) // 1)
                lo = -(-(90 - 5 * t_b) // 1)
                assert lo <= s.battery_remaining <= hi, (t_a, t_b, s.battery_remaining)
        finally:
            c.close()
