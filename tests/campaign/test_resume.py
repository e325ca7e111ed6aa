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
