"""The flight log and the link against the mock (issue 13, items 2 and 5): the log never blocks the
loop, never overwrites a previous flight, is checked before anything moves, survives kill -9;
one bridge per UDP port. The mock's own counters and state are the truth."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from tests.e2e.tlog_frames import OUR_SYSTEM
from tests.peers.tlog import read_tlog
from vt_offboard import flightlog
from vt_offboard.bridge import Bridge, FlyConfig
from vt_offboard.cli import main
from vt_offboard.config import build_controller
from vt_offboard.flight import FlightConfig
from vt_offboard.flightlog import read_flight_log
from vt_offboard.mavlink.link import Link, UdpIn
from vt_offboard.settings.flight import FlightSettings
from vt_offboard.trajectory import Setpoint, paper_trajectory

from .conftest import SitlMock, fly, mock_config, replace

pytestmark = pytest.mark.e2e
SPEED = 4.0
ROOT = Path(__file__).resolve().parents[2]
#: the loop's rate (rate_hz's default, 100 Hz): in lockstep one cycle, one log row, per
#: attitude sample, asked at this rate
RATE_HZ = FlightSettings().rate_hz


def _wait_for(what: str, cond: Callable[[], bool], timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.01)


def _free_udp_port() -> int:
    u = UdpIn("127.0.0.1", 0)
    port = int(u.sock.getsockname()[1])
    u.close()
    return port


# -- item 5: one bridge per link ------------------------------------------------------------------
def test_a_second_fly_on_a_bound_port_fails_at_once_and_the_first_flies_on(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The first bridge listens (udpin) on the port the mock sends to and is airborne; a second
    ``fly`` on the same port exits 4 at once (< 2 s: no timeout waited for), naming the port,
    and creates nothing; the first flight completes."""
    udp = UdpIn("127.0.0.1", 0)
    port = int(udp.sock.getsockname()[1])
    link = Link(udp)
    result: dict[str, object] = {}
    with SitlMock(replace(mock_config(SPEED), target=("127.0.0.1", port))) as mock:
        cfg = FlyConfig(
            connect="unused", arm=True, log_dir=tmp_path / "first", duration_s=2.0, lockstep=True
        )
        bridge = Bridge(cfg, build_controller(g=9.80665), Setpoint((0.0, 0.0, 1.0)), link=link)

        def first() -> None:
            try:
                result["report"] = bridge.run()
            except Exception as exc:  # surfaced by the assertion below
                result["error"] = exc

        th = threading.Thread(target=first)
        th.start()
        try:
            _wait_for("the first bridge to arm the vehicle", lambda: mock.autopilot.armed)
            t0 = time.monotonic()
            rc = main(
                [
                    "fly",
                    "--connect",
                    f"udpin:127.0.0.1:{port}",
                    "--arm",
                    "--log",
                    str(tmp_path / "second"),
                ]
            )
            elapsed = time.monotonic() - t0
        finally:
            th.join(timeout=120.0)
        link.close()
    assert not th.is_alive()
    err = capsys.readouterr().err
    assert rc == 4
    # "at once": the only wait on this path would be for the first HEARTBEAT (10 s,
    # --heartbeat-wait-s's default); a refused bind takes milliseconds. A wall-clock bound (the
    # claim is about wall time), 5× below the wait it rules out
    assert elapsed < 2.0, f"took {elapsed:.2f} s"
    assert f"port {port} already in use by another process (another vt-offboard?)" in err
    assert "Traceback" not in err
    assert not (tmp_path / "second").exists(), "the second fly created no log directory"
    assert "error" not in result, result.get("error")
    rep = result["report"]
    assert getattr(rep, "outcome", None) == "completed"


def test_two_listeners_cannot_share_a_udp_port() -> None:
    """The kernel's answer, without the bridge: a second UdpIn on a bound port is refused (with
    SO_REUSEADDR, as before, Linux let both bind), also on the wildcard address."""
    first = UdpIn("127.0.0.1", 0)
    port = int(first.sock.getsockname()[1])
    try:
        for host in ("127.0.0.1", "0.0.0.0"):
            with pytest.raises(OSError, match=f"port {port} already in use"):
                UdpIn(host, port)
    finally:
        first.close()
    UdpIn("127.0.0.1", port).close()  # free again once the first is closed


