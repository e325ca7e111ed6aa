"""A real Dask cluster on localhost (a ``dask scheduler`` and two ``dask worker`` processes):
a campaign run through it equals the same campaign on the embedded local cluster, row for row
and bit for bit; the pinned command line writes Parquet rows and the report through it."""

from __future__ import annotations

import contextlib
import glob
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from tests.campaign.helpers import assert_tables_equal
from vt_offboard.campaign.engine import read_results, run_campaign
from vt_offboard.campaign.spec import parse_spec
from vt_offboard.cli import main

#: Deadline for the cluster to come up (s): process start-up, not a speed check.
START_DEADLINE_S = 90.0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _dask() -> str:
    exe = Path(sys.executable).with_name("dask")
    if not exe.exists():
        pytest.skip("the dask command is not installed next to this Python")
    return str(exe)


def _stop(procs: list[subprocess.Popen[bytes]]) -> None:
    for p in procs:
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:  # a short grace: the test has what it needs, a slow shutdown only costs time
            p.wait(timeout=3)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=15)


@contextlib.contextmanager
def dask_cluster(tmp: Path, workers: int = 2) -> Iterator[str]:
    """A scheduler and ``workers`` single-threaded workers; yields the scheduler address."""
    from dask.distributed import Client

    dask, port = _dask(), _free_port()
    address = f"tcp://127.0.0.1:{port}"
    log = (tmp / "dask.log").open("wb")
    procs: list[subprocess.Popen[bytes]] = []
    try:
        procs.append(
            subprocess.Popen(
                [
                    *(dask, "scheduler", "--host", "127.0.0.1", "--port", str(port)),
                    # --no-dashboard still serves /health and /metrics on the dashboard's
                    # address, :8787 unless given: any other dask on the machine made it fail
                    *("--no-dashboard", "--dashboard-address", "127.0.0.1:0"),
                ],
                stdout=log,
                stderr=subprocess.STDOUT,
                cwd=tmp,
            )
        )
        procs.extend(
            subprocess.Popen(
                [
                    dask,
                    "worker",
                    address,
                    "--nthreads",
                    "1",
                    "--no-nanny",
                    "--no-dashboard",
                    "--name",
                    f"w{i}",
                ],
                stdout=log,
                stderr=subprocess.STDOUT,
                cwd=tmp,
            )
            for i in range(workers)
        )
        deadline = time.monotonic() + START_DEADLINE_S
        client = None
        while client is None:
            try:
                client = Client(address, timeout=5)
            except OSError:
                if time.monotonic() > deadline or any(p.poll() is not None for p in procs):
                    raise
                time.sleep(0.5)
        try:
            client.wait_for_workers(workers, timeout=max(1.0, deadline - time.monotonic()))
            assert len(client.scheduler_info()["workers"]) == workers
        finally:
            client.close()
        yield address
    finally:
        _stop(procs)
        log.close()


def test_cluster_campaign_equals_the_local_one(tmp_path: Path, small_spec_text: str) -> None:
    spec = parse_spec(small_spec_text)
    with dask_cluster(tmp_path) as address:
        remote = run_campaign(spec, tmp_path / "remote", scheduler=address, progress=False)
        assert remote.computed == tuple(range(len(spec.chunks())))
        # the pinned interface, through the same cluster (in this process: the same argv
        # through vt-offboard's main, without a second interpreter's start-up)
        out = tmp_path / "pinned"
        argv = ["campaign", "--preset", "robustness", "--out", str(out), "--runs", "6"]
        assert main([*argv, "--scheduler", address, "--no-progress"]) == 0
    local = run_campaign(spec, tmp_path / "local", workers=2, progress=False)
    assert local.computed == remote.computed
    assert_tables_equal(read_results(tmp_path / "remote"), read_results(tmp_path / "local"))

    files = glob.glob(str(out / "*.parquet"))
    rows = [pq.read_table(f) for f in files]
    assert sum(t.num_rows for t in rows) == 6
    assert all(str(t.schema.field("converged").type) == "bool" for t in rows)
    ids = sorted(i for t in rows for i in t.column("run_id").to_pylist())
    assert ids == list(range(6))
    html = (out / "report.html").read_text(encoding="utf-8")
    assert "Region of attraction" in html
    assert "data:image/png;base64," in html
