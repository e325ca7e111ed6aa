"""Crash safety against the real PX4 v1.16 SIH (issue 10, item 4): ``kill -9`` of ``vt-offboard
fly`` mid-flight. PX4's own offboard-loss failsafe must take over (read from PX4 itself: its
HEARTBEATs after the kill, and ``vehicle_status.nav_state`` in its ULog), and the flight log up
to the kill must open in ``vt-offboard replay``.

One short flight on one PX4 instance (5 and up, out of the other PX4 tests' way), PX4 at 2x
real time and both processes at nice -10 where permitted (tests/px4/sitl.py); about a minute.
Skipped, with the reason, where ``../shared/peers/px4-sitl`` is absent. Every wait has a
deadline.
"""

from __future__ import annotations

import json
import os
import select
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink
from pyulog import ULog

from tests.px4.sitl import px4_missing_reason, realtime_prefix, start_px4
from vt_offboard.cli import main
from vt_offboard.flightlog import UnknownLogFormat, read_flight_log

pytestmark = [
    pytest.mark.px4,
    pytest.mark.skipif(px4_missing_reason() is not None, reason=str(px4_missing_reason())),
]
SPEED, NICE = 2.0, -10
NAV_OFFBOARD = 14  # vehicle_status.nav_state
PX4_MAIN_OFFBOARD = 6


def _flown_s(log_dir: Path) -> float:
    """Seconds of PX4's time the flight log holds so far (0 before its first chunk)."""
    try:
        t = read_flight_log(log_dir).columns["t_s"]
    except (UnknownLogFormat, KeyError):
        return 0.0
    return float(t[-1] - t[0]) if len(t) else 0.0


#: what the bridge reports when the *machine* failed the flight (as in test_px4_flights.py)
MACHINE_FAULTS = ("the control loop stalled", "link lost")


class MachineFault(RuntimeError):
    """The flight ended before the kill on a machine fault: fly again on a fresh PX4."""


def _fly_and_kill(workdir: Path, log_dir: Path) -> tuple[list[tuple[int, int]], list[Path]]:
    """One PX4, one flight, SIGKILL once 9 s of it are logged; PX4's HEARTBEATs after the kill
    (custom_mode, base_mode) until it leaves OFFBOARD (20 s at most), and its ULogs."""
    with start_px4(workdir, instance=5, speed=SPEED, tries=4, nice=NICE) as px4:
        cmd = [
            *realtime_prefix(NICE),
            sys.executable,
            *("-m", "vt_offboard.cli", "fly", "--connect", px4.connect, "--arm"),
            *("--duration", "60", "--rate-hz", "50", "--stale-s", f"{0.2 * SPEED:g}"),
            *("--log", str(log_dir)),
        ]
        err_path = workdir / "fly.err"
        err = err_path.open("wb")
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err)
        modes: list[tuple[int, int]] = []
        try:
            deadline = time.monotonic() + 120.0
            while _flown_s(log_dir) < 9.0:  # past the 5 s transfer, on the route
                if proc.poll() is not None:
                    said = err_path.read_text()[-3000:]
                    if any(f in said for f in MACHINE_FAULTS):
                        raise MachineFault(said)
                    raise AssertionError(f"the flight ended before the kill: {said}")
                assert time.monotonic() < deadline, "the flight did not get going"
                time.sleep(0.2)
            os.kill(proc.pid, signal.SIGKILL)
            assert proc.wait(timeout=30) == -signal.SIGKILL
            # PX4 keeps sending to the (now free) port the bridge listened on: its HEARTBEATs
            # say what it does without us
            port = int(px4.connect.rsplit(":", 1)[1])
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            sock.bind(("127.0.0.1", port))
            rx = mavlink.MAVLink(None)
            t_kill = time.monotonic()
            try:
                while time.monotonic() < t_kill + 20.0:
                    r, _, _ = select.select([sock], [], [], 0.5)
                    if not r:
                        continue
                    got = rx.parse_buffer(sock.recv(65535)) or []
                    modes += [
                        (m.custom_mode, m.base_mode)
                        for m in got
                        if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1
                    ]
                    if modes and (modes[-1][0] >> 16) & 0xFF != PX4_MAIN_OFFBOARD:
                        break
            finally:
                sock.close()
        finally:
            err.close()
            if proc.poll() is None:
                proc.kill()
                proc.wait(timeout=30)
        px4.stop()
        return modes, px4.ulogs()


def test_kill_9_mid_flight_px4_fails_safe_and_the_log_replays(tmp_path: Path) -> None:
    # one flight, never flown again: a flight that ends before the kill fails the test
    wd = tmp_path / "flight"
    wd.mkdir()
    log_dir = wd / "log"
    try:
        modes, ulogs = _fly_and_kill(wd, log_dir)
    except MachineFault as exc:
        pytest.fail(f"the flight ended before the kill: {exc} (logs in {wd})")
    assert modes, "no HEARTBEAT from PX4 after the kill"
    main_mode = (modes[-1][0] >> 16) & 0xFF
    assert main_mode != PX4_MAIN_OFFBOARD, "PX4 stayed in OFFBOARD without setpoints"
    assert modes[-1][1] & mavlink.MAV_MODE_FLAG_SAFETY_ARMED, "it failed safe in the air"
    # PX4's own record: OFFBOARD, then the failsafe's mode, once
    status = ULog(str(ulogs[-1]), ["vehicle_status"]).get_dataset("vehicle_status").data
    nav = np.asarray(status["nav_state"])
    was = np.flatnonzero(nav == NAV_OFFBOARD)
    assert len(was) > 0, "the ULog never saw OFFBOARD"
    after = nav[was[-1] + 1 :]
    assert len(after) > 0 and after[0] != NAV_OFFBOARD
    # the flight log up to the kill
    lg = read_flight_log(log_dir)
    assert lg.meta["complete"] is False and len(lg) > 200
    out = tmp_path / "replay"
    assert main(["replay", str(log_dir), "--out", str(out), "--no-plots"]) == 0
    assert json.loads((out / "metrics.json").read_text())["samples"] == len(lg)
    print(
        f"kill -9 at {_flown_s(log_dir):.1f} s of logged flight; PX4 failsafe: nav_state "
        f"{int(after[0])}, custom_mode {modes[-1][0]:#x}; log rows {len(lg)}"
    )
