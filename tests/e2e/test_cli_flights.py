"""The command line end to end: demo, fly with a TOML file and a waypoint file, the .tlog."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil

from sitl_mock.mock import SitlMock
from tests.e2e.conftest import mock_config
from vt_offboard.cli import main
from vt_offboard.flightlog import read_flight_log

pytestmark = pytest.mark.e2e


def test_demo_flies_and_plots(tmp_path: Path) -> None:
    # lockstep: this checks what the demo makes, whatever the machine's load (the free-running
    # demo under load is tests/load's)
    rc = main(["demo", "--lockstep", "--duration", "4", "--out", str(tmp_path)])
    assert rc == 0
    # 1000 bytes: more than an empty file or a bare header: a floor for "written", not a
    # measure of the content (the flight log's is read below)
    for name in ("flight.npz", "flight.tlog", "fig2.png", "lyapunov.png", "tracking.png"):
        assert (tmp_path / name).stat().st_size > 1000, name
    log = read_flight_log(tmp_path / "flight.npz")
    assert log.meta["report"]["outcome"] == "completed"
    assert log.meta["controller"]["gains_xy"] == [2.0, 2.5, 1.0, 1.0]  # the flight preset


def test_fly_from_a_toml_file_with_a_waypoint_route(tmp_path: Path) -> None:
    route = tmp_path / "route.txt"
    route.write_text("# x y z (m, z-up, from the start)\n0 0 1\n1.5 0 1.2\n1.5 1.0 1.0\n")
    cfg = tmp_path / "fly.toml"
    cfg.write_text(
        f'trajectory = ["waypoints", "{route}"]\nduration = 8.0\nrate_hz = 80\nspeed = 0.6\n'
        f'log = "{tmp_path / "log"}"\narm = true\nlockstep = true\n'
        # the ideal mock (no drag, no delay): the paper's gains, not the flight preset's drag
        'preset = "paper"\n'
    )
    with SitlMock(mock_config(3.0)) as mock:
        host, port = mock.address
        rc = main(["fly", "--config", str(cfg), "--connect", f"udpout:{host}:{port}"])
    assert rc == 0, "the flight did not complete (see the log above)"
    log = read_flight_log(tmp_path / "log" / "flight.npz")
    assert log.meta["trajectory"]["name"] == "waypoints"
    assert log.meta["rate_hz"] == 80
    law = log.columns["action"] == 0  # the law's rows (the hand-over's come after them)
    pos, ref = log.vec("pos")[law], log.vec("p_ref")[law]
    # the route is anchored at the start (x along the heading): its last waypoint is (1.5, 1, 1)
    # from the first reference (the start, on the ground); a rotation keeps the distance, so
    # only rounding is left (2e-12 m here: the float32 start from the wire, float64 after);
    # a waypoint file misread (a column or a row lost) is centimetres to metres off
    assert np.linalg.norm(ref[-1] - ref[0]) == pytest.approx(
        np.linalg.norm([1.5, 1.0, 1.0]), abs=1e-6
    )
    # lockstep, the ideal mock: 7.3 mm from the last waypoint at the law's last row (still
    # converging after the route's end); 2 cm is 2.7 times that
    final = np.linalg.norm(pos[-1] - ref[-1])
    assert final < 0.02, f"{final * 100:.1f} cm from the last waypoint"


def test_a_toml_file_with_an_unknown_key_is_a_configuration_error(tmp_path: Path) -> None:
    cfg = tmp_path / "bad.toml"
    cfg.write_text("durration = 3\n")
    assert main(["fly", "--config", str(cfg)]) == 2


def test_no_autopilot_is_a_link_error_exit_4() -> None:
    rc = subprocess.run(
        [
            sys.executable,
            "-m",
            "vt_offboard.cli",
            "fly",
            "--connect",
            "udpin:127.0.0.1:0",
            "--arm",
            "--heartbeat-wait-s",
            "1",
        ],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert rc.returncode == 4
    assert "HEARTBEAT" in rc.stderr


def test_the_tlog_opens_in_pymavlink(tmp_path: Path) -> None:
    main(["demo", "--speedup", "4", "--duration", "2", "--out", str(tmp_path)])
    mlog = mavutil.mavlink_connection(str(tmp_path / "flight.tlog"))
    kinds: dict[str, int] = {}
    while (m := mlog.recv_match()) is not None:
        kinds[m.get_type()] = kinds.get(m.get_type(), 0) + 1
    mlog.close()
    # a 2 s route after the 5 s transfer at 100 Hz: ~700 of each (free-running, so not an
    # exact count); 100 says the stream was recorded both ways. HEARTBEATs: the autopilot's at
    # 1 Hz and ours over the ~7 s of the flight, more than 2
    assert kinds.get("SET_ATTITUDE_TARGET", 0) > 100
    assert kinds.get("ATTITUDE_QUATERNION", 0) > 100
    assert kinds.get("HEARTBEAT", 0) > 2
