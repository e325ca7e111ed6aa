"""The flight log's writer: rows in from the control loop, chunk files out, off the loop.

The control loop hands each row to a bounded in-memory queue and returns at once; a writer
thread turns the rows into chunk files (:mod:`vt_offboard.flightlog.schema`), one per
``chunk_rows`` rows or ``flush_s`` seconds, whichever comes first. When the writer falls behind
and the queue is full, new rows are dropped and counted (``dropped_rows`` in the metadata's
``log_writer``), never waited for: the loop is never blocked by the log.

A crash, ``kill -9`` or power loss therefore truncates the log cleanly at a chunk boundary: at
most the last ``flush_s`` (1 s) of rows, plus any still queued, are lost, and
:func:`~vt_offboard.flightlog.reader.read_flight_log` reads the directory (``complete: false``,
with a note). At :meth:`FlightLogWriter.close` the writer is joined, the chunks are exported to
``flight.npz`` and the chunk directory is removed. If the export fails (a full disk) the chunks
stay and remain readable. :func:`write_flight_log` writes a whole log at once (``simulate``).
"""

from __future__ import annotations

import collections
import json
import logging
import math
import os
import shutil
import threading
import time
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from vt_offboard.errors import LogDirError, UnknownLogFormat
from vt_offboard.flightlog.reader import _read_chunks
from vt_offboard.flightlog.schema import (
    COLUMNS,
    FLUSH_S,
    FORMAT,
    VERSION,
    Array,
    _vec,
    chunk_dir_for,
)

log = logging.getLogger("vt_offboard.flightlog")

#: rows the queue holds before new ones are dropped (100 s at 100 Hz)
QUEUE_ROWS = 10_000
#: rows per chunk file at most; a chunk is also written ``FLUSH_S`` after its first row
CHUNK_ROWS = 1_000
#: how often the writer thread wakes to take rows off the queue (s)
POLL_S = 0.1


