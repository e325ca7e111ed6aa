"""A campaign interrupted after some chunks resumes: finished chunks are kept as they are, an
interrupted write is recomputed, and the result equals an uninterrupted campaign's."""

from __future__ import annotations

from pathlib import Path

import pyarrow.parquet as pq
import pytest

from tests.campaign.helpers import assert_tables_equal
from vt_offboard.campaign.engine import chunk_path, read_results, run_campaign
from vt_offboard.campaign.spec import parse_spec
from vt_offboard.errors import ConfigError


class Crash(Exception):
    """Stands for the process dying between two chunks."""


def test_resume_keeps_finished_chunks_and_redoes_the_interrupted_one(
    tmp_path: Path, small_spec_text: str
) -> None:
    spec = parse_spec(small_spec_text)
    n_chunks = len(spec.chunks())
    assert n_chunks == 8  # 4 (law, vehicle) groups of 20 runs, chunks of 10
    out = tmp_path / "camp"

    def crash_after_two(index: int) -> None:
        if index == 1:
            raise Crash

    with pytest.raises(Crash):
        run_campaign(spec, out, scheduler="inline", progress=False, on_chunk=crash_after_two)
    assert sorted(p.name for p in out.glob("chunk-*.parquet")) == [
        "chunk-00000.parquet",
        "chunk-00001.parquet",
    ]
    # chunk 2 was being written when the process died: a partial temporary file
    (out / ".chunk-00002.parquet.tmp").write_bytes(b"PAR1 half a file")
    before = {i: chunk_path(out, i).read_bytes() for i in (0, 1)}
    # a finished chunk is taken as it is: mark one so that a recomputation would show
    marked = pq.read_table(chunk_path(out, 0))
    marked = marked.replace_schema_metadata({b"marker": b"kept"})
    pq.write_table(marked, chunk_path(out, 0))

    res = run_campaign(spec, out, scheduler="inline", progress=False)
    assert res.reused == (0, 1)
    assert res.computed == tuple(range(2, n_chunks))
    assert not list(out.glob(".*.tmp"))
    assert pq.read_table(chunk_path(out, 0)).schema.metadata == {b"marker": b"kept"}
    assert chunk_path(out, 1).read_bytes() == before[1]

    fresh = tmp_path / "fresh"
    run_campaign(spec, fresh, scheduler="inline", progress=False)
    a, b = read_results(out), read_results(fresh)
    assert a.num_rows == spec.runs
    assert_tables_equal(a, b)

    again = run_campaign(spec, out, scheduler="inline", progress=False)
    assert again.computed == ()


def test_a_directory_of_another_campaign_is_refused(tmp_path: Path, small_spec_text: str) -> None:
    spec = parse_spec(small_spec_text, runs=20)
    run_campaign(spec, tmp_path, scheduler="inline", progress=False)
    other = parse_spec(small_spec_text.replace("seed = 7", "seed = 8"), runs=20)
    with pytest.raises(ConfigError, match="another campaign"):
        run_campaign(other, tmp_path, scheduler="inline", progress=False)


CRASH_SPEC = """
[campaign]
runs = 24
chunk_runs = 2
seed = 9
dt_s = 0.05
horizon_s = 0.5

[initial]
tilt_deg = {uniform = [0.0, 170.0]}

[[law]]
preset = "flight"

[[vehicle]]
control = "sampled"
"""


def test_a_killed_campaign_resumes(tmp_path: Path) -> None:
    """SIGKILL mid-campaign: every file with a final name is a complete chunk, and the next
    run computes exactly the missing chunks; the result equals an uninterrupted run's."""
    import signal
    import subprocess
    import sys
    import time

    spec_file = tmp_path / "crash.toml"
    spec_file.write_text(CRASH_SPEC, encoding="utf-8")
    spec = parse_spec(CRASH_SPEC)
    out = tmp_path / "killed"
    exe = str(Path(sys.executable).with_name("vt-offboard"))
    cmd = [exe, "campaign", str(spec_file), "--out", str(out), "--scheduler", "inline"]
    proc = subprocess.Popen([*cmd, "--no-report", "--no-progress"], stdout=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120.0
        while len(list(out.glob("chunk-*.parquet"))) < 2:
            assert proc.poll() is None, "the campaign ended before it could be killed"
            assert time.monotonic() < deadline, "no chunk written within 120 s"
            time.sleep(0.01)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait(timeout=30)
    done = sorted(int(p.name[6:11]) for p in out.glob("chunk-*.parquet"))
    for i in done:
        assert pq.read_table(chunk_path(out, i)).num_rows == 2  # complete, readable
    assert len(done) < len(spec.chunks())
    res = run_campaign(spec, out, scheduler="inline", progress=False)
    assert res.reused == tuple(done)
    assert set(res.computed) == set(range(len(spec.chunks()))) - set(done)
    fresh = tmp_path / "fresh"
    run_campaign(spec, fresh, scheduler="inline", progress=False)
    assert_tables_equal(read_results(out), read_results(fresh))
