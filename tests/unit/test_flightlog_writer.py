"""The flight log's writer: off the loop, bounded, crash-truncated at chunk boundaries, and the
log directory rules (never overwrite a flight; writable and with room before anything moves)."""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from vt_offboard import flightlog
from vt_offboard.errors import ConfigError, UnknownLogFormat
from vt_offboard.flightlog import (
    COLUMNS,
    FlightLogWriter,
    LogDirError,
    prepare_log_dir,
    read_flight_log,
)


def _row(i: int) -> dict[str, object]:
    """Row ``i``: values a reader can check without the writer (t = i / 100, p = (i, −i, 2i))."""
    return {"t_s": i / 100.0, "p": (float(i), -float(i), 2.0 * i), "action": float(i % 3)}


def test_rows_round_trip_through_chunks_and_the_export(tmp_path: Path) -> None:
    w = FlightLogWriter(tmp_path / "flight.npz", {"source": "test"}, chunk_rows=7, poll_s=0.01)
    assert w.alive
    for i in range(50):
        w.append(_row(i))
    path = w.close()
    assert not w.alive, "close() joins the writer thread"
    assert path == tmp_path / "flight.npz"
    assert not (tmp_path / "flight.chunks").exists(), "chunks are removed after the export"
    lg = read_flight_log(path)
    np.testing.assert_array_equal(lg.columns["t_s"], np.arange(50) / 100.0)
    np.testing.assert_array_equal(
        lg.vec("p"), np.column_stack([np.arange(50.0), -np.arange(50.0), 2 * np.arange(50.0)])
    )
    np.testing.assert_array_equal(lg.columns["action"], np.arange(50) % 3)
    assert np.isnan(lg.columns["T"]).all(), "missing columns are NaN"
    assert set(lg.columns) == set(COLUMNS)
    assert lg.meta["source"] == "test"
    w_meta = lg.meta["log_writer"]
    assert (w_meta["rows"], w_meta["dropped_rows"], w_meta["lost_rows"]) == (50, 0, 0)
    assert w_meta["chunks"] >= 8  # 50 rows in chunks of at most 7
    assert lg.meta["log_notes"] == []
    assert w.close() == path, "close() is idempotent"


def test_a_full_queue_drops_and_counts_rows_and_never_blocks(tmp_path: Path) -> None:
    """The writer sleeps (poll 60 s) while 20 rows arrive at a queue of 5: 15 are dropped at
    once, appends stay fast, the log says so, and close() still takes the 5 it holds."""
    w = FlightLogWriter(tmp_path / "flight.npz", {}, queue_rows=5, poll_s=60.0)
    worst = 0.0
    for i in range(20):
        t0 = time.perf_counter()
        w.append(_row(i))
        worst = max(worst, time.perf_counter() - t0)
    assert w.dropped_rows == 15
    assert worst < 0.05, f"an append took {worst * 1e3:.1f} ms"
    t0 = time.perf_counter()
    w.close()
    assert time.perf_counter() - t0 < 10.0, "close wakes the writer instead of waiting its poll"
    lg = read_flight_log(tmp_path / "flight.npz")
    np.testing.assert_array_equal(lg.columns["t_s"], np.arange(5) / 100.0)
    assert lg.meta["log_writer"]["dropped_rows"] == 15
    assert any("15 rows dropped" in n for n in lg.meta["log_notes"])


