"""Faults, each a test that can fail: stale data, refusals, link loss, reboot, bad input, Ctrl-C."""

from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from sitl_mock.mock import SitlMock
from sitl_mock.modes import TEMPORARILY_REJECTED
from tests.e2e.conftest import fly, mock_config
from vt_offboard.bridge import Bridge, FlyConfig
from vt_offboard.cli import main
from vt_offboard.config import build_controller
from vt_offboard.errors import CommandRejected, FlightAborted, FlightRefused, LinkTimeout
from vt_offboard.flightlog import read_flight_log
from vt_offboard.mavlink.link import Link, open_transport
from vt_offboard.trajectory import paper_trajectory

pytestmark = pytest.mark.e2e
SPEED = 2.0  # free-running on purpose (timing): at 4x a loaded machine stalls the shared GIL


#: the wall time a flight may take to arm and reach the action's instant (hang guard only)
AFTER_DEADLINE_S = 120.0


def _after(mock: SitlMock, sim_s: float, action) -> threading.Thread:  # type: ignore[no-untyped-def]
    """Run ``action`` once the mock's clock has advanced ``sim_s`` beyond the flight's start;
    never, if that has not come within :data:`AFTER_DEADLINE_S` of wall time (a hang guard: the
    test then fails on what the action should have caused)."""

    def run() -> None:
        end = time.monotonic() + AFTER_DEADLINE_S
        while not mock.autopilot.armed:
            if time.monotonic() > end:
                return
            time.sleep(0.01)
        t0 = mock.sim_time_s
        while mock.sim_time_s < t0 + sim_s:
            if time.monotonic() > end:
                return
            time.sleep(0.005)
        action()

    th = threading.Thread(target=run, daemon=True)
    th.start()
    return th


def test_stale_telemetry_never_feeds_the_law_and_falls_back_within_0_2s(tmp_path: Path) -> None:
    with SitlMock(mock_config(SPEED, lockstep=False)) as mock:
        mute_at: list[float] = []

        def mute() -> None:
            with mock.lock:  # the instant the streams stop, exactly (no step between)
                mute_at.append(mock.sim_time_s)
                mock.endpoint.mute(5.0)  # streams stop, heartbeats go on

        _after(mock, 8.0, mute)
        with pytest.raises(FlightAborted, match="stale"):
            fly(mock, tmp_path, duration_s=15.0)
        log = read_flight_log(tmp_path / "flight.npz")
        c = log.columns
        t_mute = mute_at[0]
        law_rows = c["action"] == 0
        # the last sample came at the mute or before (the samples at 100 Hz: within 10 ms of
        # it), and the law may fly on it while it is at most stale_s (0.2 s, LimitsSettings) old:
        # no law row after t_mute + 0.2 (1 ms: rounding of the millisecond clock only)
        assert c["t_s"][law_rows].max() <= t_mute + 0.2 + 1e-3, (
            "a setpoint was computed from stale data"
        )
        # the first fallback after it: on the first timer cycle (every 10 ms of the bridge's
        # clock once samples stop) past stale_s after the last sample, so in (t_mute + 0.2 −
        # 0.01, t_mute + 0.2 + 0.01]; the second 10 ms above is room for a pass the load delays
        # (free-running, on purpose), not derived. Below: a staleness limit shorter than stale_s
        t_fallback = c["t_s"][(c["action"] == 1) & (c["t_s"] > t_mute)]
        assert t_fallback.size, "no fallback after the mute"
        first_fallback = t_fallback.min()
        assert 0.2 - 0.01 < first_fallback - t_mute <= 0.2 + 0.02, first_fallback - t_mute
        assert mock.autopilot.mode.name == "AUTO.LAND", (
            "after the fallback the bridge hands over to Land"
        )
        sp = mock.autopilot.setpoint
        assert sp is not None and not sp.type_mask & 128, (
            "fallback setpoints are level attitude, not rates"
        )


def test_offboard_refused_gives_a_clear_error_and_nothing_is_sent_after(tmp_path: Path) -> None:
    with SitlMock(mock_config(SPEED, lockstep=False)) as mock:
        ap = mock.autopilot

        def refuse(*_: float) -> int:
            ap.say(2, "Switching to Offboard is currently not available")
            return TEMPORARILY_REJECTED

        ap.set_mode_px4 = refuse  # type: ignore[method-assign]
        with pytest.raises(
            CommandRejected, match="OFFBOARD rejected: MAV_RESULT_TEMPORARILY_REJECTED"
        ) as exc:
            fly(mock, tmp_path)
        assert "not available" in str(exc.value)
        time.sleep(0.1)  # what was already on the wire lands
        n = mock.endpoint.received["SET_ATTITUDE_TARGET"]
        # 0.5 s of wall time is 100 setpoints at the loop's 100 Hz (2x): a bridge that streams
        # on shows at once; only one that sends rarer than 2 Hz could hide in it
        time.sleep(0.5)
        assert mock.endpoint.received["SET_ATTITUDE_TARGET"] == n
        assert not ap.armed


def test_arming_refused_gives_a_clear_error(tmp_path: Path) -> None:
    with SitlMock(mock_config(SPEED, lockstep=False)) as mock:
        mock.autopilot.params.set("MOCK_PREARM_FAIL", 1)
        with pytest.raises(CommandRejected, match=r"ARM rejected.*pre-arm"):
            fly(mock, tmp_path)


