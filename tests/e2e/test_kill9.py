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
from vt_offboard.settings.flight import FlightSettings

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
            # what the kill must not lose, counted with numpy, not with the log's reader (a
            # chunk file appears whole or not at all: written aside, then renamed)
            rows_on_disk = sum(np.load(f).shape[0] for f in chunks.glob("chunk-*.npy"))
            t_kill = mock.sim_time_s
            os.kill(proc.pid, signal.SIGKILL)
            assert proc.wait(timeout=30) == -signal.SIGKILL
            _wait(lambda: mock.autopilot.mode.behaviour is not Behaviour.OFFBOARD, "failsafe")
            # the last setpoint, read once the failsafe acted: a setpoint the bridge sent just
            # before it died may still have been in the mock's socket when the kill returned
            # (it is taken at the instant of the sample it answers, which can lie one sample
            # period after the last one read here); a second later of the mock's time it is in
            with mock.lock:
                sp = mock.autopilot.setpoint
                assert sp is not None
                t_last_sp = sp.t_s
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
    # The mock's rule (Autopilot._rules): t − t_sp > COM_OF_LOSS_T, checked after each 2.5 ms
    # physics step (400 Hz), t_sp a step's time: the mode changes on the step at loss_t + 2.5 ms
    # (or at loss_t exactly, where the running sum t_s += dt rounds above loss_t). The truth
    # log writes every 8th step (50 Hz), the row after the change at most 7 steps later, its
    # t_s to 4 decimals (the 2.5 ms grid exactly). So gap ∈ [loss_t, loss_t + 8 steps = 20 ms]
    # (measured 1.02 s at loss_t = 1 s); 1e-9 is float64 rounding of two times since boot
    # (was [loss_t − 2.5 ms, loss_t + 50 ms]: a failsafe a whole 20 ms truth row late passed).
    assert loss_t - 1e-9 <= gap <= loss_t + 0.02 + 1e-9, f"left OFFBOARD {gap:.4f} s after sp"
    z = [float(r["z_ned"]) for r in rows]  # NED
    # the paper route flies at 1 m (offset (0, 0, 1)) and was held by its last setpoint for
    # the 1 s of loss (measured z = −1.008 m); half its height tells "airborne" from "on the
    # ground" with the whole margin either side
    assert z[first_land] < -0.5, "it was flying when the failsafe took over"
    # the mock's ground contact sets z = 0 exactly (sitl_mock.dynamics: sitting on the ground)
    assert rows[-1]["on_ground"] == "1" and z[-1] == 0.0, "on the ground at the end"
    # the flight log up to the kill: whole chunks, read back, replayed
    lg = read_flight_log(log_dir)
    assert lg.meta["complete"] is False
    assert any("did not close its log" in note for note in lg.meta["log_notes"])
    t_rows = lg.columns["t_s"]
    # everything on disk before the kill, whole and in order (the writer flushes a chunk a
    # second of wall time: the rows after the last flush die with the process). How many rows
    # a wall second holds depends on the machine (lockstep runs as fast as it can), so the
    # floor is what numpy counted in the chunk files before the kill (was max(that, 300):
    # 300 rows is 3 s of the loop, a speed of the machine, not of the flight; 2745 measured)
    # (it starts after arming, which happens on a physics step at or before the first logged
    # sample; the truth's first armed row is at most 7 steps (17.5 ms) after that step; the
    # test's own t_armed, polled, can be later than the first logged row)
    t_arm_truth = t[armed.index("1")]
    assert len(lg) >= rows_on_disk > 0 and t_rows[0] >= t_arm_truth - 0.0175 - 1e-9
    assert t_rows[-1] <= t_kill and np.all(np.diff(t_rows) > 0)
    # whole: in lockstep one row per attitude sample, asked at the loop's 100 Hz (rate_hz's
    # default) = 4 physics steps, so consecutive rows are 10 ms apart to float64 rounding; a
    # chunk lost in the middle (up to 1000 rows) would leave a gap of seconds
    np.testing.assert_allclose(np.diff(t_rows), 1.0 / FlightSettings().rate_hz, rtol=0, atol=1e-9)
    out = tmp_path / "replay"
    assert main(["replay", str(log_dir), "--out", str(out), "--no-plots"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["samples"] == len(lg)
