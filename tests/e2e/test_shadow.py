"""``vt-offboard shadow`` against the mock (issue 21, item 6): the mock flies itself (armed and
taken off by its pilot, holding position in AUTO.LOITER), shadow listens for 10 s of the mock's
time, and commands nothing.

Verdicts come from the mock (what its endpoint received, by message and by command id, recorded
by a wrapper around its own COMMAND_LONG handler; its mode and arming, and when they last
changed), from our tlog read with pymavlink (``tests/e2e/tlog_frames.py``: what we sent; the
mock's ATTITUDE_TARGET thrust), and from the mock's hold point; the log's would-have thrust is
judged against the mock's own thrust command and its vehicle's true hover thrust. Free-running
(shadow answers no sample, so a lockstep mock would never engage): the verdicts are bounds
that do not depend on timing.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from sitl_mock.mock import SitlMock
from tests.e2e.conftest import mock_config
from tests.e2e.tlog_frames import OUR_SYSTEM
from tests.peers.tlog import read_tlog
from vt_offboard.cli import EXIT_OK, main
from vt_offboard.flightlog import read_flight_log
from vt_offboard.stop import StopRequest

pytestmark = pytest.mark.e2e

SPEEDUP = 2.0
SHADOW_S = 10.0
#: what shadow may send, and the one command among them
ALLOWED = {"HEARTBEAT", "COMMAND_LONG", "PARAM_REQUEST_READ"}
SET_MESSAGE_INTERVAL = 511
MAV_FRAME_LOCAL_NED = 1


def _until(mock: SitlMock, what: str, pred: Callable[[Any], bool], wall_s: float = 60.0) -> None:
    """Wait (with a deadline) until ``pred(autopilot)`` holds, looked at under the mock's lock."""
    end = time.monotonic() + wall_s
    while time.monotonic() < end:
        with mock.lock:
            if pred(mock.autopilot):
                return
        time.sleep(0.005)
    raise AssertionError(f"the mock never got to: {what}")


def _fly_itself(mock: SitlMock, altitude_m: float = 2.0) -> None:
    """The pilot arms and takes off (on the mock, not over MAVLink, as an RC would): the mock
    climbs in AUTO.TAKEOFF and holds in AUTO.LOITER."""
    _until(mock, "a position estimate", lambda ap: ap.position_valid)
    with mock.lock:
        assert mock.autopilot.arm(True) == 0
        assert mock.autopilot.takeoff(altitude_m) == 0
    _until(
        mock,
        "holding at altitude",
        lambda ap: ap.mode.name == "AUTO.LOITER" and -ap.state.position_ned[2] > altitude_m - 0.2,
    )


def _record_commands(mock: SitlMock) -> list[tuple[int, int]]:
    """Every COMMAND_LONG the mock's endpoint handles, as (sender's system, command id)."""
    seen: list[tuple[int, int]] = []
    handlers = mock.endpoint._handlers
    original = handlers["COMMAND_LONG"]

    def record(msg: Any) -> None:
        seen.append((msg.get_srcSystem(), int(msg.command)))
        original(msg)

    handlers["COMMAND_LONG"] = record
    return seen


def _shadow(mock: SitlMock, log_dir: Path, stop: StopRequest, *extra: str) -> int:
    host, port = mock.address
    return main(
        [
            *("shadow", "--connect", f"udpout:{host}:{port}", "--duration", f"{SHADOW_S:g}"),
            *("--log", str(log_dir), "--stale-s", f"{0.2 * SPEEDUP:g}", *extra),
        ],
        stop=stop,
    )


