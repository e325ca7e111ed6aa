"""What a user of ``fly`` sees and keeps (issue 21, items 1, 2 and 5), against the mock: every
flight logged by default and plotted, ``--no-log`` said out loud, a live status line, and a
dry run that sends nothing that changes the vehicle (proved from the tlog, read by pymavlink,
and from the mock's own state)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.mock import SitlMock
from tests.e2e.conftest import mock_config
from tests.e2e.tlog_frames import OUR_SYSTEM
from tests.peers.tlog import read_tlog
from vt_offboard.cli import main
from vt_offboard.config import default_log_dir
from vt_offboard.status import Status, format_status

pytestmark = pytest.mark.e2e

#: what a dry run may send: our HEARTBEAT, stream requests, parameter reads
HARMLESS_COMMANDS = {mavlink.MAV_CMD_SET_MESSAGE_INTERVAL}


def _connect(mock: SitlMock) -> str:
    host, port = mock.address
    return f"udpout:{host}:{port}"


def test_a_dry_run_checks_everything_and_changes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with SitlMock(mock_config(4.0)) as mock:
        with mock.lock:
            boot_mode = mock.autopilot.mode.name
        rc = main(["fly", "--connect", _connect(mock), "--arm", "--dry-run", "--lockstep",
                   "--log", str(tmp_path)])  # fmt: skip
        with mock.lock:
            ap = mock.autopilot
            armed, mode = ap.armed, ap.mode.name
            setpoints = mock.endpoint.received["SET_ATTITUDE_TARGET"]
    out = capsys.readouterr().out
    assert rc == 0
    assert not armed and mode == boot_mode and setpoints == 0
    assert "dry run: every check passed" in out
    assert "cone α⋆" in out and "fly would arm it" in out
    frames = [f for f in read_tlog(tmp_path / "flight.tlog") if f.src_system == OUR_SYSTEM]
    kinds = {f.type for f in frames}
    assert kinds <= {"HEARTBEAT", "COMMAND_LONG", "PARAM_REQUEST_READ"}, kinds
    commands = {f.msg.command for f in frames if f.type == "COMMAND_LONG"}
    assert commands <= HARMLESS_COMMANDS, commands
    assert commands  # it did ask for the streams: the checks ran on live telemetry


def test_fly_logs_by_default_and_plots(
    tmp_path: Path, monkeypatch: Any, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    with SitlMock(mock_config(4.0)) as mock:
        rc = main(["fly", "--connect", _connect(mock), "--arm", "--lockstep", "--duration", "2"])
    out = capsys.readouterr().out
    assert rc == 0
    logs = list((tmp_path / "logs").glob("*/*/flight.npz"))
    assert len(logs) == 1, logs
    day, clock = logs[0].parent.parent.name, logs[0].parent.name
    assert len(day) == 10 and day[4] == "-" and len(clock) == 8 and clock[2] == "-"
    # a picture, not a stub: a floor for "drew something", not a measure of the figure
    assert (logs[0].parent / "fig2.png").stat().st_size > 10_000
    assert str(logs[0]) in out or str(logs[0].relative_to(tmp_path)) in out


def test_no_log_writes_nothing_and_says_so(
    tmp_path: Path, monkeypatch: Any, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    with SitlMock(mock_config(4.0)) as mock:
        args = ["fly", "--connect", _connect(mock), "--arm", "--lockstep", "--duration", "2"]
        rc = main([*args, "--no-log"])
    err = capsys.readouterr().err
    assert rc == 0
    assert not (tmp_path / "logs").exists()
    assert "writes no log" in err


def test_the_status_line_shows_the_flight(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    """Not a terminal (pytest captures): a line every 5 s, each naming the phase and mode."""
    with SitlMock(mock_config(1.0, lockstep=False)) as mock:
        rc = main(["fly", "--connect", _connect(mock), "--arm", "--duration", "8",
                   "--log", str(tmp_path)])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 0
    lines = [ln for ln in err.splitlines() if ln.startswith("[")]
    # a snapshot every wall second, a line for every 5th (cli.fly._StatusLine) from the first;
    # the 5 s transfer and the 8 s route at 1x take at least 13 s of wall time (the mock never
    # runs faster than asked; it slows under load): snapshots 1, 6 and 11 at least, 3 lines
    assert len(lines) >= 3, err[-2000:]
    assert any(ln.startswith("[flying] OFFBOARD armed") and "route" in ln for ln in lines), lines


def test_the_status_line_by_hand() -> None:
    s = Status("flying", "OFFBOARD", True, 12.34, 20.0, 0.041, 0.05, 100.0, 2, 1.25, 76.0)
    assert format_status(s) == (
        "[flying] OFFBOARD armed | route 12.3/20 s | err 4.1 cm rms 5.0 cm | 100 Hz, 2 fallback"
        " | link lost 1.2 % | battery 76 %"
    )
    w = Status("waiting for a position estimate", "", False, math.nan, 20.0, math.nan,
               math.nan, 0.0, 0, 0.0, waiting_s=3.2)  # fmt: skip
    assert format_status(w) == (
        "[waiting for a position estimate] 3 s no heartbeat yet disarmed | link lost 0.0 %"
    )


def test_the_default_log_directory_is_dated() -> None:
    import datetime

    d = default_log_dir(datetime.datetime(2026, 12, 24, 7, 42, 10))
    assert d == Path("logs/2026-12-24/07-42-10")
