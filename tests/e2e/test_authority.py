"""The pilot always wins, against the mock (issue 19): a mode change or a disarm by someone
else, or another controller's setpoints, and the bridge sends nothing more and commands
nothing; one controller at a time; a NaN never reaches the wire.

Verdicts come from the mock's own state (its mode and arming, the setpoints and commands it
received, with their simulated times) and from the bridge's tlog read by pymavlink
(tests/e2e/tlog_frames.py), not from the bridge's report alone. Lockstep: the instant each
event happens at is the same on any machine.
"""

from __future__ import annotations

import contextlib
import logging
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from sitl_mock.mock import SitlMock
from sitl_mock.modes import PX4_MAIN_AUTO, PX4_MAIN_OFFBOARD, PX4_MODES, PX4_SUB_LOITER
from tests.e2e.conftest import mock_config, realtime_priority
from tests.e2e.tlog_frames import OUR_SYSTEM, first_heartbeat, offboard_armed, sent_after
from tests.peers.tlog import read_tlog
from vt_offboard.bridge import Bridge, FlyConfig
from vt_offboard.cli import EXIT_REFUSED, EXIT_TAKEN_OVER, main
from vt_offboard.config import build_controller
from vt_offboard.errors import FlightRefused, TakenOver
from vt_offboard.flightlog import read_flight_log
from vt_offboard.trajectory import paper_trajectory

pytestmark = pytest.mark.e2e
PX4_HOLD_MODE = (PX4_MAIN_AUTO << 16) | (PX4_SUB_LOITER << 24)
OURS = ("SET_ATTITUDE_TARGET", "COMMAND_LONG", "SET_MODE", "PARAM_SET")
#: one loop period at the default 100 Hz (s of the mock's simulated time)
PERIOD_S = 0.01
SET_ATTITUDE_TARGET = 82  # its MAVLink message id


def _silent_after(frames: list[Any], hb_wall_s: float) -> None:
    """Nothing of ours in the tlog after the HEARTBEAT stamped ``hb_wall_s`` but one setpoint.

    The link stamps each frame as it reads or sends it, and the pass that reads a HEARTBEAT
    acts on it before it sends (Session.spin dispatches, then the pass decides), except when a
    reply or a spent budget ends a pass: the rest of what was read is held for the next pass
    (:meth:`Session.spin`), so the pass that ends there may still send one setpoint (a pass sends
    at most one) after the held HEARTBEAT's stamp. A count, not a wall-clock slack: in lockstep
    a loop period of wall time holds any number of cycles."""
    late = sent_after(frames, hb_wall_s, OURS)
    assert [f.type for f in late] in ([], ["SET_ATTITUDE_TARGET"]), [f.type for f in late]


def _at_sim_time(mock: SitlMock, t_after_arm_s: float, action: Any) -> threading.Thread:
    """Run ``action()`` under the mock's lock once its clock is ``t_after_arm_s`` past arming
    (the mock's time: in lockstep the same instant of the flight on any machine)."""

    def run() -> None:
        end = time.monotonic() + 120.0
        while time.monotonic() < end:
            with mock.lock:
                ap = mock.autopilot
                if ap.armed and ap.t_s >= ap.armed_since_s + t_after_arm_s:
                    action(ap)
                    return
            time.sleep(0.002)

    th = threading.Thread(target=run, daemon=True)
    th.start()
    return th


def _bridge(mock: SitlMock, tmp: Path, **kw: Any) -> Bridge:
    host, port = mock.address
    cfg = FlyConfig(
        connect=f"udpout:{host}:{port}",
        arm=kw.pop("arm", True),
        log_dir=tmp,
        duration_s=kw.pop("duration_s", 12.0),
        lockstep=mock.config.lockstep,
        **kw,
    )
    return Bridge(cfg, build_controller(g=9.80665), paper_trajectory())


def _received_after(mock: SitlMock, kind: str) -> int:
    with mock.lock:
        return int(mock.endpoint.received[kind])


