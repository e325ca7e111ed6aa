"""A flight of the mock replayed from its ``.tlog``: the phases where the autopilot had them
(issue 23, 5). The former reader put HEARTBEATs on the autopilot's clock by their wall time
through one offset, which in lockstep or sped up placed a 25 s OFFBOARD phase at 0.2–2.5 s.

The truth is independent of the tlog and of the reader:

- the mock's autopilot itself: each mode it entered and when (``mode_since_s``, its clock),
  polled during the flight; the mock sends a HEARTBEAT in the same step as a mode change;
- the bridge's flight log (``flight.npz``): every cycle's ``t_s`` (autopilot time) and the
  ``custom_mode`` of the last HEARTBEAT it had, so every OFFBOARD row lies in the replayed
  OFFBOARD phase.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil

from sitl_mock.mock import SitlMock
from tests.e2e.conftest import fly, mock_config
from vt_offboard.config import build_controller
from vt_offboard.flight import FlightConfig
from vt_offboard.flightlog import read_flight_log
from vt_offboard.replay.readers import read_log
from vt_offboard.replay.report import analyse

pytestmark = pytest.mark.e2e
OFFBOARD = 6 << 16  # PX4's custom_mode of OFFBOARD (main mode 6)


def _stamp_gap_s(tlog: Path) -> float:
    """The largest step between consecutive autopilot time stamps (boot ms) in the file, read
    here with pymavlink: a HEARTBEAT lies between two of them, so its placement is within this
    of the truth."""
    mlog = mavutil.mavlogfile(str(tlog))
    last, gap = None, 0.0
    while (msg := mlog.recv_match()) is not None:
        if msg.get_srcSystem() != 1 or not hasattr(msg, "time_boot_ms"):
            continue
        t = msg.time_boot_ms / 1000
        if last is not None:
            gap = max(gap, t - last)
        last = t
    mlog.close()
    return gap


@pytest.mark.parametrize(
    ("lockstep", "speedup"), [(True, 4.0), (False, 4.0)], ids=["lockstep", "free-4x"]
)
def test_replayed_phases_are_where_the_autopilot_had_them(
    tmp_path: Path, lockstep: bool, speedup: float
) -> None:
    entered: list[tuple[str, float]] = []  # (mode, autopilot time it was entered)
    done = threading.Event()
    flight = FlightConfig(takeoff_s=2.0, ramp_s=3.0)  # as tests/e2e/test_replay_flown.py
    with SitlMock(mock_config(speedup, lockstep=lockstep)) as mock:

        def watch() -> None:
            while not done.is_set():
                with mock.lock:
                    now = (mock.autopilot.mode.name.split(".")[-1], mock.autopilot.mode_since_s)
                if not entered or entered[-1] != now:
                    entered.append(now)
                time.sleep(0.0005)

        watcher = threading.Thread(target=watch, daemon=True)
        watcher.start()
        try:
            _, report = fly(mock, tmp_path, duration_s=4.0, flight=flight, wait_landed=True)
        finally:
            done.set()
            watcher.join(5.0)
    assert report.outcome == "completed", report.outcome
    names = [n for n, _ in entered]
    assert "OFFBOARD" in names and "LAND" in names, entered
    tlog = Path(report.tlog_path)
    d = read_log(tlog)
    modes = d.modes
    # the same sequence of modes, each HEARTBEAT-placed within one stamp step of the mock's
    # own entry time (the mock stamps every stream at its exact simulated time; the step,
    # 10 ms at 100 Hz ATTITUDE_QUATERNION, is read from the file, not assumed)
    tol_s = _stamp_gap_s(tlog)
    assert 0 < tol_s <= 0.05
    got = {name: t for t, name in reversed(modes)}  # the first placement of each mode
    truth = dict(reversed(entered))  # the first entry into each mode
    for name in ("OFFBOARD", "LAND"):
        assert got[name] == pytest.approx(truth[name], abs=tol_s), (name, modes, entered)
    i_off = next(i for i, (_, n) in enumerate(modes) if n == "OFFBOARD")
    assert modes[i_off + 1][1] == "LAND"

    # the flight log: every cycle the bridge flew with an OFFBOARD heartbeat in hand lies in
    # the replayed OFFBOARD phase (a heartbeat reaches the bridge after it is sent, so not
    # one tolerance is needed here); the phase is as long as the flown one (the route,
    # 2 s of transfer and 4 s of route)
    c = read_flight_log(Path(report.log_path)).columns
    # (the law's and the fallback's rows: a hand-over row, action 3, may be stamped by the clock
    # model's extrapolation when no sample came, a fraction of a millisecond past the last one)
    rows = c["t_s"][(c["custom_mode"] == OFFBOARD) & (c["action"] <= 1)]
    assert len(rows) > 100
    t_off, t_land = modes[i_off][0], modes[i_off + 1][0]
    assert t_off <= rows.min() and rows.max() <= t_land
    assert rows.max() - rows.min() > 5.9  # 6 s flown at 100 Hz, less the first and last cycle

    # the report's phases, on its own clock (from the start of the attitude/position overlap)
    _, _, met = analyse(tlog, build_controller(g=9.80665), rate_hz=50.0)
    phases = {p["mode"]: p for p in met["phases"]}
    t0 = max(np.min(d.attitude.t_s), np.min(d.position.t_s))  # type: ignore[union-attr]
    assert phases["OFFBOARD"]["t0_s"] == pytest.approx(truth["OFFBOARD"] - t0, abs=tol_s)
    assert phases["OFFBOARD"]["t1_s"] == pytest.approx(truth["LAND"] - t0, abs=tol_s)
