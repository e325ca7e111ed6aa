"""Replay fuzz (issue 10, item 3): mutated copies of each shared log (bit flips, truncations,
spliced headers, zeroed runs; :func:`tests.fuzz.mutate.log_mutations`) through ``vt-offboard
replay``: each must end in a report (exit 0) or a clear error (exit 2, one line on stderr),
never a traceback, and within a deadline per file (a hang detector, generous on a loaded
machine: the readers run in a pool of worker processes that is torn down on a timeout).

The count per log is ``VT_FUZZ_REPLAY_COUNT`` (default 12: the CI's share of the budget). The
issue's full count, 1,000 per log from the whole files, is ``VT_FUZZ_REPLAY_COUNT=1000
VT_FUZZ_REPLAY_FULL=1 pytest tests/fuzz/test_fuzz_replay.py``: the 957 KB tlog takes 1-8 s per
copy through pymavlink, so in CI its copies are mutations of its first 128 KB (every mutation
kind still reaches the reader's header and message parsing).
"""

from __future__ import annotations

import contextlib
import io
import multiprocessing
import os
import tempfile
import traceback
from pathlib import Path

import pytest

from tests.fuzz.mutate import log_mutations
from vt_offboard.cli import main

SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "logs"
LOGS = [
    "pyulog__sample_px4_events.ulg",
    "pyulog__sample_log_small.ulg",
    "uavlogviewer__vtol.tlog",
    "pymavlink__test.BIN",
]
COUNT = int(os.environ.get("VT_FUZZ_REPLAY_COUNT", "12"))
FULL = os.environ.get("VT_FUZZ_REPLAY_FULL") == "1"
CI_BYTES = {"uavlogviewer__vtol.tlog": 128 * 1024}
DEADLINE_S = 120.0  # per file: a hang, not a speed limit


def replay_one(path: str) -> tuple[str, int, str]:
    """``vt-offboard replay`` on one file, in this (worker) process: (name, exit code, what
    it wrote to stderr, or the traceback of an exception that escaped ``main``)."""
    out, err = io.StringIO(), io.StringIO()
    with tempfile.TemporaryDirectory() as tmp:
        try:
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                rc = main(["replay", path, "--out", tmp, "--no-plots"])
        except BaseException:
            return Path(path).name, -1, traceback.format_exc()
    return Path(path).name, rc, err.getvalue()


@pytest.mark.parametrize("name", LOGS)
def test_mutated_logs_end_in_a_report_or_a_clear_error(name: str, tmp_path: Path) -> None:
    src = SHARED / name
    if not src.exists():
        pytest.skip(f"shared log {src} not present")
    data = src.read_bytes()
    if not FULL and name in CI_BYTES:
        data = data[: CI_BYTES[name]]
    paths = []
    for i, (kind, blob) in enumerate(log_mutations(data, COUNT, seed=sum(map(ord, name)))):
        p = tmp_path / f"{i:04d}_{kind}{src.suffix}"
        p.write_bytes(blob)
        paths.append(str(p))
    outcomes: dict[str, list[str]] = {"report": [], "clear error": []}
    bad: list[str] = []
    ctx = multiprocessing.get_context("fork")
    remaining = paths
    while remaining:  # a hang costs its worker: a fresh pool goes on with the rest
        pool = ctx.Pool(2, maxtasksperchild=50)
        try:
            pending = [(p, pool.apply_async(replay_one, (p,))) for p in remaining]
            remaining = []
            for k, (p, res) in enumerate(pending):
                try:
                    fname, rc, err = res.get(timeout=DEADLINE_S)
                except multiprocessing.TimeoutError:
                    bad.append(f"{Path(p).name}: no answer within {DEADLINE_S:g} s (a hang)")
                    remaining = [q for q, _ in pending[k + 1 :]]
                    break
                lines = [ln for ln in err.splitlines() if ln.startswith("vt-offboard:")]
                if rc == 0:
                    outcomes["report"].append(fname)
                elif rc == 2 and len(lines) == 1 and "Traceback" not in err:
                    outcomes["clear error"].append(fname)
                else:
                    bad.append(f"{fname}: exit {rc}: {err[-2000:]}")
        finally:
            pool.terminate()
            pool.join()
    print(
        f"{name}: {COUNT} mutated copies: {len(outcomes['report'])} reports, "
        f"{len(outcomes['clear error'])} clear errors, {len(bad)} failures"
    )
    assert not bad, "\n".join(bad)
    assert len(outcomes["report"]) + len(outcomes["clear error"]) == COUNT
    # the mutations reached the readers' parsing: not everything was refused at the door
    assert outcomes["report"], outcomes
