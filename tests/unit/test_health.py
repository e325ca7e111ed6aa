"""The health gates (vt_offboard.mavlink.health), socket-free: every message is packed by
pymavlink (common, or ardupilotmega for EKF_STATUS_REPORT) and parsed back, as the link hands
them over; every expected line and number is worked by hand from the fields sent."""

from __future__ import annotations

import re
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as apm
from pymavlink.dialects.v20 import common as M  # noqa: N812 (the dialect, as in pymavlink)

from vt_offboard.mavlink.health import Health, HealthOptions

_TX = apm.MAVLink(None, srcSystem=1, srcComponent=1)
_RX = apm.MAVLink(None)
OPTS = HealthOptions()
GYRO, ACCEL, GPS_BIT = (
    M.MAV_SYS_STATUS_SENSOR_3D_GYRO,
    M.MAV_SYS_STATUS_SENSOR_3D_ACCEL,
    M.MAV_SYS_STATUS_SENSOR_GPS,
)
RC = M.MAV_SYS_STATUS_SENSOR_RC_RECEIVER
#: PX4 on the ground with GPS (EKF2's solution flags; CONST_POS_MODE: at rest)
PX4_GOOD = 0x1 | 0x2 | 0x4 | 0x8 | 0x10 | 0x20 | 0x80 | 0x100 | 0x200
AP_GOOD = 0x1 | 0x2 | 0x4 | 0x8 | 0x10 | 0x20 | 0x100 | 0x200


def _wire(msg: Any) -> Any:
    """The message as the link would hand it over: packed, parsed back."""
    (m,) = _RX.parse_buffer(msg.pack(_TX)) or []
    return m


def sys_status(present: int, health: int, pct: int = -1, mv: int = 0xFFFF) -> Any:
    return _wire(
        _TX.sys_status_encode(
            present, present, health, 0, mv, -1, battery_remaining=pct, drop_rate_comm=0,
            errors_comm=0, errors_count1=0, errors_count2=0, errors_count3=0, errors_count4=0,
        )
    )  # fmt: skip


def battery(pct: int, ident: int = 0) -> Any:
    cells = [4000] * 4 + [0xFFFF] * 6
    return _wire(_TX.battery_status_encode(ident, 0, 1, 0x7FFF, cells, -1, -1, -1, pct))


def gps(fix: int, sats: int) -> Any:
    return _wire(_TX.gps_raw_int_encode(0, fix, 0, 0, 0, 100, 100, 0, 0, sats))


def estimator_status(flags: int, time_usec: int = 0) -> Any:
    return _wire(_TX.estimator_status_encode(time_usec, flags, 0, 0, 0, 0, 0, 0, 0, 0))


def ekf_status_report(flags: int) -> Any:
    return _wire(_TX.ekf_status_report_encode(flags, 0.1, 0.1, 0.1, 0.1, 0.0))


def local_position() -> Any:
    return _wire(_TX.local_position_ned_encode(0, 0, 0, 0, 0, 0, 0))


def fed(*msgs: Any, t_s: float = 0.0) -> Health:
    h = Health()
    for m in msgs:
        h.update(m, t_s)
    return h


def test_a_healthy_px4_is_ready_with_nothing_to_note() -> None:
    h = fed(
        sys_status(GYRO | ACCEL, GYRO | ACCEL, 87, 16100),
        battery(86),
        gps(3, 10),
        estimator_status(PX4_GOOD),
    )
    assert h.not_ready("px4", OPTS) == []
    assert h.notes("px4", OPTS) == []
    assert h.in_flight(0.0, OPTS) is None
    assert h.snapshot() == {
        "battery_pct": 86,  # BATTERY_STATUS's, not SYS_STATUS's 87
        "voltage_v": 16.1,
        "gps_fix_type": 3,
        "gps_satellites": 10,
        "estimator": "ESTIMATOR_STATUS",
        "estimator_flags": PX4_GOOD,
    }


