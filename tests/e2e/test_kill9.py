"""Crash safety (issue 10, item 4): ``kill -9`` of a ``vt-offboard fly`` process mid-flight.

Nothing of the bridge runs after SIGKILL: no hand-over, no land command, no log close. What
must hold: the autopilot's own failsafe takes over (the mock, like PX4, leaves OFFBOARD
``COM_OF_LOSS_T`` after the last setpoint, into its ``COM_OBL_RC_ACT`` mode: here Land), read
from the mock's ground truth (its CSV truth log) and state, and the flight log up to the kill
opens in ``vt-offboard replay`` (the chunked format: whole chunks read back, a note that the log
was not closed). The mock runs in this process, the bridge in its own (lockstep: the outcome
does not depend on the machine's speed); every wait has a deadline.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from sitl_mock.mock import SitlMock
from sitl_mock.modes import Behaviour
from tests.e2e.conftest import mock_config
from vt_offboard.cli import main
from vt_offboard.flightlog import read_flight_log

pytestmark = pytest.mark.e2e
PX4_OFFBOARD = 6 << 16
PX4_LAND = (4 << 16) | (6 << 24)  # AUTO (4), sub-mode LAND (6)


def _wait(cond: Callable[[], bool], what: str, timeout_s: float = 60.0) -> None:
    end = time.monotonic() + timeout_s
    while not cond():
        assert time.monotonic() < end, f"timed out waiting for {what}"
        time.sleep(0.02)


def test_kill_9_mid_flight_the_mock_fails_safe_and_the_log_replays(tmp_path: Path) -> None:
    truth_csv = tmp_path / "truth.csv"
    log_dir = tmp_path / "log"
    with SitlMock(mock_config(2.0, truth_log=truth_csv)) as mock:
        with mock.lock:
            assert mock.autopilot.params.set("COM_OBL_RC_ACT", 4) is None  # land on loss
            loss_t = mock.autopilot.params["COM_OF_LOSS_T"]
        host, port = mock.address
        argv = ["fly", "--connect", f"udpout:{host}:{port}", "--arm", "--duration", "60"]
        err = (tmp_path / "fly.err").open("wb")
        proc = subprocess.Popen(
            [sys.executable, "-m", "vt_offboard.cli", *argv, "--lockstep", "--log", str(log_dir)],
            stdout=subprocess.DEVNULL,
            stderr=err,
        )
        try:
            chunks = log_dir / "flight.chunks"
            _wait(lambda: mock.autopilot.armed, "arming")
            t_armed = mock.sim_time_s
            # well into the route (past the 5 s transfer), whole chunks on disk
            _wait(lambda: mock.sim_time_s > t_armed + 8.0, "8 s of flight")
            _wait(lambda: len(list(chunks.glob("chunk-*.npy"))) >= 3, "three chunks")
            assert mock.autopilot.mode.behaviour is Behaviour.OFFBOARD
            rows_on_disk = len(read_flight_log(log_dir))  # what the kill must not lose
            t_kill = mock.sim_time_s
            os.kill(proc.pid, signal.SIGKILL)
            assert proc.wait(timeout=30) == -signal.SIGKILL
            with mock.lock:
                sp = mock.autopilot.setpoint
                assert sp is not None
                t_last_sp = sp.t_s
            _wait(lambda: mock.autopilot.mode.behaviour is not Behaviour.OFFBOARD, "failsafe")
            _wait(lambda: not mock.autopilot.armed, "landed and disarmed", 120.0)
        except AssertionError as exc:
            raise AssertionError(f"{exc}; fly said: {(tmp_path / 'fly.err').read_text()}") from exc
        finally:
            err.close()
            if proc.poll() is None:
                proc.kill()
                proc.wait(timeout=30)
    # the ground truth: OFFBOARD until COM_OF_LOSS_T after the last setpoint, then Land, down
    with truth_csv.open(encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    t = [float(r["t_s"]) for r in rows]
    modes = [int(float(r["custom_mode"])) for r in rows]
    flying = modes.index(PX4_OFFBOARD)
    first_land = next(i for i in range(flying, len(modes)) if modes[i] != PX4_OFFBOARD)
    assert modes[first_land] == PX4_LAND, f"custom_mode {modes[first_land]:#x}: not Land"
    armed = [r["armed"] for r in rows]
    assert armed[first_land] == "1"  # (and it disarmed after landing: waited for above)
    gap = t[first_land] - t_last_sp
    # (the rule is t - t_sp > COM_OF_LOSS_T, met at the first step past it: one 2.5 ms physics
    # step of slack below for floating point, one 20 ms truth row above)
    assert loss_t - 0.0025 <= gap <= loss_t + 0.05, f"left OFFBOARD {gap:.4f} s after the last sp"
    z = [float(r["z_ned"]) for r in rows]  # NED
    assert z[first_land] < -0.5, "it was flying when the failsafe took over"
    assert rows[-1]["on_ground"] == "1" and z[-1] > -0.05, "on the ground at the end"
    # the flight log up to the kill: whole chunks, read back, replayed
    lg = read_flight_log(log_dir)
    assert lg.meta["complete"] is False
    assert any("did not close its log" in note for note in lg.meta["log_notes"])
    t_rows = lg.columns["t_s"]
    # everything on disk before the kill, whole and in order (the writer flushes a chunk a
    # second of wall time: the rows after the last flush die with the process)
    # (it starts after arming: the truth's first armed row is at most one 20 ms row late; the
    # test's own t_armed, polled, can be later than the first logged row)
    t_arm_truth = t[armed.index("1")]
    assert len(lg) >= max(rows_on_disk, 300) and t_rows[0] > t_arm_truth - 0.02
    assert t_rows[-1] <= t_kill and np.all(np.diff(t_rows) > 0)
    out = tmp_path / "replay"
    assert main(["replay", str(log_dir), "--out", str(out), "--no-plots"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["samples"] == len(lg)
