"""Issue 13, item 6: every bad input a new user tried gives one clear line and its documented exit
code (README "Exit codes": 2 configuration, 4 link), no traceback and no hang. One case per line;
the CLI runs in-process (``main`` returns the code), or in a subprocess with a timeout where a
regression would hang."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from vt_offboard import plots
from vt_offboard.cli import main
from vt_offboard.flightlog import write_flight_log
from vt_offboard.replay.report import html_report

SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "logs"
ROOT = Path(__file__).resolve().parents[2]


def _heartbeat_only_tlog(path: Path) -> Path:
    """A .tlog of 20 autopilot HEARTBEATs (8-byte big-endian UNIX µs before each frame)."""
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    t_us = 1_700_000_000_000_000
    with path.open("wb") as fh:
        for k in range(20):
            hb = mav.heartbeat_encode(2, mavlink.MAV_AUTOPILOT_PX4, 129, 6 << 16, 4)
            fh.write((t_us + k * 1_000_000).to_bytes(8, "big") + hb.pack(mav))
    return path


def _own_npz(path: Path) -> Path:
    """A flight log of 2000 rows (random values: they compress as little as a real flight)."""
    rng = np.random.default_rng(0)
    cols = {c: rng.normal(size=2000) for c in ("t_s", "p_x", "p_y", "p_z", "T", "V")}
    return write_flight_log(path, cols, {"source": "test"})


def _cut(src: Path, dst: Path, size: int | None = None, fraction: float | None = None) -> Path:
    data = src.read_bytes()
    n = size if size is not None else int(len(data) * (fraction or 0.0))
    dst.write_bytes(data[:n])
    return dst


def _make(tmp: Path, what: str) -> str:
    """The input file a case names, built in ``tmp``."""
    if what == "random-bytes":
        (tmp / "route.txt").write_bytes(os.urandom(300) + b"\xff")
        return str(tmp / "route.txt")
    if what == "npz-1k":
        return str(_cut(_own_npz(tmp / "flight.npz"), tmp / "cut.npz", size=1024))
    if what == "npz-half":
        return str(_cut(_own_npz(tmp / "flight.npz"), tmp / "cut.npz", fraction=0.5))
    if what == "heartbeat-tlog":
        return str(_heartbeat_only_tlog(tmp / "hb.tlog"))
    if what.startswith("shared-1k:"):
        src = SHARED / what.split(":", 1)[1]
        if not src.exists():
            pytest.skip(f"shared log {src} not present")
        return str(_cut(src, tmp / ("cut-" + src.name), size=1024))
    if what == "missing":
        return str(tmp / "no-such-route.txt")
    raise AssertionError(what)


SIM = ["simulate", "--no-plots", "--out", "{tmp}/sim"]
REPLAY = ["replay", "--no-plots", "--out", "{tmp}/rep"]

# (case id, argv with {tmp} and {file:KIND} placeholders, exit code, the line's words)
CASES = [
    ("simulate-duration-inf", [*SIM, "--duration", "inf"], 2, "--duration must be in (0, 3600]"),
    ("simulate-duration-1e9", [*SIM, "--duration", "1e9"], 2, "--duration must be in (0, 3600]"),
    (
        "simulate-radius-100-period-1",
        [*SIM, "--trajectory", "circle", "--radius", "100", "--period", "1"],
        2,
        "breaks assumption (2): it accelerates at up to 3.95e+03 m/s²",
    ),
    (
        "simulate-waypoints-random-bytes",
        [*SIM, "--trajectory", "waypoints", "{file:random-bytes}"],
        2,
        "route.txt: not a text file",
    ),
    (
        "simulate-waypoints-missing-file",
        [*SIM, "--trajectory", "waypoints", "{file:missing}"],
        2,
        "no-such-route.txt: cannot read it (No such file or directory)",
    ),
    (
        "fly-udpin-port-99999",
        ["fly", "--connect", "udpin:0.0.0.0:99999"],
        2,
        "port 99999 out of range (0..65535)",
    ),
    (
        "fly-udpout-port-99999",
        ["fly", "--connect", "udpout:127.0.0.1:99999"],
        2,
        "port 99999 out of range (1..65535)",
    ),
    (
        "fly-tcp-port-99999",
        ["fly", "--connect", "tcp:127.0.0.1:99999"],
        2,
        "port 99999 out of range (1..65535)",
    ),
    ("demo-speedup-0", ["demo", "--speedup", "0"], 2, "--speedup must be in (0, 100], got 0"),
    ("replay-npz-cut-at-1k", [*REPLAY, "{file:npz-1k}"], 2, "cut.npz: truncated or corrupt"),
    ("replay-npz-cut-at-half", [*REPLAY, "{file:npz-half}"], 2, "cut.npz: truncated or corrupt"),
    (
        "replay-heartbeat-only-tlog",
        [*REPLAY, "{file:heartbeat-tlog}"],
        2,
        "hb.tlog: no attitude and no position samples in this tlog log",
    ),
    (
        "replay-tlog-cut-at-1k",
        [*REPLAY, "{file:shared-1k:uavlogviewer__vtol.tlog}"],
        2,
        "attitude and position samples do not overlap",
    ),
    (
        "replay-ulog-cut-at-1k",
        [*REPLAY, "{file:shared-1k:pyulog__sample_px4_events.ulg}"],
        2,
        "no attitude and no position samples in this ulog log",
    ),
    (
        "replay-bin-cut-at-1k",
        [*REPLAY, "{file:shared-1k:pymavlink__test.BIN}"],
        2,
        "no attitude and no position samples in this bin log",
    ),
    (
        "replay-rate-hz-0",
        [*REPLAY, "{file:heartbeat-tlog}", "--rate-hz", "0"],
        2,
        "--rate-hz must be in (0, 1000] Hz, got 0",
    ),
    (
        "replay-rate-hz-nan",
        [*REPLAY, "{file:heartbeat-tlog}", "--rate-hz", "nan"],
        2,
        "--rate-hz must be in (0, 1000] Hz, got nan",
    ),
    (
        "fly-serial-without-pyserial",
        ["fly", "--connect", "/dev/ttyACM9,921600"],
        2,
        "needs pyserial: pip install 'vt-offboard[serial]'",
    ),
]


def _argv(argv: list[str], tmp: Path) -> list[str]:
    return [
        _make(tmp, a[len("{file:") : -1])
        if a.startswith("{file:")
        else a.replace("{tmp}", str(tmp))
        for a in argv
    ]


@pytest.mark.parametrize(
    ("argv", "code", "words"), [c[1:] for c in CASES], ids=[c[0] for c in CASES]
)
def test_bad_input_gives_one_clear_line_and_its_exit_code(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    argv: list[str],
    code: int,
    words: str,
) -> None:
    monkeypatch.setitem(sys.modules, "serial", None)  # pyserial absent: `import serial` fails
    rc = main(_argv(argv, tmp_path))
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("vt-offboard:")]
    assert rc == code, err
    assert "Traceback" not in err
    assert len(lines) == 1, err
    assert words in lines[0], lines[0]


# -- the ones that used to hang: a subprocess with a timeout -------------------------------------
HANGS = [
    (
        "replay-rate-hz-1e6",
        ["vt_offboard.cli", *REPLAY, "{file:heartbeat-tlog}", "--rate-hz", "1e6"],
        2,
        "--rate-hz must be in (0, 1000] Hz, got 1e+06",
    ),
    (
        "fly-duration-inf",
        ["vt_offboard.cli", "fly", "--duration", "inf"],
        2,
        "--duration must be in (0, 86400] s, got inf",
    ),
    (
        "sitl-mock-duration-minus-1",
        ["sitl_mock.cli", "--bind", "127.0.0.1:0", "--no-target", "--duration", "-1"],
        2,
        "sitl-mock: --duration must be in [0, 10000000] s, got -1",
    ),
    (
        "sitl-mock-bind-port-99999",
        ["sitl_mock.cli", "--bind", "127.0.0.1:99999"],
        2,
        "port 99999 out of range (0..65535)",
    ),
]


@pytest.mark.parametrize(
    ("argv", "code", "words"), [c[1:] for c in HANGS], ids=[c[0] for c in HANGS]
)
def test_bad_input_that_hung_now_exits_at_once(
    tmp_path: Path, argv: list[str], code: int, words: str
) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", *_argv(argv, tmp_path)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert proc.returncode == code, proc.stderr
    assert "Traceback" not in proc.stderr
    assert words in proc.stderr


# -- plots and report ------------------------------------------------------------------------------
def test_the_log_scale_spans_a_readable_range() -> None:
    """A V_x that decays to a denormal 1e-315 with one fallback spike of 1e13: the axis spans
    at most 8 decades below the flight's own largest values, not 328."""
    V = np.concatenate([np.geomspace(50.0, 1e-315, 999), [1e13]])
    lo, hi = plots.log_range(V)
    assert hi == pytest.approx(50.0 * 100 * 1.5, rel=0.5)  # the spike is clipped
    assert np.log10(hi / lo) <= plots.LOG_DECADES + 2 * np.log10(1.5) + 1e-9
    lo2, hi2 = plots.log_range(np.geomspace(1.0, 1e-3, 100))
    assert (lo2, hi2) == pytest.approx((1e-3 / 1.5, 1.5)), "a modest range is kept whole"


def test_the_report_shows_the_metrics_as_a_table(tmp_path: Path) -> None:
    m = {
        "format": "own",
        "file": "flight.npz",
        "samples": 3,
        "tracking_rms_m": {"x": 0.012345678, "y": 0.5, "z": 1e-9},
        "thrust_cl_range_m_s2": [9.5, 10.25],
        "telemetry": {"attitude": {"samples": 3, "rate_hz": 100.0}, "rates": None},
        "phases": [{"mode": "OFFBOARD", "t0_s": 1.0}],
        "notes": ["a <note>"],
    }
    page = html_report(m, [], tmp_path).read_text()
    assert "<tr><th>samples</th><td>3</td></tr>" in page
    assert "<tr><th>x</th><td>0.01235</td></tr>" in page
    assert "<td>9.5, 10.25</td>" in page
    assert "<td>attitude</td><td>3</td><td>100</td>" in page
    assert "<td>OFFBOARD</td><td>1</td>" in page
    assert "{" not in page.split("</style>", 1)[1], "no raw JSON left"
    assert "a &lt;note&gt;" in page