def test_each_gate_says_why_in_one_line() -> None:
    h = fed(
        sys_status(GYRO | ACCEL | RC, ACCEL, 22),  # gyro unhealthy; RC unhealthy is not a gate
        gps(1, 4),
        estimator_status(PX4_GOOD & ~0x8 & ~0x10),  # no horizontal position, relative or not
    )
    assert h.not_ready("px4", OPTS) == [
        "SYS_STATUS: gyro unhealthy",
        "battery 22 % < --min-battery-pct 30",
        "no 3D GPS fix (fix type 1, 4 satellites)",
        "estimator: no horizontal position (ESTIMATOR_STATUS)",
    ]
    skip_all = HealthOptions(skip=frozenset({"sensors", "battery", "gps", "estimator"}))
    assert h.not_ready("px4", skip_all) == []
    only_gps = HealthOptions(skip=frozenset({"sensors", "battery", "estimator"}))
    assert h.not_ready("px4", only_gps) == ["no 3D GPS fix (fix type 1, 4 satellites)"]


def test_a_sensor_not_present_is_not_judged() -> None:
    """PX4 marks a required-but-missing sensor enabled and unhealthy, not present."""
    msg = _TX.sys_status_encode(ACCEL, ACCEL | GPS_BIT, ACCEL, 0, 0, 0, 90, 0, 0, 0, 0, 0, 0)
    h = fed(_wire(msg))
    assert h.not_ready("px4", HealthOptions(skip=frozenset({"gps", "estimator"}))) == []


def test_battery_lowest_known_then_sys_status_then_unknown() -> None:
    h = fed(battery(40, ident=0), battery(25, ident=1), sys_status(0, 0, 90))
    assert h.battery_pct == 25  # the lowest battery counts
    h = fed(battery(-1), sys_status(0, 0, 31))
    assert h.battery_pct == 31  # BATTERY_STATUS does not know: SYS_STATUS's
    assert h.not_ready("px4", HealthOptions(skip=frozenset({"gps", "estimator"}))) == []
    h = fed(battery(-1), sys_status(0, 0, -1, 15200))
    assert h.battery_pct is None
    assert "battery level unknown, 15.20 V: not checked" in h.notes("px4", OPTS)
    assert not any("battery" in r for r in h.not_ready("px4", OPTS))


def test_ardupilot_flags_are_read_as_ardupilot_defines_them() -> None:
    """Bit 1024 is PX4's GPS glitch but ArduPilot's EKF_UNINITIALIZED; 32768 ArduPilot's glitch."""
    h = fed(gps(3, 10), ekf_status_report(AP_GOOD))
    assert h.not_ready("ardupilot", OPTS) == []
    h = fed(gps(3, 10), ekf_status_report(AP_GOOD | apm.EKF_UNINITIALIZED))
    assert h.not_ready("ardupilot", OPTS) == ["estimator: not initialised (EKF_STATUS_REPORT)"]
    h = fed(gps(3, 10), ekf_status_report(AP_GOOD | apm.EKF_GPS_GLITCHING))
    assert h.not_ready("ardupilot", OPTS) == ["estimator: GPS glitch (EKF_STATUS_REPORT)"]
    h = fed(gps(3, 10), estimator_status(PX4_GOOD | M.ESTIMATOR_GPS_GLITCH))
    assert h.not_ready("px4", OPTS) == ["estimator: GPS glitch (ESTIMATOR_STATUS)"]
    # ArduPilot before its EKF uses GPS: constant position mode, only the predicted position
    h = fed(gps(3, 10), ekf_status_report(0x1 | 0x4 | 0x20 | 0x80 | 0x200))
    assert h.not_ready("ardupilot", OPTS) == [
        "estimator: no horizontal velocity, no horizontal position (EKF_STATUS_REPORT)"
    ]


def test_unknown_gps_follows_the_estimator() -> None:
    assert fed(estimator_status(PX4_GOOD)).not_ready("px4", OPTS) == []
    h = fed(estimator_status(PX4_GOOD & ~0x10))  # relative position only: no GPS in use
    assert h.not_ready("px4", OPTS) == [
        "no GPS_RAW_INT, and ESTIMATOR_STATUS has no absolute horizontal position"
    ]
    h = fed(local_position())  # no estimator status either: noted, the position decides
    assert h.not_ready("px4", OPTS) == []
    assert h.notes("px4", OPTS) == [
        "sensors unknown (no SYS_STATUS): not checked",
        "battery level unknown: not checked",
        "GPS unknown (no GPS_RAW_INT, no estimator status): not checked",
        "no ESTIMATOR_STATUS: the estimate judged by its position messages",
    ]


