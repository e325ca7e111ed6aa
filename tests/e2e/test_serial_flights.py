"""Flights over a serial link (issue 20): the bridge on one end of a pty, the mock's serial
endpoint (a modelled radio, paced in simulated time) on the other. Pure Python: the mock makes
the pty pair itself (``--serial pty``), so nothing beyond pyserial is needed.

Lockstep, so the outcome does not depend on the machine's load; the byte counts are the
bridge's own (what it read off its tty) against the mock's simulated seconds, and the bound is
the radio's definition (baud / 10 bytes a simulated second, plus at most one FIFO of bytes
sent ahead while lockstep held the clock, plus what the pty held before the bridge opened it).
"""

from __future__ import annotations

from dataclasses import replace
from fractions import Fraction
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as M  # noqa: N812 (pymavlink's usual alias)

from sitl_mock.mock import SitlMock
from sitl_mock.modes import Behaviour, Flavour
from sitl_mock.process import MockProcess
from sitl_mock.radio import DEFAULT_FIFO_BYTES
from sitl_mock.streams import EKF_STATUS_REPORT
from tests.e2e.conftest import mock_config
from vt_offboard.bridge import Bridge, FlyConfig
from vt_offboard.cli import main
from vt_offboard.config import build_controller
from vt_offboard.flightlog import read_flight_log
from vt_offboard.settings.flight import FlightSettings
from vt_offboard.trajectory import Setpoint

pytestmark = pytest.mark.e2e

PTY_BUFFER_BYTES = 4096  # Linux's pty input queue: what can wait before the bridge opens it
#: the loop's rate where the link carries it (rate_hz's default, 100 Hz): in lockstep one
#: attitude sample, one answer, per 1/RATE_HZ; and the default take-off transfer (5 s)
RATE_HZ, TAKEOFF_S = FlightSettings().rate_hz, FlightSettings().takeoff_s


def test_fly_hover_over_a_921600_serial_link_completes(tmp_path: Path) -> None:
    cfg = replace(mock_config(4.0), serial="pty", baud=921600)
    with SitlMock(cfg) as mock:
        path, baud = mock.address
        assert baud == 921600
        rc = main(
            [
                "fly",
                "--connect",
                f"{path},921600",
                "--arm",
                "--trajectory",
                "hover",
                "--duration",
                "5",
                "--lockstep",
                # the link is what is checked: no plots after the flight, while the mock's
                # radio would go on filling a port nobody reads any more
                "--no-plots",
                "--log",
                str(tmp_path / "log"),
            ]
        )
        stats = mock.stats()
    assert rc == 0, "the flight over serial did not complete (see the log above)"
    log = read_flight_log(tmp_path / "log" / "flight.npz")
    assert log.meta["report"]["outcome"] == "completed"
    counters = log.meta["link_counters"]
    # the 10 s of transfer and hover's 100 Hz attitude samples alone are 1000 frames (10814
    # measured, every stream)
    assert counters["rx"] > (TAKEOFF_S + 5.0) * RATE_HZ
    # every frame whole, however the reads cut them; one bad frame at most where the bridge
    # opened the tty mid-stream (pyserial flushes what waited, the rest of a frame follows)
    assert counters.get("rx_bad", 0) <= 1
    # it flew in lockstep, the serial path answering every sample of the transfer and the
    # hover: (5 + 5) s at 100 Hz (921600 baud carries the full rate; 1103 measured, the
    # pre-stream's too; was > 200)
    assert stats["lockstep_answers"] >= (TAKEOFF_S + 5.0) * RATE_HZ
    assert stats["radio_down_frames_dropped"] == 0  # 92160 B/s carries everything asked


def test_at_57600_baud_the_budget_flies_within_the_radio_rate(tmp_path: Path) -> None:
    """A telemetry radio's 57600 baud: the link budget plans the setpoint and stream rates
    within 60 % of 5760 B/s each way (vt_offboard.mavlink.budget), the hover completes, and the
    radio model's own counts (the mock's) show no more carried than the link's rate."""
    rate_bytes_s = 57600 / 10
    fifo = DEFAULT_FIFO_BYTES  # the mock's radio FIFO (--radio-fifo-bytes's default)
    with MockProcess(
        ["--serial", "pty", "--baud", "57600", "--lockstep", "--ideal", "--speedup", "4"]
    ) as mock:
        path, baud = mock.address
        bridge = Bridge(
            FlyConfig(
                connect=f"{path},{baud}", arm=True, log_dir=tmp_path, duration_s=4.0, lockstep=True
            ),
            build_controller(g=9.80665),
            Setpoint(),
        )
        rep = bridge.run()
    assert rep.outcome == "completed", rep.reason
    plan = bridge.link_plan
    assert plan is not None and plan.capacity_bytes_s == rate_bytes_s
    # slowed from --rate-hz 100 to what fits, not below rate_hz's floor of 20 Hz (26 Hz
    # measured, pinned exactly for this link by the last test of this file)
    assert 20.0 <= bridge.rate_hz < 100.0
    assert plan.uplink_bytes_s <= 0.6 * rate_bytes_s
    assert plan.downlink_bytes_s <= 0.6 * rate_bytes_s
    st = mock.stats
    assert st, f"the mock wrote no figures at exit (killed: {mock.killed}): {mock.output[-500:]}"
    rx = bridge.report.link_counters["rx_bytes"]
    sim_s = st["sim_s"]
    # the mock ran at least the flight: the 5 s transfer and the 4 s hover (was > 5.0; 80 s
    # measured: the process's whole life, before the bridge came and after it left)
    assert sim_s >= TAKEOFF_S + 4.0
    # the bridge read no more than the radio can carry in the simulated time it ran
    assert rx <= rate_bytes_s * sim_s + fifo + PTY_BUFFER_BYTES
    assert st["radio_down_bytes_per_s"] <= rate_bytes_s + fifo / sim_s
    # the uplink: the bridge's setpoints and commands, paced the same way, within its share
    # over the whole run (set-up commands included: a few hundred bytes over seconds). Weak:
    # averaged over the mock's whole life (80 s against a 9 s flight), 199 B/s measured
    # against the plan's 1347 B/s while streaming; the plan itself is checked above
    assert st["radio_up_bytes_per_s"] <= 0.6 * rate_bytes_s + fifo / sim_s
    assert st["radio_up_frames"] > 0


