"""Replay: real logs no one here wrote, our own logs reproduced to 1e-9, known-error metrics."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from vt_offboard.cli import main
from vt_offboard.control import paper_controller
from vt_offboard.errors import UnknownLogFormat
from vt_offboard.flightlog import write_flight_log
from vt_offboard.replay.readers import detect_format, read_log
from vt_offboard.replay.report import analyse
from vt_offboard.simulate import flight_log_columns, simulate
from vt_offboard.trajectory import paper_trajectory

SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "logs"
REAL_LOGS = [
    "pyulog__sample_px4_events.ulg",
    "pyulog__sample_log_small.ulg",
    "uavlogviewer__vtol.tlog",
    "pymavlink__test.BIN",
]


def _shared(name: str) -> Path:
    path = SHARED / name
    if not path.exists():
        pytest.skip(f"shared log {path} not present")
    return path


@pytest.mark.parametrize("name", REAL_LOGS)
def test_real_logs_produce_a_report(name: str, tmp_path: Path) -> None:
    src = _shared(name)
    renamed = tmp_path / "log.data"  # the format comes from the content, not the suffix
    shutil.copy(src, renamed)
    rc = main(["replay", str(renamed), "--out", str(tmp_path / "out")])
    assert rc == 0
    m = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert m["samples"] > 10
    assert np.isfinite(m["tracking_rms_norm_m"])
    assert (tmp_path / "out" / "report.html").stat().st_size > 20_000
    assert (tmp_path / "out" / "fig2.png").exists()


def test_formats_are_detected_from_content() -> None:
    assert detect_format(_shared("pyulog__sample_px4_events.ulg")) == "ulog"
    assert detect_format(_shared("uavlogviewer__vtol.tlog")) == "tlog"
    assert detect_format(_shared("pymavlink__test.BIN")) == "bin"


def test_unknown_format_is_a_clear_error(tmp_path: Path) -> None:
    junk = tmp_path / "flight.ulg"
    junk.write_bytes(b"this is not a flight log at all" * 10)
    with pytest.raises(UnknownLogFormat, match="not a known log format"):
        read_log(junk)
    assert main(["replay", str(junk), "--out", str(tmp_path / "o"), "--no-plots"]) == 2


def test_truncated_logs_give_what_can_be_read(tmp_path: Path) -> None:
    src = _shared("pyulog__sample_px4_events.ulg").read_bytes()
    cut = tmp_path / "cut.ulg"
    cut.write_bytes(src[: len(src) // 2])
    data = read_log(cut)
    assert data.attitude is not None and 50 < len(data.attitude) < 622
    tl = _shared("uavlogviewer__vtol.tlog").read_bytes()
    cut2 = tmp_path / "cut.tlog"
    cut2.write_bytes(tl[: len(tl) // 3] + b"\xfd\x09\x00garbage")
    d2 = read_log(cut2)
    assert d2.position is not None and len(d2.position) > 100


def test_missing_topics_are_reported() -> None:
    data = read_log(_shared("pyulog__sample_log_small.ulg"))
    assert any("trajectory_setpoint missing" in n for n in data.notes)
    bin_data = read_log(_shared("pymavlink__test.BIN"))
    assert bin_data.rates is None
    assert any("rates" in n for n in bin_data.notes)


def test_replay_of_a_simulated_run_reproduces_the_logged_law(tmp_path: Path) -> None:
    ctrl, traj = paper_controller(), paper_trajectory()
    run = simulate(ctrl, traj, 8.0)
    path = write_flight_log(tmp_path / "run.npz", flight_log_columns(run), {"source": "simulate"})
    _, rep, _ = analyse(path, ctrl)
    np.testing.assert_allclose(rep.law.thrust, run.T, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(rep.law.tau, run.tau, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(rep.law.V, run.V, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(rep.law.W, run.W, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(rep.law.xi, run.xi, rtol=1e-9, atol=1e-15)


def test_synthetic_log_with_a_known_error_gives_the_known_metrics(tmp_path: Path) -> None:
    """A hover held 0.1 m east and 0.05 m low of a constant setpoint, sampled at 50 Hz."""
    import struct

    from pymavlink.dialects.v20 import common as m

    mav = m.MAVLink(None, srcSystem=1, srcComponent=1)
    frames = []
    t0_unix = 1_700_000_000.0
    for k in range(500):
        t_ms = 1000 + 20 * k
        msgs = [mav.heartbeat_encode(2, 12, 129, 6 << 16, 4)] if k % 50 == 0 else []
        msgs += [
            mav.attitude_quaternion_encode(t_ms, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
            mav.local_position_ned_encode(
                t_ms, 0.0, 0.1, -0.95, 0.0, 0.0, 0.0
            ),  # N 0, E 0.1, 0.95 up
            mav.position_target_local_ned_encode(
                t_ms, 1, 0, 0.0, 0.0, -1.0, 0, 0, 0, 0, 0, 0, 0, 0
            ),
        ]
        stamp = struct.pack(">Q", int((t0_unix + t_ms / 1000) * 1e6))
        frames.extend(stamp + msg.pack(mav) for msg in msgs)
    path = tmp_path / "synthetic.tlog"
    path.write_bytes(b"".join(frames))
    _, rep, met = analyse(path, paper_controller(), rate_hz=50.0)
    assert met["tracking_rms_m"]["x"] == pytest.approx(0.1, abs=1e-6)  # ENU x = east
    assert met["tracking_rms_m"]["y"] == pytest.approx(0.0, abs=1e-9)
    assert met["tracking_rms_m"]["z"] == pytest.approx(0.05, abs=1e-6)
    assert met["max_tilt_deg"] == pytest.approx(0.0, abs=1e-9)
    assert met["telemetry"]["attitude"]["rate_hz"] == pytest.approx(50.0, rel=1e-3)
    assert met["telemetry"]["position"]["max_gap_s"] == pytest.approx(0.02, rel=1e-3)
    assert met["phases"][0]["mode"] == "OFFBOARD"
    assert np.all(rep.p[:, 2] == pytest.approx(-0.05, abs=1e-6))


def test_replay_with_other_gains_changes_the_law_but_not_the_state(tmp_path: Path) -> None:
    ctrl = paper_controller()
    run = simulate(ctrl, paper_trajectory(), 4.0)
    path = write_flight_log(tmp_path / "run.npz", flight_log_columns(run), {"source": "simulate"})
    assert main(["replay", str(path), "--out", str(tmp_path / "a"), "--no-plots"]) == 0
    assert (
        main(
            [
                "replay",
                str(path),
                "--out",
                str(tmp_path / "b"),
                "--no-plots",
                "--gains",
                "1,1,0.5,0.5",
            ]
        )
        == 0
    )
    a = json.loads((tmp_path / "a" / "metrics.json").read_text())
    b = json.loads((tmp_path / "b" / "metrics.json").read_text())
    assert a["tracking_rms_m"] == b["tracking_rms_m"]  # the flown state is the log's
    assert a["thrust_cl_range_m_s2"] != b["thrust_cl_range_m_s2"]  # the law is the given one