def test_shadow_beside_the_mock_holding_commands_nothing_and_logs_both_commands(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """10 s of shadow beside the mock holding position: exit 0, both files; the mock received
    nothing but HEARTBEATs, PARAM_REQUEST_READs and COMMAND_LONG 511 (SET_MESSAGE_INTERVAL),
    its mode and arming never changed; our tlog holds nothing else of ours; the reference is the
    mock's hold point; the would-have thrust is within a sane band of the mock's own thrust."""
    with SitlMock(mock_config(SPEEDUP, ideal=False, lockstep=False)) as mock:
        _fly_itself(mock)
        with mock.lock:
            received_before = dict(mock.endpoint.received)
            mode_since, armed_since = mock.autopilot.mode_since_s, mock.autopilot.armed_since_s
            hold_ned = mock.autopilot.position_target()
            hover_true = mock.autopilot.vehicle.hover_thrust
        commands = _record_commands(mock)
        rc = _shadow(mock, tmp_path, StopRequest())
        time.sleep(0.2)  # anything still on its way arrives
        with mock.lock:
            received = {k: v - received_before.get(k, 0) for k, v in mock.endpoint.received.items()}
            ap = mock.autopilot
            mode, armed = ap.mode.name, ap.armed
            still = (ap.mode_since_s, ap.armed_since_s) == (mode_since, armed_since)
    out = capsys.readouterr().out
    assert rc == EXIT_OK
    assert (tmp_path / "flight.npz").is_file() and (tmp_path / "flight.tlog").is_file()
    # the mock's verdict: what reached it, what it did
    got = {k for k, v in received.items() if v}
    assert got <= ALLOWED, got - ALLOWED
    assert commands, "no SET_MESSAGE_INTERVAL reached the mock: the streams were never asked for"
    assert {c for _, c in commands} == {SET_MESSAGE_INTERVAL}, commands
    assert mode == "AUTO.LOITER" and armed and still
    # our tlog's verdict (pymavlink's reader): nothing else of ours went out
    frames = read_tlog(tmp_path / "flight.tlog")
    ours = [f for f in frames if f.src_system == OUR_SYSTEM]
    assert {f.type for f in ours} <= ALLOWED
    assert all(f.msg.command == SET_MESSAGE_INTERVAL for f in ours if f.type == "COMMAND_LONG")
    # the log: 10 s of the mock's time, the law's certificate, the reference = the hold point
    lg = read_flight_log(tmp_path / "flight.npz")
    c = lg.columns
    t = c["t_s"]
    # shadow ends on the first pass at SHADOW_S after its start (the autopilot's clock, run
    # on from the wall between samples); its last row is at most one 50 Hz sample (20 ms)
    # earlier, plus the delivery delay of a free-running link on a loaded machine: 0.1 s of
    # the mock's time is 50 ms of wall at 2× (9.995 s measured). A load margin, not derived
    assert t[-1] - t[0] >= SHADOW_S - 0.1
    law = c["action"] == 0
    # every row is the law's on an idle machine (1009 of 1009 measured); free-running, a
    # stall longer than stale_s (0.4 s of the mock's time, 0.2 s of wall) makes fallback rows:
    # the 10 % is that load margin, not derived. Mostly-not-the-law (a wrong verdict) fails
    assert law.sum() > 0.9 * len(t)
    for k in ("V", "W", "xi"):
        assert np.isfinite(c[k][law]).all(), k
    assert hold_ned is not None
    # the hold point as the mock reports positions: in its local frame (origin offset)
    (n, e, d), _ = hold_ned
    on, oe, od = mock.config.local_origin_offset_ned
    hold_enu = [e + oe, n + on, -(d + od)]
    # the target crosses the wire as float32 (POSITION_TARGET_LOCAL_NED): rounding of at most
    # half an ulp, 1.2e-7 m at the hold's 2.3 m (2–4 m: ulp 2.4e-7), less near 0 horizontally;
    # one ulp allowed (4.4e-8 measured; was 1e-5, 40 ulps). A wrong offset or axis is ≥ 0.3 m
    np.testing.assert_allclose(
        lg.vec("p_ref")[law], np.tile(hold_enu, (law.sum(), 1)), rtol=0, atol=2.4e-7
    )
    # the autopilot's columns are the mock's ATTITUDE_TARGETs as sent (float32 on the wire)
    sent_targets = {
        round(f.msg.time_boot_ms): f.msg.thrust
        for f in frames
        if f.type == "ATTITUDE_TARGET" and f.src_system != OUR_SYSTEM
    }
    ap_t = c["ap_t_s"][np.isfinite(c["ap_t_s"])]
    ap_thrust = c["ap_thrust_norm"][np.isfinite(c["ap_t_s"])]
    for tk, thrust in zip(ap_t, ap_thrust, strict=True):
        # the same float32 decoded by pymavlink and by the bridge, kept as float64 by both:
        # equal exactly (was approx, abs=1e-7: an ulp at 0.5 is 6e-8, a slack for nothing)
        assert sent_targets[round(tk * 1000)] == thrust
    # the would-have thrust against the mock's own: in its band, and both near the true hover
    in_span = [v for k, v in sent_targets.items() if t[0] <= k / 1000 <= t[-1]]
    mock_thrust = float(np.median(in_span))
    would = float(np.median(c["thrust_norm"][law]))
    # holding, the mock's thrust is what balances gravity: its linear rotors give m g at
    # hover_true, over cos(tilt) (a 1.5° estimate tilt: +1.7e-4 relative); the median of 500
    # targets takes out the loop's noise and the vertical accelerations of its settling after
    # the climb (6e-4 measured; was < 0.03, 6 % of the hover)
    assert abs(mock_thrust - hover_true) < 0.005, (mock_thrust, hover_true)
    # ours sits 0.014 below the mock's (measured): the mock is still settling above its hold
    # point after the climb (the law's p_z median +17.5 cm over the 10 s), and the law's
    # position term pushes down, k_p σ_p (σ_p² + p²)^(−1/2) p = 0.33 m/s² of gains_z (2, 0.5),
    # with ŵ_z's 0.07 m/s²: 0.4 m/s² ≈ 0.02 of thrust. The bound is that term's saturation,
    # k_p σ_p = 1 m/s² ≈ 0.05 of thrust: beyond it, something other than a position error
    assert abs(would - mock_thrust) < 0.05, (would, mock_thrust)
    assert "compared" in out and "nothing that commands" in out
    rep = lg.meta["report"]
    # a row per decision the law made; a cycle on the timer with no new sample (free-running:
    # a sample late) holds the last decision and writes no row (Pilot.decide, the recorder)
    assert rep["outcome"] == "completed" and rep["cycles"] == len(t) + rep["held_cycles"]


def test_replay_of_a_shadow_log_compares_the_two(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``replay DIR`` of a shadow log prints the comparison, and its metrics.json holds it:
    the same targets compared as the shadow's own summary, from the log alone."""
    with SitlMock(mock_config(SPEEDUP, ideal=False, lockstep=False)) as mock:
        _fly_itself(mock)
        assert _shadow(mock, tmp_path / "log", StopRequest()) == EXIT_OK
    summary = capsys.readouterr().out
    rc = main(["replay", str(tmp_path / "log"), "--out", str(tmp_path / "replay"), "--no-plots"])
    printed = capsys.readouterr().out
    assert rc == 0
    m = json.loads((tmp_path / "replay" / "metrics.json").read_text(encoding="utf-8"))
    cmp = m["shadow"]
    # the mock's ATTITUDE_TARGET asked at 50 Hz: 500 in the 10 s (500 of 501 compared,
    # measured). A target is compared only between two law cycles ≤ 0.1 s apart, so a stall
    # of the free-running link loses the targets in it: the 20 % is a load margin, not derived
    assert cmp["compared"] > 0.8 * SHADOW_S * 50
    line = f"compared {cmp['compared']} of the autopilot's {cmp['targets']} ATTITUDE_TARGETs"
    assert line in printed and line in summary
    # TODO(tolerance): a hover, rates of a few 0.1 rad/s (roll difference RMS 0.32 rad/s, max
    # 0.97, measured): the two controllers correct different errors (ours 12 cm from the hold
    # point horizontally, median, while the mock settles on its own estimate), but what their
    # rates should differ by is not worked out: 1.0 is not derived, and a roll rate of ours of
    # the wrong sign might still pass it
    assert cmp["rate_diff_rad_s"]["roll"]["rms"] < 1.0


def test_ctrl_c_ends_shadow_with_exit_0_and_the_log_written(tmp_path: Path) -> None:
    """A stop request 3 s (the mock's time) into shadowing: exit 0, flight.npz and flight.tlog
    written, its rows ending after the request and well before the 10 s, outcome 'stopped'."""
    stop = StopRequest()
    with SitlMock(mock_config(SPEEDUP, ideal=False, lockstep=False)) as mock:
        _fly_itself(mock)
        with mock.lock:
            t_start = mock.autopilot.t_s
        asked: list[float] = []

        def ctrl_c() -> None:
            _until(mock, "3 s of shadowing", lambda ap: ap.t_s >= t_start + 3.0 + 1.0)
            with mock.lock:
                asked.append(mock.autopilot.t_s)
            stop.record("SIGINT")

        th = threading.Thread(target=ctrl_c, daemon=True)
        th.start()
        rc = _shadow(mock, tmp_path, stop)
        th.join(5.0)
    assert asked, "the stop request never came"
    assert rc == EXIT_OK
    assert (tmp_path / "flight.npz").is_file() and (tmp_path / "flight.tlog").is_file()
    lg = read_flight_log(tmp_path / "flight.npz")
    t = lg.columns["t_s"]
    assert len(t) > 0
    # it shadowed until the request (its last row within a 20 ms sample and the loop's pass
    # of it: −7.5 ms measured; 0.5 s of the mock's time, 0.25 s of wall at 2×, is a load
    # margin; a stop taken at the start would end ~3 s early) ...
    assert t[-1] >= asked[0] - 0.5
    # ... and stopped there, not at the end: ~3 s of rows (measured) against the 10 s a lost
    # request would run
    assert t[-1] - t[0] < SHADOW_S - 2.0
    assert lg.meta["report"]["outcome"] == "stopped"
