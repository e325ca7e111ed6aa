"""Runs a campaign's chunks on Dask and writes one Parquet file per chunk, resumably.

A chunk's result is a function of (spec, chunk index) alone (:func:`compute_chunk`), so the
same campaign gives the same files on the embedded local cluster, on a remote one or inline.
Each finished chunk is written to ``.chunk-NNNNN.parquet.tmp`` and renamed to
``chunk-NNNNN.parquet``: a file with the final name is complete and is never recomputed; a
crash leaves at most a temporary file, which the next run deletes and recomputes. The
workers return tables to the client, which writes them (a remote cluster need not share the
output directory's file system).

With numba, each worker's first chunk compiles the closed loop (:mod:`vt_offboard.campaign.loop`,
~30 s) unless numba's cache beside the source already holds it (loaded in under a second): a
local cluster's workers share that cache; a remote worker writes its own on its first chunk.
"""

from __future__ import annotations

import importlib
import json
import logging
import math
import os
import sys
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from vt_offboard.campaign.sim import STATUS_NAMES, simulate_batch
from vt_offboard.campaign.spec import CampaignSpec, Chunk, chunk_runs
from vt_offboard.errors import ConfigError

log = logging.getLogger(__name__)

MANIFEST = "campaign.json"
#: Seconds to wait for a scheduler at ``--scheduler`` before giving up.
CONNECT_TIMEOUT_S = 30.0


def chunk_path(out_dir: Path, index: int) -> Path:
    """The final Parquet file of chunk ``index``."""
    return out_dir / f"chunk-{index:05d}.parquet"


def compute_chunk(spec: CampaignSpec, index: int) -> pa.Table:
    """Simulate chunk ``index`` of ``spec``: one row per run (the outcome and its inputs)."""
    chunk = spec.chunks()[index]
    group = spec.groups[chunk.group]
    cr = chunk_runs(spec, chunk)
    ctrl = group.controller()
    t0, c0 = time.perf_counter(), time.process_time()
    out = simulate_batch(ctrl, cr.runs, spec.settings(group), flight=group.flight_config())
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    eps = ctrl.v_theta.eps
    n = chunk.count
    cols: dict[str, Any] = {
        "run_id": cr.run_id,
        "chunk": np.full(n, chunk.index, np.int32),
        "group": np.full(n, group.index, np.int32),
        "law": pa.array([group.law_name] * n, pa.string()),
        "vehicle": pa.array([group.vehicle_name] * n, pa.string()),
        "nominal": np.full(n, group.nominal),
        "flight_law": np.full(n, group.flown),
        "converged": out.converged,
        "status": pa.array([STATUS_NAMES[s] for s in out.status.tolist()], pa.string()),
        "t_end_s": out.t_end_s,
        "time_to_5cm_s": out.t_near_s,
        "max_tilt_deg": np.degrees(out.max_tilt_rad),
        "max_thrust_m_s2": out.max_thrust_m_s2,
        "max_rate_rad_s": out.max_rate_rad_s,
        "max_xi": out.max_xi,
        "eps": np.full(n, eps),
        "xi_below_eps": out.max_xi < eps,
        "admissible_start": np.isfinite(out.V0),
        "V0": out.V0,
        "V_rose": out.V_rose,
        "final_position_error_m": np.linalg.norm(out.p, axis=1),
    }
    cols |= cr.columns
    # CPU seconds: what the chunk costs on an idle core (wall time grows with the load)
    meta = {"wall_s": repr(wall), "cpu_s": repr(cpu), "digest": spec.digest}
    table = pa.table(cols)
    return table.replace_schema_metadata({k.encode(): v.encode() for k, v in meta.items()})


def write_atomic(table: pa.Table, path: Path) -> None:
    """Write ``table`` to ``path`` through a temporary file and a rename (all or nothing)."""
    tmp = path.with_name(f".{path.name}.tmp")
    with tmp.open("wb") as fh:
        pq.write_table(table, fh)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


@dataclass(slots=True)
class Progress:
    """A progress line on ``stream``: runs done, runs/s and ETA (redrawn in place on a tty)."""

    total: int
    stream: TextIO
    enabled: bool = True
    done: int = 0
    started: float = 0.0
    last: float = 0.0
    computed: int = 0

    def start(self, already: int) -> None:
        """Begin with ``already`` runs found done."""
        self.done = already
        self.started = self.last = time.monotonic()
        self._draw(force=True)

    def add(self, runs: int) -> None:
        """``runs`` more runs computed now."""
        self.done += runs
        self.computed += runs
        self._draw(force=self.done >= self.total)

    def _draw(self, force: bool = False) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        tty = self.stream.isatty()
        if not force and now - self.last < (0.2 if tty else 5.0):
            return
        self.last = now
        elapsed = max(now - self.started, 1e-9)
        rate = self.computed / elapsed
        left = self.total - self.done
        eta = f"{left / rate:5.0f} s" if rate > 0 else "    ? s"
        frac = self.done / self.total
        bar = "#" * int(30 * frac) + "." * (30 - int(30 * frac))
        line = f"[{bar}] {self.done}/{self.total} runs  {rate:8.0f} runs/s  ETA {eta}"
        self.stream.write(("\r" + line) if tty else line + "\n")
        if tty and self.done >= self.total:
            self.stream.write("\n")
        self.stream.flush()