def test_not_armed_and_no_arm_flag_is_refused(tmp_path: Path) -> None:
    with SitlMock(mock_config(SPEED, lockstep=False)) as mock:
        host, port = mock.address
        cfg = FlyConfig(connect=f"udpout:{host}:{port}", arm=False, log_dir=tmp_path)
        with pytest.raises(FlightRefused, match="not armed"):
            Bridge(cfg, build_controller(), paper_trajectory()).run()


def test_no_position_estimate_is_refused(tmp_path: Path) -> None:
    from pymavlink.dialects.v20 import common as m

    rates = {m.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 0.0, m.MAVLINK_MSG_ID_ODOMETRY: 0.0}
    with SitlMock(mock_config(SPEED, stream_rates_hz=rates, lockstep=False)) as mock:
        mock.endpoint._set_interval = lambda *_: 3  # type: ignore[method-assign]  # refuses to stream them
        with pytest.raises(FlightRefused, match="no position estimate"):
            fly(mock, tmp_path, position_timeout_s=1.0)


def test_heartbeat_lost_stops_safely(tmp_path: Path) -> None:
    with SitlMock(mock_config(SPEED, lockstep=False)) as mock:
        _after(mock, 8.0, lambda: mock.endpoint.mute(60.0, heartbeat=True))
        t0 = time.monotonic()
        with pytest.raises(LinkTimeout, match="link lost"):
            fly(mock, tmp_path, duration_s=20.0)
        # a deadline against a hang, not a measure: 8 s of the mock's time at 2x, set-up, and
        # the bridge's heartbeat timeout, which runs on the local clock (nothing from the vehicle
        # to time it by) take ~8 s of wall time here
        assert time.monotonic() - t0 < 30
        time.sleep(0.1)  # what was already on the wire lands
        n = mock.endpoint.received["SET_ATTITUDE_TARGET"]
        time.sleep(0.3)  # 60 setpoints at the loop's 100 Hz (2x): streaming on would show
        assert mock.endpoint.received["SET_ATTITUDE_TARGET"] == n, (
            "the bridge still streams after the loss"
        )


def test_autopilot_reboot_stops_safely(tmp_path: Path) -> None:
    with SitlMock(mock_config(SPEED, lockstep=False)) as mock:
        _after(mock, 8.0, mock.endpoint.reboot)
        with pytest.raises(LinkTimeout, match=r"reboot|HEARTBEAT"):
            fly(mock, tmp_path, duration_s=20.0)


def test_malformed_and_foreign_packets_are_ignored(tmp_path: Path) -> None:
    from pymavlink.dialects.v20 import common as m

    with SitlMock(mock_config(SPEED, lockstep=False)) as mock:
        host, port = mock.address
        link = Link(open_transport(f"udpout:{host}:{port}"))
        bridge_port = link.transport.sock.getsockname()[1]  # type: ignore[attr-defined]
        stop = threading.Event()

        def pollute() -> None:
            import socket

            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            foreign = m.MAVLink(None, srcSystem=77, srcComponent=1)
            k = 0
            while not stop.is_set():
                k += 1
                sock.sendto(os.urandom(40), ("127.0.0.1", bridge_port))
                bad = foreign.attitude_quaternion_encode(k, 0.0, 1.0, 0.0, 0.0, 9.0, 9.0, 9.0).pack(
                    foreign
                )
                sock.sendto(
                    bad, ("127.0.0.1", bridge_port)
                )  # another system's upside-down attitude
                time.sleep(0.005)
            sock.close()

        th = threading.Thread(target=pollute, daemon=True)
        th.start()
        cfg = FlyConfig(connect="unused", arm=True, log_dir=tmp_path, duration_s=10.0)
        bridge = Bridge(cfg, build_controller(g=9.80665), paper_trajectory(), link=link)
        try:
            rep = bridge.run()
        finally:
            stop.set()
            th.join()
            link.close()
        assert rep.outcome == "completed"
        # the paper route free-running: 9.0 mm RMS unloaded (test_bridge_flights' real-time
        # flight); 3 cm is room for the load and the polluter's thread, not derived. A foreign
        # attitude taken for ours (upside down) aborts on the tilt cone, it does not pass here
        assert rep.rms_error_m < 0.03, rep.rms_error_m
        assert rep.link_counters.get("rx_bad", 0) > 0
        assert bridge.session is not None and bridge.session.telem is not None
        # one foreign frame every 5 ms of wall time over a ~7 s flight: over 1000; 100 says
        # they came and were counted as foreign
        assert bridge.session.telem.foreign > 100


def test_ctrl_c_lands_then_exits_0(tmp_path: Path) -> None:
    with SitlMock(mock_config(SPEED, lockstep=False)) as mock:
        host, port = mock.address
        main_thread = threading.main_thread().ident
        assert main_thread is not None
        _after(mock, 7.0, lambda: signal.pthread_kill(main_thread, signal.SIGINT))
        rc = main(
            [
                "fly",
                "--connect",
                f"udpout:{host}:{port}",
                "--arm",
                "--duration",
                "30",
                "--log",
                str(tmp_path),
                "--no-plots",  # the mode is read once fly exits: no plots meanwhile
            ]
        )
        assert rc == 0
        assert mock.autopilot.mode.name == "AUTO.LAND"
        log = read_flight_log(tmp_path / "flight.npz")
        assert log.meta["report"]["outcome"] == "interrupted"
        # it flew before the Ctrl-C: ~7 s of law cycles at 100 Hz (T is NaN where the law did
        # not run); 100 is a floor for "flew", not a measure
        assert np.isfinite(log.columns["T"]).sum() > 100