def test_write_errors_are_counted_never_raised_to_the_loop(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def full_disk(fd: int) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    class OsWithAFullDisk:  # for flightlog's eyes only: the real os module stays as it is
        def __getattr__(self, name: str) -> object:
            return full_disk if name == "fsync" else getattr(os, name)

    w = FlightLogWriter(tmp_path / "flight.npz", {}, chunk_rows=4, poll_s=0.01)
    monkeypatch.setattr(flightlog.writer, "os", OsWithAFullDisk())
    for i in range(10):
        w.append(_row(i))  # must not raise
    w.close()  # the export itself does not fsync: it succeeds with what was written
    lg = read_flight_log(tmp_path / "flight.npz")
    assert len(lg) == 0
    assert lg.meta["log_writer"]["lost_rows"] == 10
    assert lg.meta["log_writer"]["write_errors"] >= 3
    assert any("10 rows lost" in n and "No space" in n for n in lg.meta["log_notes"])
    assert not list((tmp_path).glob("**/*.tmp")), "no temporary chunk left behind"


_KILLED_WRITER = textwrap.dedent(
    """
    import os, signal, sys, time
    from pathlib import Path
    from vt_offboard.flightlog import FlightLogWriter
    out = Path(sys.argv[1])
    w = FlightLogWriter(out / "flight.npz", {"source": "killed"}, chunk_rows=10, poll_s=0.01)
    w.meta["anchor"] = {"t0_s": 12.5}
    for i in range(35):
        w.append({"t_s": i / 100.0, "p": (float(i), 0.0, 0.0)})
    deadline = time.monotonic() + 30.0
    while len(list((out / "flight.chunks").glob("chunk-*.npy"))) < 3:
        if time.monotonic() > deadline:
            sys.exit(3)
        time.sleep(0.01)
    time.sleep(0.2)  # the meta.json with the anchor follows the chunks
    os.kill(os.getpid(), signal.SIGKILL)
    """
)


def test_kill_9_leaves_whole_chunks_that_read_back(tmp_path: Path) -> None:
    """A writer process killed with SIGKILL: its chunk directory reads back as a log (the rows
    of the chunks written, in order, a note that the log was not closed), with a leftover
    temporary file and a torn chunk ignored."""
    proc = subprocess.run(
        [sys.executable, "-c", _KILLED_WRITER, str(tmp_path)], timeout=60, check=False
    )
    assert proc.returncode == -signal.SIGKILL
    chunks = tmp_path / "flight.chunks"
    assert not (tmp_path / "flight.npz").exists()
    (chunks / "chunk-000099.npy.tmp").write_bytes(b"\x93NUMPY half a chunk")
    torn = chunks / "chunk-000098.npy"
    torn.write_bytes((chunks / "chunk-000000.npy").read_bytes()[:100])
    for where in (tmp_path, tmp_path / "flight.npz", chunks):  # every way of naming it
        lg = read_flight_log(where)
        n = len(lg)
        assert n in (30, 35), n  # three whole chunks of 10, the last 5 if flushed in time
        np.testing.assert_array_equal(lg.columns["t_s"], np.arange(n) / 100.0)
        np.testing.assert_array_equal(lg.columns["p_x"], np.arange(n, dtype=float))
        assert lg.meta["source"] == "killed"
        assert lg.meta["anchor"] == {"t0_s": 12.5}
        assert lg.meta["complete"] is False
        assert "did not close its log" in lg.meta["log_notes"][0]
        assert any("1 unreadable chunk" in x for x in lg.meta["log_notes"])


def test_truncated_exports_are_a_clear_error(tmp_path: Path) -> None:
    w = FlightLogWriter(tmp_path / "flight.npz", {}, poll_s=0.01)
    for i in range(2000):
        w.append(_row(i))
    whole = w.close().read_bytes()
    for size in (1024, len(whole) // 2):
        cut = tmp_path / f"cut{size}.npz"
        cut.write_bytes(whole[:size])
        with pytest.raises(UnknownLogFormat, match="truncated or corrupt"):
            read_flight_log(cut)
        assert not flightlog.is_flight_log(cut)


# -- log directories -------------------------------------------------------------------------------
def test_a_fresh_directory_is_used_and_claimed(tmp_path: Path) -> None:
    d = prepare_log_dir(tmp_path / "a" / "b")
    assert d == tmp_path / "a" / "b"
    assert (d / "flight.chunks").is_dir()
    assert prepare_log_dir(tmp_path / "a" / "b") == tmp_path / "a" / "b-2", "claimed: taken"


@pytest.mark.parametrize("previous", ["flight.npz", "flight.tlog"])
def test_a_directory_holding_a_flight_is_never_overwritten(tmp_path: Path, previous: str) -> None:
    old = tmp_path / "x"
    old.mkdir()
    (old / previous).write_bytes(b"the previous flight")
    (tmp_path / "x-2").mkdir()
    (tmp_path / "x-2" / "flight.tlog").write_bytes(b"and the one before")
    d = prepare_log_dir(old)
    assert d == tmp_path / "x-3"
    assert (old / previous).read_bytes() == b"the previous flight"
    assert sorted(p.name for p in old.iterdir()) == [previous]


def test_log_directory_problems_name_the_directory(tmp_path: Path) -> None:
    a_file = tmp_path / "f"
    a_file.write_text("x")
    with pytest.raises(LogDirError, match=r"log directory .*/f is a file"):
        prepare_log_dir(a_file)
    with pytest.raises(LogDirError, match=r"log directory /proc/.*cannot create it"):
        prepare_log_dir(Path("/proc/vt-offboard-no/such"))
    free = os.statvfs(tmp_path).f_bavail * os.statvfs(tmp_path).f_frsize
    with pytest.raises(LogDirError, match=r"needs about \d+ MB, only \d+ MB free"):
        prepare_log_dir(tmp_path / "big", need_bytes=free + (1 << 30))
    assert not (tmp_path / "big" / "flight.chunks").exists(), "a refused claim is released"
    assert issubclass(LogDirError, ConfigError), "exit 2 through the CLI"


def test_the_space_estimate_covers_a_measured_flight() -> None:
    """BYTES_PER_CYCLE against independent sizes: a raw float64 row is 8 × 67 bytes (the chunk,
    then the export at worst uncompressed); e2e flights at 100 Hz wrote 0.66-1.17 kB of .tlog
    per logged cycle."""
    assert len(COLUMNS) == 67
    assert flightlog.BYTES_PER_CYCLE >= 2 * 8 * 67 + 1200
    need = flightlog.estimate_log_bytes(100.0, 600.0)
    assert 60_000 * (2 * 8 * 67 + 1200) <= need < 1e9


def test_meta_json_of_a_running_writer_is_valid_json(tmp_path: Path) -> None:
    w = FlightLogWriter(tmp_path / "flight.npz", {"k": 1}, poll_s=0.01)
    meta = json.loads((tmp_path / "flight.chunks" / "meta.json").read_text())
    assert (meta["format"], meta["layout"], meta["complete"], meta["k"]) == (
        flightlog.FORMAT,
        "chunks",
        False,
        1,
    )
    assert meta["columns"] == list(COLUMNS)
    w.close()