def test_nothing_at_all_is_not_ready() -> None:
    assert Health().not_ready("ardupilot", OPTS) == [
        "estimator: no EKF_STATUS_REPORT and no position message yet"
    ]


def test_odometry_that_failed_is_not_a_position() -> None:
    nan21 = [float("nan")] + [0.0] * 20
    odo = _TX.odometry_encode(
        0, 1, 8, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0, 0, 0, 0, nan21, nan21, 0, 0, -1
    )
    h = fed(_wire(odo))
    assert h.not_ready("px4", OPTS) == [
        "estimator: ODOMETRY reports the odometry failed (quality -1)"
    ]


def test_in_flight_battery_below_the_land_level() -> None:
    h = fed(estimator_status(PX4_GOOD), battery(20))
    assert h.in_flight(5.0, OPTS) is None  # 20 is not below 20
    h.update(battery(19), 5.0)
    assert h.in_flight(5.0, OPTS) == "battery 19 % < --land-battery-pct 20"
    assert h.in_flight(5.0, HealthOptions(skip=frozenset({"battery"}))) is None


def test_in_flight_estimate_lost_for_the_stated_time() -> None:
    """Invalid from the first status that says so (t = 10 s); a reason from t = 11 s on."""
    h = Health()
    h.update(estimator_status(PX4_GOOD), 9.0)
    lost = PX4_GOOD & ~(0x2 | 0x8 | 0x10)  # horizontal velocity and position gone
    h.update(estimator_status(lost), 10.0)
    assert h.in_flight(10.99, OPTS) is None
    h.update(estimator_status(lost), 10.5)  # still lost: the loss still counts from 10 s
    assert h.in_flight(11.0, OPTS) == (
        "estimator: velocity, horizontal position invalid for 1.0 s (ESTIMATOR_STATUS)"
    )
    assert h.in_flight(12.0, HealthOptions(skip=frozenset({"estimator"}))) is None
    h.update(estimator_status(PX4_GOOD), 11.5)  # back: the clock starts again
    assert h.in_flight(20.0, OPTS) is None
    assert h.in_flight(20.0, HealthOptions(estimate_loss_s=0.5)) is None


def test_the_loss_counts_from_the_status_own_time_not_the_sample_before_it() -> None:
    """The status says lost at 20.000 s of the autopilot's clock but arrives stamped with the
    sample before it (19.995 s): 1.0 s of loss is reached at 21.000, not at 20.995 (CI handed
    over at 20.995). An own time far from the arrival (another clock) is not believed."""
    lost = PX4_GOOD & ~(0x2 | 0x8 | 0x10)
    h = Health()
    h.update(estimator_status(PX4_GOOD, 19_990_000), 19.990)
    h.update(estimator_status(lost, 20_000_000), 19.995)
    assert h.in_flight(20.995, OPTS) is None
    assert h.in_flight(21.0, OPTS) is not None
    far = Health()
    far.update(estimator_status(lost, 5_000_000), 19.995)  # 15 s away: not this clock
    assert far.in_flight(20.995, OPTS) is not None  # counted from the arrival, 19.995
    assert far.in_flight(20.990, OPTS) is None


def test_in_flight_without_estimator_status_watches_the_positions() -> None:
    h = Health()
    h.update(local_position(), 3.0)
    assert h.in_flight(3.9, OPTS) is None
    assert h.in_flight(4.25, OPTS) == "estimator: no position message for 1.2 s"


@pytest.mark.parametrize(
    ("kw", "why"),
    [
        ({"min_battery_pct": 101.0}, "min_battery_pct must be in [0, 100] %, got 101.0"),
        ({"land_battery_pct": 30.0}, "land_battery_pct (30) must be below min_battery_pct (30)"),
        ({"estimate_loss_s": 0.0}, "estimate_loss_s must be > 0 s, got 0.0"),
        ({"skip": frozenset({"gsp"})}, "unknown health gates ['gsp']; known: sensors, battery"),
    ],
)
def test_bad_options_are_one_clear_line(kw: dict[str, Any], why: str) -> None:
    with pytest.raises(ValueError, match="^" + re.escape(why)):
        HealthOptions(**kw)