def _prepare(spec: CampaignSpec, out_dir: Path) -> list[Chunk]:
    """Check/write the manifest, remove stale temporary files, return the chunks still to do."""
    out_dir.mkdir(parents=True, exist_ok=True)
    man = out_dir / MANIFEST
    chunks = spec.chunks()
    info = {"name": spec.name, "digest": spec.digest, "runs": spec.runs, "chunks": len(chunks)}
    if man.exists():
        try:
            old = json.loads(man.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise ConfigError(f"{man}: unreadable campaign manifest ({exc})") from exc
        if old.get("digest") != spec.digest:
            raise ConfigError(
                f"{out_dir} holds another campaign ({old.get('name')!r}, {old.get('runs')} runs); "
                "choose another --out or delete it"
            )
    else:
        man.write_text(json.dumps(info, indent=2) + "\n", encoding="utf-8")
    for tmp in out_dir.glob(".chunk-*.parquet.tmp"):
        tmp.unlink()  # an interrupted write: that chunk is computed again
    return [c for c in chunks if not chunk_path(out_dir, c.index).exists()]


def _results_inline(spec: CampaignSpec, todo: list[Chunk]) -> Iterable[tuple[int, pa.Table]]:
    for c in todo:
        yield c.index, compute_chunk(spec, c.index)


def local_cluster(workers: int | None = None) -> Any:
    """A local Dask cluster of ``workers`` single-threaded processes (default: one per core);
    ``.scheduler_address`` is its address, ``.close()`` ends it."""
    dd: Any = importlib.import_module("dask.distributed")
    dask_config: Any = importlib.import_module("dask.config")
    count = workers or os.cpu_count() or 1
    # The nanny sets MALLOC_TRIM_THRESHOLD_ in its workers; setting it turns off glibc's
    # adaptive mmap threshold, so every large numpy temporary of the simulator is a fresh
    # mmap with its page faults: measured 2-3x slower chunks. Our workers go without it.
    environ = {
        k: v
        for k, v in dask_config.get("distributed.nanny.pre-spawn-environ", {}).items()
        if k != "MALLOC_TRIM_THRESHOLD_"
    }
    with dask_config.set({"distributed.nanny.pre-spawn-environ": environ}):
        return dd.LocalCluster(
            n_workers=count,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=logging.WARNING,
        )


def _results_dask(
    spec: CampaignSpec, todo: list[Chunk], scheduler: str | None, workers: int | None
) -> Iterable[tuple[int, pa.Table]]:
    # imported here: dask takes a second to import and only the campaign needs it; typed
    # as Any (distributed's annotations are partial)
    dd: Any = importlib.import_module("dask.distributed")
    Client, as_completed = dd.Client, dd.as_completed

    cluster: Any = None
    if scheduler is None:
        cluster = local_cluster(workers)
        client = Client(cluster)
    else:
        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError) as exc:
            raise ConfigError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from exc
    try:
        spec_f = client.scatter(spec, broadcast=True)
        futures = [client.submit(compute_chunk, spec_f, c.index, pure=False) for c in todo]
        index_of = {f.key: c.index for f, c in zip(futures, todo, strict=True)}
        for fut in as_completed(futures):
            yield index_of[fut.key], fut.result()
            fut.release()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


@dataclass(frozen=True, slots=True)
class CampaignRun:
    """What :func:`run_campaign` did: chunks computed now, chunks found done, wall time."""

    computed: tuple[int, ...]
    reused: tuple[int, ...]
    wall_s: float
    runs_computed: int

    @property
    def runs_per_s(self) -> float:
        """Runs simulated per second of wall time (this invocation)."""
        return self.runs_computed / self.wall_s if self.wall_s > 0 else math.nan


def run_campaign(
    spec: CampaignSpec,
    out_dir: Path,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    progress: bool = True,
    stream: TextIO | None = None,
    on_chunk: Callable[[int], None] | None = None,
) -> CampaignRun:
    """Compute every chunk not yet in ``out_dir`` and write it (see the module docstring).

    ``scheduler``: ``None`` for the embedded local Dask cluster (``workers`` processes, one
    per core by default), ``"inline"`` for this process (no Dask), or a scheduler address
    ``tcp://HOST:PORT``. ``on_chunk(index)`` is called after each chunk is written.
    """
    todo = _prepare(spec, out_dir)
    chunks = spec.chunks()
    todo_ids = {c.index for c in todo}
    reused = tuple(c.index for c in chunks if c.index not in todo_ids)
    bar = Progress(spec.runs, stream or sys.stderr, enabled=progress)
    bar.start(sum(chunks[i].count for i in reused))
    t0 = time.perf_counter()
    computed: list[int] = []
    runs = 0
    if todo:
        results = (
            _results_inline(spec, todo)
            if scheduler == "inline"
            else _results_dask(spec, todo, scheduler, workers)
        )
        for index, table in results:
            write_atomic(table, chunk_path(out_dir, index))
            computed.append(index)
            runs += chunks[index].count
            bar.add(chunks[index].count)
            if on_chunk is not None:
                on_chunk(index)
    return CampaignRun(tuple(sorted(computed)), reused, time.perf_counter() - t0, runs)


def read_results(out_dir: Path) -> pa.Table:
    """Every finished chunk of ``out_dir`` as one table, in run order."""
    files = sorted(out_dir.glob("chunk-*.parquet"))
    if not files:
        raise ConfigError(f"{out_dir}: no campaign results (chunk-*.parquet)")
    tables = [pq.read_table(f) for f in files]
    table = pa.concat_tables(
        [t.replace_schema_metadata(None) for t in tables], promote_options="permissive"
    )
    return table.sort_by("run_id")