def test_a_pilot_switching_to_hold_mid_route_stands_and_the_bridge_goes_silent(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """An RC switch to HOLD 8 s after arming (on the route): exit 7, the mock stays in HOLD (no
    LAND, no OFFBOARD again), and the tlog holds nothing of ours after the first HEARTBEAT in
    HOLD but what was already on its way (one setpoint: _silent_after)."""
    switched: list[float] = []
    with SitlMock(mock_config(4.0)) as mock:

        def pilot(ap: Any) -> None:
            ap.set_mode_raw(PX4_HOLD_MODE)  # as an RC mode switch does: not over MAVLink
            switched.append(ap.t_s)

        _at_sim_time(mock, 8.0, pilot)
        host, port = mock.address
        connect = f"udpout:{host}:{port}"
        rc = main(
            [
                *("fly", "--connect", connect, "--arm", "--duration", "20", "--lockstep"),
                *("--log", str(tmp_path)),
            ]
        )
        time.sleep(0.3)  # anything still in flight arrives
        commands_at_end = _received_after(mock, "COMMAND_LONG")
        with mock.lock:
            mode, armed = mock.autopilot.mode.name, mock.autopilot.armed
            mode_since = mock.autopilot.mode_since_s
    assert switched, "the pilot's switch never happened"
    assert rc == EXIT_TAKEN_OVER
    assert mode == "AUTO.LOITER" and armed  # the pilot's HOLD stands
    # and no mode came after it: both are the mock's clock read at the switch (the same float);
    # approx's 1e-6 relative (12 µs at 12 s) is far under a physics step (2.5 ms)
    assert mode_since == pytest.approx(switched[0])
    err = capsys.readouterr().err
    assert "taken over" in err and "Traceback" not in err
    frames = read_tlog(tmp_path / "flight.tlog")
    flying = first_heartbeat(frames, offboard_armed)
    hold = first_heartbeat(
        frames, lambda m: (m.custom_mode >> 16) & 0xFF == PX4_MAIN_AUTO, flying.wall_s
    )
    _silent_after(frames, hold.wall_s)
    log = read_flight_log(tmp_path / "flight.npz")
    rep = log.meta["report"]
    assert rep["outcome"] == "taken_over"
    assert rep["taken_over"]["mode"] == "HOLD"
    # every command the mock received is one the tlog shows before the pilot's HOLD
    before = [f for f in frames if f.type == "COMMAND_LONG" and f.src_system == OUR_SYSTEM]
    assert commands_at_end == len(before)
    assert all(f.wall_s <= hold.wall_s for f in before)


def test_a_disarm_in_flight_ends_the_run_commanding_nothing(tmp_path: Path) -> None:
    """A kill switch (forced disarm) on the route: TakenOver, the mock stays disarmed, nothing
    of ours in the tlog after the first disarmed HEARTBEAT (but one setpoint: _silent_after)."""
    with SitlMock(mock_config(4.0)) as mock:
        _at_sim_time(mock, 7.0, lambda ap: ap.arm(False, force=True))
        bridge = _bridge(mock, tmp_path)
        with pytest.raises(TakenOver, match="disarmed"):
            bridge.run()
        time.sleep(0.3)
        with mock.lock:
            armed = mock.autopilot.armed
    assert not armed
    frames = read_tlog(tmp_path / "flight.tlog")
    flying = first_heartbeat(frames, offboard_armed)
    disarmed = first_heartbeat(frames, lambda m: not m.base_mode & 128, flying.wall_s)
    _silent_after(frames, disarmed.wall_s)


def test_a_second_controller_is_noticed_and_the_bridge_yields(tmp_path: Path) -> None:
    """Another client streams SET_ATTITUDE_TARGET (a different command) to the mock from 6 s
    after arming, at the bridge's own rate; the mock reports the setpoint it follows in
    ATTITUDE_TARGET, and the bridge, seeing setpoints that are not its own, yields (TakenOver)
    and sends nothing more. Free-running at 2x, so that the intruder's 200 Hz of wall time is
    100 Hz of the mock's, as ours (in lockstep the mock's clock runs as fast as we answer)."""
    from pymavlink import mavutil

    with SitlMock(mock_config(2.0, lockstep=False)) as mock:
        host, port = mock.address
        other = mavutil.mavlink_connection(f"udpout:{host}:{port}", source_system=200)
        stop = threading.Event()

        def intruder() -> None:
            while not stop.is_set():
                with mock.lock:
                    ap = mock.autopilot
                    go = ap.armed and ap.t_s >= ap.armed_since_s + 6.0
                if go:
                    other.mav.set_attitude_target_send(
                        0, 1, 1, 128, [1, 0, 0, 0], 0.0, 0.0, 0.3, 0.47
                    )
                time.sleep(0.005)

        th = threading.Thread(target=intruder, daemon=True)
        th.start()
        bridge = _bridge(mock, tmp_path, duration_s=20.0)
        try:
            with pytest.raises(TakenOver, match="not ours"):
                bridge.run()
        finally:
            stop.set()
            th.join(5.0)
            other.close()
        flown_s = bridge.report.flight_time_s
        # the intruder has stopped: what the mock receives now would be ours
        n = _received_after(mock, "SET_ATTITUDE_TARGET")
        # 0.5 s of wall time at 2x: 100 setpoints at our 100 Hz, were we still streaming
        time.sleep(0.5)
        assert _received_after(mock, "SET_ATTITUDE_TARGET") == n  # silent once it yielded
    # it flew until the intruder came (6 s after arming; the flight's clock starts at arming,
    # a few ms later), and not to the end (20 s).
    # TODO(tolerance): how soon it yields is not bounded: seen 0.17, 0.17, 0.67 and 1.44 s
    # after the intruder's start (free-running at 2x, 4 runs); SetpointEcho's rule (2 of the
    # last 10 ATTITUDE_TARGET reports at 10 Hz matching none of ours) explains ~0.2 s when the
    # mock follows the intruder's setpoints in most reports, not the 1.44 s (how often the
    # intruder's thread gets to send under the GIL and the load is unknown)
    assert 6.0 < flown_s < 20.0, flown_s
    frames = read_tlog(tmp_path / "flight.tlog")
    flying = first_heartbeat(frames, offboard_armed)
    # no command of any kind once the flight was on (no LAND over the other controller)
    assert sent_after(frames, flying.wall_s, ("COMMAND_LONG", "SET_MODE")) == []
    assert bridge.report.taken_over["why"].startswith("another controller")


def test_fly_refuses_a_vehicle_armed_in_offboard_under_another_controller(tmp_path: Path) -> None:
    """One controller at a time: a first bridge flies; a second `fly` to the same vehicle is
    refused (exit 5) with the reason, and never sends a setpoint; `--take-over` is named.
    Free-running (two clients, one mock) at 1x and at the priority ``--realtime`` gives, where
    permitted: the first must complete, and at 2x and normal priority a machine loaded 8 times
    over once starved it."""
    with realtime_priority(), SitlMock(mock_config(1.0, lockstep=False)) as mock:
        first = _bridge(mock, tmp_path / "first", duration_s=6.0)
        th = threading.Thread(target=lambda: _swallow(first.run), daemon=True)
        th.start()
        end = time.monotonic() + 60
        while first.phase != "flying" and time.monotonic() < end:
            time.sleep(0.01)
        assert first.phase == "flying"
        second = _bridge(mock, tmp_path / "second", arm=False, system_id=246)
        with pytest.raises(FlightRefused, match=r"another controller.*--take-over"):
            second.run()
        th.join(60)
    frames = read_tlog(tmp_path / "second" / "flight.tlog")
    mine = [f for f in frames if f.src_system == 246 and f.type in OURS[:1]]
    assert mine == []
    assert first.report.outcome == "completed"


def _swallow(fn: Any) -> None:
    with contextlib.suppress(Exception):  # the thread's outcome is read from the bridge
        fn()


def test_fly_refuses_the_take_over_by_cli_exit_code(tmp_path: Path) -> None:
    """The same refusal through the command line: exit 5, before any setpoint."""
    with SitlMock(mock_config(2.0, lockstep=False)) as mock:
        with mock.lock:
            ap = mock.autopilot
            ap.arm(True, force=True)
            ap.mode = PX4_MODES[(PX4_MAIN_OFFBOARD, 0)]  # as another controller left it
        host, port = mock.address
        before = _received_after(mock, "SET_ATTITUDE_TARGET")
        rc = main(["fly", "--connect", f"udpout:{host}:{port}", "--log", str(tmp_path)])
        assert rc == EXIT_REFUSED
        assert _received_after(mock, "SET_ATTITUDE_TARGET") == before


def test_a_planted_nan_never_reaches_the_wire(tmp_path: Path, monkeypatch: Any) -> None:
    """The law made to return a NaN rate for 20 cycles on the route: those cycles are level
    fallbacks, the mock receives no non-finite setpoint (it would count and refuse it), and
    the flight goes on to complete."""
    from vt_offboard.flight import FlightLaw

    real = FlightLaw.step
    calls = {"n": 0}

    def poisoned(self: FlightLaw, *a: Any, **kw: Any) -> Any:
        cyc = real(self, *a, **kw)
        calls["n"] += 1
        if 700 <= calls["n"] < 720:
            return cyc._replace(rates_frd=(float("nan"), 0.0, 0.0))
        return cyc

    monkeypatch.setattr(FlightLaw, "step", poisoned)
    with SitlMock(mock_config(4.0)) as mock:
        rep = _bridge(mock, tmp_path, duration_s=4.0).run()
        with mock.lock:
            refused = mock.endpoint.counters["setpoints_rejected"]
    assert calls["n"] > 720
    assert rep.outcome == "completed"
    assert refused == 0
    frames = read_tlog(tmp_path / "flight.tlog")
    sat = [f.msg for f in frames if f.src_system == OUR_SYSTEM and f.type == "SET_ATTITUDE_TARGET"]
    values = np.array([[*m.q, m.body_roll_rate, m.body_pitch_rate, m.thrust] for m in sat])
    assert np.isfinite(values).all()
    log = read_flight_log(tmp_path / "flight.npz")
    # each of the 20 poisoned cycles fell back (1: FALLBACK); no other reason to fall back is
    # bounded here, hence at least
    assert (log.columns["action"] == 1).sum() >= 20


def test_the_hand_over_over_a_link_losing_35_percent_never_goes_silent(tmp_path: Path) -> None:
    """The paper route through a seeded relay that drops 35 % of the datagrams each way (a
    radio at the edge of its range): the flight reaches its end and hands over to AUTO.LAND;
    from the mock's entry into OFFBOARD to its AUTO.LAND the longest gap between our setpoints
    (every one we sent, as the relay saw them arrive, dropped or not) is at most 3 loop periods
    of the mock's simulated time; the mock's offboard-loss failsafe never acts (its mode goes
    OFFBOARD → AUTO.LAND and nothing else). Free-running at 1x: a lost sample cannot stall a
    lockstep clock here. The simulated clock, not the wall's: on a machine loaded many times over
    its cores a gap the whole process spends descheduled is a gap in the simulation too (the
    mock's clock slows, it never jumps), while one in which the mock runs and we do not is the
    vehicle's (CI of issue 24: 74 ms of wall time at a load average of 13). At the priority a
    busy companion runs the bridge at (``--realtime``), where permitted: at normal priority a
    machine loaded 7 times over starved the process for 42 ms of the mock's time."""
    from tests.lossy_relay import LossyRelay

    modes: list[tuple[float, str]] = []  # (the mock's simulated s, its mode) at each change
    with realtime_priority() as priority, SitlMock(mock_config(1.0, lockstep=False)) as mock:
        logging.getLogger(__name__).info("flown at %s", priority)
        stop = threading.Event()

        def watch() -> None:  # the mock's own mode timeline
            while not stop.is_set():
                with mock.lock:
                    m, t = mock.autopilot.mode.name, mock.sim_time_s
                if not modes or modes[-1][1] != m:
                    modes.append((t, m))
                time.sleep(0.002)

        th = threading.Thread(target=watch, daemon=True)
        th.start()
        relay = LossyRelay(mock.address, 0.35, 0.35, seed=35, clock=lambda: mock.sim_time_s)
        with relay:
            host, port = relay.client_side
            cfg = FlyConfig(
                connect=f"udpout:{host}:{port}", arm=True, log_dir=tmp_path, duration_s=12.0
            )
            rep = Bridge(cfg, build_controller(g=9.80665), paper_trajectory()).run()
            dropped = relay.counts.up_dropped, relay.counts.down_dropped
        stop.set()
        th.join(5)
    assert rep.outcome == "completed", rep.reason
    # the relay did drop, both ways: 35 % of ~1700 setpoints up and of the thousands of
    # telemetry frames down is hundreds each way; 100 only says "dropped", not how many
    assert min(dropped) > 100
    names = [m for _, m in modes]
    k = names.index("OFFBOARD")
    assert names[k : k + 2] == ["OFFBOARD", "AUTO.LAND"], modes
    t0, t1 = modes[k][0], modes[k + 1][0]
    sent = [t for t, msg_id in relay.up_log if msg_id == SET_ATTITUDE_TARGET and t0 <= t <= t1]
    # a setpoint on each sample that arrives, and when one is lost the timer's cycle 1.2
    # periods after the last (vt_offboard.attach.next_cycle_due): at least one per period. The
    # 10 % below it, and the longest gap's 3 periods against the 1.2 of a lost sample, are room
    # for a pass the machine's load delays (free-running), not derived; 3 periods is still a
    # thirtieth of the offboard-loss failsafe's COM_OF_LOSS_T (1 s, the mock's default)
    assert len(sent) > 0.9 * (t1 - t0) / PERIOD_S, f"{len(sent)} setpoints in {t1 - t0:.1f} s"
    gaps = np.diff([t0, *sent, t1])
    assert gaps.max() <= 3 * PERIOD_S, f"a {gaps.max() * 1e3:.0f} ms silence (simulated time)"


def test_when_every_hand_over_is_refused_the_level_setpoint_streams_until_the_pilot_acts(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """The route ends; the autopilot refuses LAND and HOLD (as a vehicle in a state that
    allows neither). The bridge never goes silent and never disarms: a level attitude at the
    hover thrust streams until the pilot takes the vehicle (POSCTL), then nothing more (exit
    7). Verdicts from the mock: its last setpoint came at the pilot's switch, attitude not
    rates, and it stayed armed throughout."""
    from sitl_mock.modes import PX4_MAIN_POSCTL, TEMPORARILY_REJECTED

    switched: list[float] = []
    with SitlMock(mock_config(4.0)) as mock:
        real_switch = mock.autopilot.set_mode_px4

        def refuse_hand_overs(ap: Any) -> None:  # once flying: land and hold are refused
            ap.land = lambda: TEMPORARILY_REJECTED
            ap.set_mode_px4 = lambda *_: TEMPORARILY_REJECTED

        _at_sim_time(mock, 1.0, refuse_hand_overs)
        bridge = _bridge(mock, tmp_path, duration_s=3.0)

        def pilot() -> None:
            # both hand-over modes refused (the bridge's own record), then 2 s of the mock's
            # time of the level stream, then the pilot's POSCTL
            end = time.monotonic() + 120.0
            while len(bridge.report.handover_refusals) < 2 and time.monotonic() < end:
                time.sleep(0.002)
            t1 = mock.sim_time_s
            while mock.sim_time_s < t1 + 2.0 and time.monotonic() < end:
                time.sleep(0.002)
            with mock.lock:
                real_switch(1, PX4_MAIN_POSCTL, 0)
                switched.append(mock.autopilot.t_s)

        th = threading.Thread(target=pilot, daemon=True)
        th.start()
        with pytest.raises(TakenOver):
            bridge.run()
        th.join(10)
        with mock.lock:
            ap = mock.autopilot
            sp, armed, disarmed_at = ap.setpoint, ap.armed, ap.armed_since_s
    assert switched
    # armed once, before the flight, never disarmed since: the switch came after the 5 s
    # transfer, the 3 s route and 2 s of the level stream, so the arming ≥ 10 s before it (a
    # re-arm at any time after the take-off began is later than that)
    assert armed and disarmed_at < switched[0] - 10.0, (disarmed_at, switched)
    assert sp is not None and not sp.type_mask & 128  # the last one: attitude, not rates
    # streamed right up to the pilot's switch: the mode still OFFBOARD (both hand-overs
    # refused), lockstep holds, every 10 ms sample is answered before the mock's time passes
    # it, and a setpoint takes the sample's time: the last ≥ the switch − 2 periods
    assert sp.t_s >= switched[0] - 2 * PERIOD_S, (sp.t_s, switched)
    assert bridge.report.handover_refusals, "the refusals were not reported"
    assert any("refuses every hand-over" in r.message for r in caplog.records)


def test_take_over_knowingly_the_first_controller_yields(tmp_path: Path) -> None:
    """A first bridge flies a circle; a second, told ``--take-over``, attaches to the armed
    vehicle in OFFBOARD and hovers it. The mock follows the second's setpoints, the first sees
    that the rates followed are not its own and yields (TakenOver, nothing more sent), the
    second completes and hands over to AUTO.LAND. Free-running: two clients answer one mock.
    (Two controllers commanding the same rates, both hovering a still vehicle, are not told
    apart by the rates: the first flies a circle so that its commands are its own.)"""
    from vt_offboard.trajectory import Setpoint, circle

    # at 1x and the --realtime priority where permitted: at 2x and normal priority a machine
    # loaded 8 times over once made the second's take-off guard fire (fixed at its cause since:
    # a start in the air has lifted off), and the load is no part of what is tested
    with realtime_priority(), SitlMock(mock_config(1.0, lockstep=False)) as mock:
        host, port = mock.address
        first = Bridge(
            FlyConfig(connect=f"udpout:{host}:{port}", arm=True, log_dir=tmp_path / "first",
                      duration_s=30.0),
            build_controller(g=9.80665),
            circle(radius_m=1.0, period_s=8.0, altitude_m=1.0),
        )  # fmt: skip
        outcome: list[str] = []

        def run_first() -> None:
            try:
                first.run()
                outcome.append(first.report.outcome)
            except TakenOver:
                outcome.append("taken_over")

        th = threading.Thread(target=run_first, daemon=True)
        th.start()
        end = time.monotonic() + 60
        # on the route: 800 cycles, the 5 s transfer and 3 s of the circle at 100 Hz
        while first.recorder.cycles < 800 and time.monotonic() < end:
            time.sleep(0.01)
        second = Bridge(
            FlyConfig(connect=f"udpout:{host}:{port}", arm=False, log_dir=tmp_path / "second",
                      duration_s=3.0, take_over=True, system_id=246),
            build_controller(g=9.80665),
            Setpoint((0.0, 0.0, 1.0)),
        )  # fmt: skip
        rep = second.run()
        th.join(30)
        with mock.lock:
            mode, armed = mock.autopilot.mode.name, mock.autopilot.armed
    assert outcome == ["taken_over"]
    assert first.report.taken_over["why"].startswith("another controller")
    assert rep.outcome == "completed", rep.reason
    assert mode == "AUTO.LAND" or not armed  # the second's hand-over, landing or landed