# -- item 2: log directories ----------------------------------------------------------------------
def test_a_flight_never_overwrites_a_previous_one(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    old = tmp_path / "log"
    old.mkdir()
    (old / "flight.npz").write_bytes(b"previous flight's log")
    (old / "flight.tlog").write_bytes(b"previous flight's tlog")
    with SitlMock(mock_config(SPEED)) as mock:
        host, port = mock.address
        rc = main(
            [
                "fly",
                "--connect",
                f"udpout:{host}:{port}",
                "--arm",
                "--lockstep",
                "--trajectory",
                "hover",
                "--duration",
                "1",
                "--log",
                str(old),
            ]
        )
    out = capsys.readouterr().out
    assert rc == 0
    assert (old / "flight.npz").read_bytes() == b"previous flight's log"
    assert (old / "flight.tlog").read_bytes() == b"previous flight's tlog"
    new = tmp_path / "log-2"
    assert f"log: {new / 'flight.npz'}" in out
    lg = read_flight_log(new / "flight.npz")
    # the law's rows: the take-off transfer and the 1 s hover, one per 100 Hz sample in
    # lockstep, 600 (measured; was > 100)
    law_rows = int(np.isfinite(lg.columns["T"]).sum())
    assert law_rows == round((FlightConfig().takeoff_s + 1.0) * RATE_HZ)
    assert lg.meta["log_notes"] == []
    # the new flight's tlog, read by pymavlink: every setpoint of those cycles went out and is
    # in it (was: more than 10 kB, a size without a derivation; 385 kB measured)
    frames = read_tlog(new / "flight.tlog")
    ours = [f for f in frames if f.src_system == OUR_SYSTEM and f.type == "SET_ATTITUDE_TARGET"]
    assert len(ours) >= law_rows
    assert not (new / "flight.chunks").exists()


def test_a_failed_start_keeps_the_previous_flights_tlog(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """No autopilot answers (exit 4): the previous flight.tlog is untouched (it was truncated
    to 0 bytes), and the attempt's own tlog goes to the next folder."""
    old = tmp_path / "keep"
    old.mkdir()
    (old / "flight.tlog").write_bytes(b"x" * 5000)
    port = _free_udp_port()
    rc = main(
        [
            "fly",
            "--connect",
            f"udpout:127.0.0.1:{port}",
            "--heartbeat-wait-s",
            "0.3",
            "--log",
            str(old),
        ]
    )
    assert rc == 4
    assert "HEARTBEAT" in capsys.readouterr().err
    assert (old / "flight.tlog").read_bytes() == b"x" * 5000
    assert sorted(p.name for p in old.iterdir()) == ["flight.tlog"]
    attempt = tmp_path / "keep-2"
    assert sorted(p.name for p in attempt.iterdir()) == ["flight.tlog"], "no empty chunks dir"


class _ModuleWith:
    """A module with some functions replaced, for one module's view only (monkeypatching the
    real ``os`` or ``shutil`` would reach the mock and pytest too)."""

    def __init__(self, module: object, **overrides: object) -> None:
        self._module, self._overrides = module, overrides

    def __getattr__(self, name: str) -> object:
        return self._overrides.get(name) or getattr(self._module, name)


@pytest.mark.parametrize(
    ("extra", "free_bytes", "message"),
    [
        (["--log", "{tmp}/a-file"], None, r"log directory .*a-file is a file, not a directory"),
        (["--log", "/proc/no-such/log"], None, r"log directory /proc/no-such/log: cannot create"),
        # 10 MB free; the default flight (20 s + 5 s take-off + 120 s set-up and landing) needs
        # 1.5 × 100 Hz × 145 s × 2572 B = 55.9 MB + 16.8 MB spare
        (["--log", "{tmp}/small"], 10_000_000, r"needs about 73 MB, only 10 MB free"),
    ],
)
def test_log_directory_problems_exit_2_before_anything_is_sent(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    extra: list[str],
    free_bytes: int | None,
    message: str,
) -> None:
    (tmp_path / "a-file").write_text("not a directory")
    if free_bytes is not None:
        usage = shutil.disk_usage(tmp_path)._replace(free=free_bytes)
        monkeypatch.setattr(
            flightlog.logdir, "shutil", _ModuleWith(shutil, disk_usage=lambda _: usage)
        )
    with SitlMock(mock_config(SPEED)) as mock:
        host, port = mock.address
        argv = ["fly", "--connect", f"udpout:{host}:{port}", "--arm", "--lockstep"]
        rc = main(argv + [a.replace("{tmp}", str(tmp_path)) for a in extra])
        # anything sent would have arrived by now: the mock reads its socket between physics
        # steps (2.5 ms of its time, < 1 ms of wall at 4×). A wall wait for a negative: on a
        # stalled machine it could miss a datagram (a false pass), never fail an honest run
        time.sleep(0.2)
        received = sum(mock.endpoint.received.values())
        armed = mock.autopilot.armed
    err = capsys.readouterr().err
    assert rc == 2
    assert "configuration error: log directory" in err
    assert "link" not in err
    assert re.search(message, err), err
    assert received == 0, "nothing reached the autopilot"
    assert not armed


# -- item 2: the log never blocks the loop -------------------------------------------------------
def test_a_slow_disk_does_not_stall_the_loop(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Every rename of the log (chunks, metadata; the old checkpoint's too) takes 2 s, as on a
    stalling SD card. The loop never waits for it: consecutive setpoints in the log are less
    than 1 s apart in wall time (the old checkpoint in the loop made a gap of ≥ 2 s every 5 s;
    two loaded cores alone make gaps of up to 0.3 s), and every row reaches the log."""
    real_replace = os.replace

    renames: list[tuple[float, float]] = []  # (start, end), the monotonic clock

    def slow_replace(a: object, b: object) -> None:
        start = time.monotonic()
        time.sleep(2.0)
        real_replace(a, b)  # type: ignore[arg-type]
        renames.append((start, time.monotonic()))

    monkeypatch.setattr(flightlog.writer, "os", _ModuleWith(os, replace=slow_replace))
    with SitlMock(mock_config(SPEED)) as mock:
        # in lockstep the flight takes as little wall time as the machine allows (once seen:
        # no 2 s rename both began and ended while the loop ran): the mock takes 3 ms of wall
        # on each setpoint, so the 3500 of the transfer and route last ≥ 10.5 s of wall on any
        # machine, several renames
        handlers = mock.endpoint._handlers
        real_setpoint = handlers["SET_ATTITUDE_TARGET"]

        def slow_setpoint(msg: object) -> None:
            time.sleep(0.003)
            real_setpoint(msg)

        handlers["SET_ATTITUDE_TARGET"] = slow_setpoint
        _, rep = fly(mock, tmp_path, duration_s=30.0)
    assert rep.outcome == "completed"
    lg = read_flight_log(tmp_path / "flight.npz")
    wall = lg.columns["wall_s"]  # the loop's rows, on the same monotonic clock
    # for the test to bite, the loop ran through at least one whole slow rename (was: the
    # whole run's wall time > 6 s, which the renames after the loop alone could make)
    assert any(wall[0] <= a and b <= wall[-1] for a, b in renames), "no rename while flying"
    gaps = np.diff(wall)
    # a loop that waited for a rename would show a gap of its 2 s; two loaded cores alone make
    # gaps of up to 0.3 s (measured). A wall-clock bound (the claim is about wall time), halfway
    assert gaps.max() < 1.0, f"the loop stalled {gaps.max():.3f} s"
    assert len(lg) == rep.cycles
    assert lg.meta["log_writer"]["dropped_rows"] == 0


_KILL_FLY = """
import sys
from vt_offboard.cli import main
sys.exit(main(sys.argv[1:]))
"""


def test_kill_9_mid_flight_leaves_a_log_that_replays(tmp_path: Path) -> None:
    """``fly`` in its own process, killed with SIGKILL in the air once three chunks are on disk:
    the log directory reads back (rows in time order, a note that it was not closed) and
    ``replay`` takes the directory."""
    log_dir = tmp_path / "log"
    with SitlMock(mock_config(SPEED)) as mock:
        host, port = mock.address
        proc = subprocess.Popen(
            [
                sys.executable,
                "-c",
                _KILL_FLY,
                "fly",
                "--connect",
                f"udpout:{host}:{port}",
                "--arm",
                "--lockstep",
                "--duration",
                "60",
                "--log",
                str(log_dir),
            ],
            cwd=ROOT,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        try:
            chunks = log_dir / "flight.chunks"
            _wait_for(
                "three chunks",
                lambda: len(list(chunks.glob("chunk-*.npy"))) >= 3 or proc.poll() is not None,
                timeout_s=120.0,
            )
            assert proc.poll() is None, "fly ended before it was killed"
            proc.send_signal(signal.SIGKILL)
            assert proc.wait(timeout=10) == -signal.SIGKILL
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait(timeout=10)
    assert not (log_dir / "flight.npz").exists()
    lg = read_flight_log(log_dir)
    # every row of the chunk files, counted with numpy, not the log's reader (was ≥ 200: how
    # many rows three chunks hold depends on the machine's speed, a chunk being a wall second
    # or 1000 rows; 3000 measured)
    files = sorted((log_dir / "flight.chunks").glob("chunk-*.npy"))
    assert len(files) >= 3
    assert len(lg) == sum(np.load(f).shape[0] for f in files)
    # whole: one row per 100 Hz sample in lockstep, 10 ms apart to float64 rounding
    np.testing.assert_allclose(np.diff(lg.columns["t_s"]), 1.0 / RATE_HZ, rtol=0, atol=1e-9)
    # killed on the way (the transfer or the route) on the ideal mock: every row is the law's
    # (was: more than 100 of them)
    assert np.isfinite(lg.columns["T"]).all()
    assert "did not close its log" in lg.meta["log_notes"][0]
    # JSON keeps a float64 exactly (its shortest repr): no tolerance
    assert lg.meta["controller"]["g"] == 9.80665
    out = tmp_path / "replay"
    assert main(["replay", str(log_dir), "--no-plots", "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["format"] == "own"
    assert m["samples"] == np.isfinite(lg.columns["T"]).sum()
    assert any("did not close its log" in n for n in m["notes"])


def test_every_row_of_a_flight_reaches_the_log(tmp_path: Path) -> None:
    """A normal flight: the log's rows are the bridge's cycles, none dropped, chunks gone."""
    with SitlMock(mock_config(SPEED)) as mock:
        _, rep = fly(mock, tmp_path, paper_trajectory(), duration_s=2.0)
    lg = read_flight_log(Path(rep.log_path))
    assert rep.log_path == str(tmp_path / "flight.npz")
    assert len(lg) == rep.cycles
    assert lg.meta["log_writer"]["rows"] == rep.cycles
    assert lg.meta["report"]["outcome"] == "completed"
    assert not (tmp_path / "flight.chunks").exists()