def test_at_57600_baud_the_ardupilot_estimator_gate_lands(tmp_path: Path) -> None:
    """ArduPilot over a 57600 radio: the plan, made for the costlier PX4 streams before the
    HEARTBEAT (``--autopilot auto``), is made again for ArduPilot's and asks for its
    EKF_STATUS_REPORT (ardupilotmega, msg 193) at no less than 1 Hz; the mock's EKF reports the
    position invalid from 12 s of its time, and the bridge hands over to land on it.

    The bound, in the mock's simulated time (lockstep): the first invalid report comes within
    one period of the stream as planned, the gate waits 1 s from it (``estimate_loss_s``), and
    the radio adds at most a FIFO's worth of queue (1024 B at 5760 B/s, 0.18 s) and the loop
    pass (one period of the planned loop rate)."""
    fail_s = 12.0
    cfg = replace(
        mock_config(4.0, Flavour.ARDUPILOT, ekf_fail_at_s=fail_s), serial="pty", baud=57600
    )
    with SitlMock(cfg) as mock:
        path, baud = mock.address
        bridge = Bridge(
            FlyConfig(
                connect=f"{path},{baud}",
                arm=True,
                log_dir=tmp_path,
                duration_s=30.0,
                lockstep=True,
                fix_guid_options=True,
            ),
            build_controller(g=9.80665),
            Setpoint(),
        )
        rep = bridge.run()
        mode = mock.autopilot.mode.behaviour
    plan = bridge.link_plan
    assert plan is not None and plan.autopilot == "ardupilot"
    ekf_hz = plan.stream_rates_hz[EKF_STATUS_REPORT]
    assert ekf_hz >= 1.0
    assert M.MAVLINK_MSG_ID_ESTIMATOR_STATUS not in plan.stream_rates_hz
    assert rep.outcome == "health", rep.reason
    assert rep.reason.endswith("invalid for 1.0 s (EKF_STATUS_REPORT)"), rep.reason
    assert mode is Behaviour.LAND
    # (was + 0.05 for the loop pass, rate_hz's 20 Hz floor; the planned rate's period is
    # what a pass takes: 32 Hz measured. 13.86 s measured against [13.0, 14.21])
    queue_s = DEFAULT_FIFO_BYTES / (57600 / 10)  # 0.18 s
    latest_s = fail_s + 1.0 / ekf_hz + 1.0 + queue_s + 1.0 / bridge.rate_hz
    assert fail_s + 1.0 <= rep.handover_t_s <= latest_s


def test_at_57600_baud_px4_streams_within_its_data_rate_and_its_defaults_are_stopped(
    tmp_path: Path,
) -> None:
    """PX4 over a 57600 radio: the downlink is planned within PX4's serial data rate (half the
    line), and the streams the mock sends unasked as PX4 does (GLOBAL_POSITION_INT 30 Hz,
    SYSTEM_TIME, HOME_POSITION: not read by the bridge) are stopped, as the mock's own stream
    table says after the flight (an interval of -1 leaves no period)."""
    cfg = replace(mock_config(4.0), serial="pty", baud=57600)
    with SitlMock(cfg) as mock:
        path, baud = mock.address
        streams = mock.endpoint.streams
        unasked = (
            M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
            M.MAVLINK_MSG_ID_SYSTEM_TIME,
            M.MAVLINK_MSG_ID_HOME_POSITION,
        )
        assert all(streams.period[i] is not None for i in unasked)  # streamed unasked
        bridge = Bridge(
            FlyConfig(
                connect=f"{path},{baud}", arm=True, log_dir=tmp_path, duration_s=3.0, lockstep=True
            ),
            build_controller(g=9.80665),
            Setpoint(),
        )
        rep = bridge.run()
        stopped = {i: streams.period[i] for i in unasked}
        sample_period = streams.period[M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION]
        grid = streams.grid
    assert rep.outcome == "completed", rep.reason
    plan = bridge.link_plan
    assert plan is not None and plan.autopilot == "px4" and plan.downlink_share == 0.5
    assert plan.downlink_bytes_s <= 0.5 * 5760
    # the plan's figure for this link (the budget's arithmetic: tests/unit/test_link_budget.py)
    assert bridge.rate_hz == plan.setpoint_rate_hz == 26.0
    assert stopped == dict.fromkeys(unasked)
    # the 26 Hz asked, 1e6 / 26 µs (38461.54 as the command's float32 param), kept in whole µs
    # (truncated) as PX4 keeps an interval: 38461 µs, 400 × 38461 / 1e6 steps at 400 Hz, not
    # rounded to the 5 ms grain's 40 ms (16 steps)
    assert grid.hz == 400 and sample_period == Fraction(400 * 38_461, 1_000_000)