class FlightLogWriter:
    """Rows in from the control loop, chunk files out from a writer thread (see the module
    docstring). :meth:`append` never blocks and never raises on I/O; :meth:`close` joins the
    thread and exports ``flight.npz``.

    ``path`` is the export (``DIR/flight.npz``); the chunks go to ``DIR/flight.chunks``, which
    must hold no chunks yet. ``extra_columns``: named columns after :data:`COLUMNS` (the
    metadata's ``columns`` lists them, so every reader takes them; ``shadow`` logs the
    autopilot's own commands there, :data:`vt_offboard.shadow.SHADOW_COLUMNS`)."""

    def __init__(
        self,
        path: Path,
        meta: Mapping[str, Any],
        *,
        queue_rows: int = QUEUE_ROWS,
        chunk_rows: int = CHUNK_ROWS,
        flush_s: float = FLUSH_S,
        poll_s: float = POLL_S,
        extra_columns: Iterable[str] = (),
    ) -> None:
        #: the columns of every row: :data:`COLUMNS`, then ``extra_columns``
        extra = tuple(extra_columns)
        self.columns: tuple[str, ...] = COLUMNS + extra
        if len(set(self.columns)) != len(self.columns):
            raise ValueError(f"flight-log columns repeat: {extra}")
        if not (queue_rows >= 1 and chunk_rows >= 1 and flush_s > 0 and poll_s > 0):
            raise ValueError("queue_rows and chunk_rows ≥ 1, flush_s and poll_s > 0")
        self.path = Path(path)
        self.chunk_dir = chunk_dir_for(self.path)
        self.meta: dict[str, Any] = dict(meta)
        self.queue_rows, self.chunk_rows = queue_rows, chunk_rows
        self.flush_s, self._poll_s = flush_s, poll_s
        self.dropped_rows = 0  # queue full: counted on the loop's thread
        self.rows_written = 0
        self.lost_rows = 0  # rows of chunks that could not be written
        self.write_errors = 0
        self.chunks = 0
        self.last_error = ""
        self._index = {c: i for i, c in enumerate(self.columns)}
        # a vector's three columns, by its name (``p`` → the indexes of p_x, p_y, p_z)
        self._vec_index = {
            c[:-2]: tuple(self._index[x] for x in _vec(c[:-2]))
            for c in self.columns
            if c.endswith("_x")
        }
        self._nan_row = [math.nan] * len(self.columns)
        # rows as lists of floats: the loop fills a list (a numpy item assignment costs several
        # times a list's); the writer thread makes the arrays
        self._queue: collections.deque[list[float]] = collections.deque()
        self._stop = threading.Event()
        self._closed = False
        self._result: Path | None = None
        self._meta_written = ""
        try:
            self.chunk_dir.mkdir(parents=True, exist_ok=True)
            if any(self.chunk_dir.glob("chunk-*.npy")):
                raise LogDirError(f"{self.chunk_dir} already holds another flight's chunks")
            self._write_meta(complete=False)
        except OSError as exc:
            raise LogDirError(f"log directory {self.path.parent}: {exc}") from exc
        self._thread = threading.Thread(target=self._run, name="flightlog-writer", daemon=True)
        self._thread.start()

    @property
    def alive(self) -> bool:
        """Whether the writer thread runs (False once :meth:`close` returned)."""
        return self._thread.is_alive()

    def append(self, values: Mapping[str, float | Iterable[float]]) -> None:
        """One row; vector values fill ``name_x/_y/_z``; missing columns are NaN. Never blocks:
        a full queue (or a closed writer) drops the row and counts it."""
        row = self._nan_row.copy()
        index, vec_index = self._index, self._vec_index
        for key, val in values.items():
            i = index.get(key)
            if i is not None:
                row[i] = float(val)  # type: ignore[arg-type]
            elif key in vec_index and isinstance(val, Iterable):
                ix, iy, iz = vec_index[key]
                x, y, z = val  # a vector has three components: ValueError otherwise
                row[ix], row[iy], row[iz] = float(x), float(y), float(z)
            else:
                raise KeyError(f"unknown flight-log column {key!r}")
        self._enqueue(row)

    def append_row(self, row: list[float]) -> None:
        """One whole row, its values in :attr:`columns`' order (ValueError on a wrong length):
        the control loop's way, with no lookup by name. Never blocks, as :meth:`append`."""
        if len(row) != len(self.columns):
            raise ValueError(f"a flight-log row has {len(self.columns)} values, got {len(row)}")
        self._enqueue(row)

    def _enqueue(self, row: list[float]) -> None:
        if self._closed or len(self._queue) >= self.queue_rows:
            self.dropped_rows += 1
            if self.dropped_rows == 1:
                log.warning("flight log: the writer is behind, dropping rows (counted)")
            return
        self._queue.append(row)  # deque.append is atomic: no lock shared with the writer

    def stats(self) -> dict[str, Any]:
        """The writer's counters and policy (stored as ``meta["log_writer"]``)."""
        return {
            "policy": "rows are queued (bounded) for a writer thread; when the queue is full "
            "new rows are dropped and counted, never waited for",
            "queue_rows": self.queue_rows,
            "chunk_rows": self.chunk_rows,
            "flush_s": self.flush_s,
            "rows": self.rows_written,
            "dropped_rows": self.dropped_rows,
            "lost_rows": self.lost_rows,
            "write_errors": self.write_errors,
            "chunks": self.chunks,
            "last_error": self.last_error,
        }

    def close(self) -> Path:
        """Stop and join the writer, then export ``flight.npz`` and remove the chunks. Returns
        the log's path: the export, or the chunk directory when the export failed (logged, not
        raised: this runs on every way out of a flight). Idempotent."""
        if self._result is not None:
            return self._result
        self._closed = True
        self._stop.set()
        self._thread.join()
        self.meta["log_writer"] = self.stats()
        if self.dropped_rows or self.lost_rows:
            log.warning(
                "flight log: %d rows dropped (writer behind), %d lost (write errors)",
                self.dropped_rows,
                self.lost_rows,
            )
        try:
            self._write_meta(complete=True)
            lg = _read_chunks(self.chunk_dir)
            meta = {k: v for k, v in lg.meta.items() if k not in ("layout", "log_notes")}
            write_flight_log(self.path, lg.columns, meta, compress=False)
        except (OSError, UnknownLogFormat) as exc:
            log.error("flight log: export to %s failed (%s); the chunks stay", self.path, exc)
            self._result = self.chunk_dir
            return self._result
        shutil.rmtree(self.chunk_dir, ignore_errors=True)
        self._result = self.path
        return self._result

    def __enter__(self) -> FlightLogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- the writer thread ---------------------------------------------------------------------
    def _run(self) -> None:
        try:
            self._drain_until_stopped()
        except Exception as exc:  # a bug here must not end silently: the loop goes on regardless
            log.exception("flight log: the writer thread failed")
            self.write_errors += 1
            self.last_error = f"writer thread: {exc!r}"

    def _drain_until_stopped(self) -> None:
        pending: list[list[float]] = []
        first = 0.0
        while True:
            stopping = self._stop.wait(self._poll_s)
            while self._queue:
                if not pending:
                    first = time.monotonic()
                pending.append(self._queue.popleft())
            while len(pending) >= self.chunk_rows:
                self._write_chunk(pending[: self.chunk_rows])
                del pending[: self.chunk_rows]
                first = time.monotonic()
            if pending and (stopping or time.monotonic() - first >= self.flush_s):
                self._write_chunk(pending)
                pending = []
            if not stopping:
                self._write_meta_if_changed()
            elif not self._queue:
                return

    def _write_chunk(self, rows: list[list[float]]) -> None:
        data = np.array(rows, dtype=float).reshape(len(rows), len(self.columns))
        name = self.chunk_dir / f"chunk-{self.chunks:06d}.npy"
        tmp = name.with_name(name.name + ".tmp")
        try:
            with open(tmp, "wb") as fh:
                np.save(fh, data, allow_pickle=False)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, name)
        except OSError as exc:
            self.write_errors += 1
            self.lost_rows += len(data)
            self.last_error = str(exc)
            if self.write_errors == 1:
                log.error("flight log: cannot write %s: %s (rows lost, counted)", name, exc)
            tmp.unlink(missing_ok=True)
            return
        self.chunks += 1
        self.rows_written += len(data)

    def _write_meta_if_changed(self) -> None:
        try:
            self._write_meta(complete=False)
        except OSError as exc:
            self.write_errors += 1
            self.last_error = str(exc)

    def _write_meta(self, complete: bool) -> None:
        snapshot = dict(self.meta)  # one C-level copy: the loop may add keys meanwhile
        text = json.dumps(
            {
                "format": FORMAT,
                "version": VERSION,
                "layout": "chunks",
                "columns": list(self.columns),
                "dtype": "float64",
                "complete": complete,
                **snapshot,
                "log_writer": self.stats(),
            },
            default=str,
        )
        if text == self._meta_written:
            return
        tmp = self.chunk_dir / "meta.json.tmp"
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, self.chunk_dir / "meta.json")
        self._meta_written = text


def write_flight_log(
    path: Path, columns: Mapping[str, Array], meta: Mapping[str, Any], compress: bool = True
) -> Path:
    """Write a whole log at once (``simulate``, the writer's export), atomically.

    ``compress=False`` (the writer's export at the end of a flight): the columns as they are,
    the same bytes as the chunks. Deflating a 10-minute flight took 2-16 s on a 2-core machine,
    after the hand-over but before ``fly`` returns; stored, it takes tens of milliseconds.
    Readers take both.
    """
    path = Path(path)
    meta = {**meta, "format": FORMAT, "version": VERSION}
    tmp = path.with_name(path.name + ".tmp.npz")
    save = np.savez_compressed if compress else np.savez
    try:
        save(
            tmp,
            __meta__=np.array(json.dumps(meta, default=str)),
            **{k: np.asarray(v, float) for k, v in columns.items()},  # type: ignore[arg-type]
        )
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path
