"""The columnar flight log: named float64 columns plus JSON metadata, written off the loop.

Writing (:class:`FlightLogWriter`): the control loop hands each row to a bounded in-memory queue
and returns at once; a writer thread turns the rows into chunk files. When the writer falls
behind and the queue is full, new rows are dropped and counted (``dropped_rows`` in the
metadata's ``log_writer``), never waited for: the loop is never blocked by the log. On disk,
while flying, ``flight.chunks/`` holds

- ``meta.json``: the metadata (``format``, ``version``, ``layout: "chunks"``, ``columns``,
  ``complete``, ``log_writer`` counters, and the flight's settings), rewritten atomically
  (temporary file + rename) whenever it changes;
- ``chunk-000000.npy``, ``chunk-000001.npy``, …: ``(rows, len(columns))`` float64 arrays of
  consecutive rows, one per ``chunk_rows`` rows or ``flush_s`` seconds, whichever comes first,
  each written to a temporary name, fsynced and renamed: a chunk is whole or absent.

A crash, ``kill -9`` or power loss therefore truncates the log cleanly at a chunk boundary: at
most the last ``flush_s`` (1 s) of rows, plus any still queued, are lost, and
:func:`read_flight_log` reads the directory (``complete: false``, with a note). At
:meth:`FlightLogWriter.close` the writer is joined, the chunks are exported to ``flight.npz``
(one compressed ``.npz``: numpy writes and reads it with no extra dependency, it is columnar,
one array per signal as pyulog keeps a ULog, and loads a long flight in milliseconds; the
metadata rides along as the JSON string ``__meta__`` so a replay can rebuild the exact law) and
the chunk directory is removed. If the export fails (a full disk) the chunks stay and remain
readable.

Log directories (:func:`prepare_log_dir`): a flight never overwrites a previous one. When the
directory asked for already holds a flight (``flight.npz``, ``flight.tlog`` or
``flight.chunks``), the flight goes to the first of ``DIR-2``, ``DIR-3``, … that holds none. The
directory is claimed (its ``flight.chunks`` created exclusively), and checked writable and with
room for the whole flight before anything is sent; a problem raises :class:`LogDirError`
(exit 2), naming the directory.

Columns (SI; ``*_ned``/``*_frd`` in MAVLink's frames, the rest in the paper's z-up frame, ENU):

==================  ==========================================================================
``t_s``             autopilot time (s since its boot) of the cycle
``t_traj_s``        trajectory clock (s since the trajectory started)
``wall_s``          local monotonic time (s)
``latency_s``       receive of the triggering attitude sample → send of the setpoint (s)
``x_ned`` …         position, velocity (``vx_ned``…), attitude ``qw, qx, qy, qz`` (FRD→NED) and
                    body rates ``rollspeed, pitchspeed, yawspeed`` (FRD) as received
``p_x`` … ``xi``    the law's inputs ``p, v, n, omega, g, g_dot, g_ddot`` and outputs ``T,
                    omega_cl, tau, V, W, xi`` (paper frame)
``p_ref_x`` …       the reference position (ENU, m); ``pos_x`` … the vehicle's (ENU, m)
``thrust_norm``     thrust sent (0..1); ``rate_cmd_x/y/z`` body rates sent (FRD, rad/s)
``yaw_rate_up``     the yaw law's rate about the thrust axis (rad/s, CCW from above)
``hover_thrust``    hover-thrust estimate in use (0..1)
``k_d``             drag per unit mass in ``g`` (1/s): the setting, or its in-flight estimate
``action``          0 fly (law), 1 fallback (level, hover thrust), 2 land commanded, 3 hand-over
                    (level, hover thrust, until the autopilot confirms the mode handed to)
``armed``, ``custom_mode``  from the last HEARTBEAT
==================  ==========================================================================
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
import zipfile
import zlib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vt_offboard.errors import LogDirError, UnknownLogFormat

log = logging.getLogger("vt_offboard.flightlog")

Array = NDArray[np.float64]
FORMAT = "vt-offboard-flightlog"
VERSION = 2  # 2: the chunk directory and the writer's counters (readers take 1 and 2)
NPZ_NAME = "flight.npz"
TLOG_NAME = "flight.tlog"
CHUNK_DIR_NAME = "flight.chunks"
#: the files whose presence means a directory holds a flight (or an attempt at one)
FLIGHT_FILES = (NPZ_NAME, TLOG_NAME, CHUNK_DIR_NAME)
#: rows the queue holds before new ones are dropped (100 s at 100 Hz)
QUEUE_ROWS = 10_000
#: rows per chunk file at most; a chunk is also written ``FLUSH_S`` after its first row
CHUNK_ROWS = 1_000
FLUSH_S = 1.0
#: how often the writer thread wakes to take rows off the queue (s)
POLL_S = 0.1
#: bytes of disk a cycle may take: the chunk row and its export (uncompressed, the worst case)
#: plus the .tlog's share (0.7-1.2 kB per cycle measured at 100 Hz: every message in and out)
BYTES_PER_CYCLE = 2 * 8 * 64 + 1500
#: room kept free on top of the estimate (metadata, plots, the file system's own needs)
SPARE_BYTES = 16 << 20


def _vec(name: str) -> list[str]:
    return [f"{name}_x", f"{name}_y", f"{name}_z"]


COLUMNS: tuple[str, ...] = tuple(
    ["t_s", "t_traj_s", "wall_s", "latency_s"]
    + ["x_ned", "y_ned", "z_ned", "vx_ned", "vy_ned", "vz_ned", "qw", "qx", "qy", "qz"]
    + ["rollspeed", "pitchspeed", "yawspeed"]
    + [c for v in ("p", "v", "n", "omega", "g", "g_dot", "g_ddot") for c in _vec(v)]
    + ["T", *_vec("omega_cl"), *_vec("tau"), "V", "W", "xi"]
    + [*_vec("p_ref"), *_vec("pos")]
    + [
        "thrust_norm",
        *_vec("rate_cmd"),
        "yaw_rate_up",
        "hover_thrust",
        "k_d",
        "action",
        "armed",
        "custom_mode",
    ]
)


@dataclass
class FlightLog:
    """A flight log in memory: columns by name, and the metadata.

    ``meta["log_notes"]`` lists what the reader noticed (a log left by a crash, rows the writer
    dropped); it is empty for a log that was closed normally with every row."""

    columns: dict[str, Array]
    meta: dict[str, Any]

    def __len__(self) -> int:
        return len(self.columns["t_s"]) if "t_s" in self.columns else 0

    def vec(self, name: str) -> Array:
        """An (N, 3) array of ``name_x, name_y, name_z``."""
        return np.column_stack([self.columns[c] for c in _vec(name)])


# -- log directories -------------------------------------------------------------------------------
def holds_flight(directory: Path) -> bool:
    """Whether ``directory`` already holds a flight (or a failed attempt's ``flight.tlog``)."""
    return any((directory / name).exists() for name in FLIGHT_FILES)


def estimate_log_bytes(rate_hz: float, seconds: float) -> int:
    """Disk a flight of ``seconds`` at ``rate_hz`` setpoints may take (log, export and tlog),
    with a margin of 1.5 on the cycle count (cycles follow the attitude samples too)."""
    cycles = 1.5 * rate_hz * seconds
    return int(min(cycles * BYTES_PER_CYCLE, 2.0**62))


def prepare_log_dir(requested: Path, need_bytes: int = 0, max_tries: int = 1000) -> Path:
    """The directory this flight logs to, claimed and checked; raises :class:`LogDirError`.

    ``requested`` if it holds no flight, else the first of ``requested-2``, ``requested-3``, …
    that holds none: a previous flight (or a failed start's ``flight.tlog``) is never
    overwritten or truncated. The claim is the exclusive creation of its ``flight.chunks``
    (two bridges never pick the same directory); then a probe file is written and fsynced, and
    the free space must exceed ``need_bytes`` plus a spare 16 MB."""
    requested = Path(requested)
    if requested.exists() and not requested.is_dir():
        raise LogDirError(f"log directory {requested} is a file, not a directory")
    for k in range(1, max_tries + 1):
        cand = requested if k == 1 else requested.with_name(f"{requested.name}-{k}")
        if cand.exists() and (not cand.is_dir() or holds_flight(cand)):
            continue
        try:
            cand.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise LogDirError(
                f"log directory {cand}: cannot create it ({exc.strerror or exc})"
            ) from exc
        try:
            (cand / CHUNK_DIR_NAME).mkdir()
        except FileExistsError:
            continue  # another flight claimed it meanwhile
        except OSError as exc:
            raise LogDirError(
                f"log directory {cand} is not writable ({exc.strerror or exc})"
            ) from exc
        try:
            _check_room(cand, need_bytes)
        except LogDirError:
            shutil.rmtree(cand / CHUNK_DIR_NAME, ignore_errors=True)
            raise
        if cand != requested:
            log.warning("%s already holds a flight: this flight logs to %s", requested, cand)
        return cand
    raise LogDirError(f"log directory {requested}: {max_tries} numbered folders already used")


def _check_room(directory: Path, need_bytes: int) -> None:
    probe = directory / CHUNK_DIR_NAME / ".probe"
    try:
        with open(probe, "wb") as fh:
            fh.write(b"\0" * 65536)
            fh.flush()
            os.fsync(fh.fileno())
        probe.unlink()
        free = shutil.disk_usage(directory).free
    except OSError as exc:
        raise LogDirError(
            f"log directory {directory} is not writable ({exc.strerror or exc})"
        ) from exc
    if free < need_bytes + SPARE_BYTES:
        raise LogDirError(
            f"log directory {directory}: the flight needs about "
            f"{(need_bytes + SPARE_BYTES) / 1e6:.0f} MB, only {free / 1e6:.0f} MB free"
        )


def chunk_dir_for(npz_path: Path) -> Path:
    """The chunk directory that goes with an export path (``flight.npz`` → ``flight.chunks``)."""
    npz_path = Path(npz_path)
    return npz_path.with_name(npz_path.stem + ".chunks")


# -- writing -----------------------------------------------------------------------------------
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


# -- reading -----------------------------------------------------------------------------------
_NPZ_ERRORS = (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, zlib.error)


def _locate(path: Path) -> tuple[str, Path]:
    """``("npz", file)`` or ``("chunks", directory)`` for a path to a log, a log directory or
    a chunk directory; an export path that was never written falls back to its chunks."""
    if path.is_dir():
        if (path / NPZ_NAME).is_file():
            return "npz", path / NPZ_NAME
        for d in (path / CHUNK_DIR_NAME, path):
            if (d / "meta.json").is_file():
                return "chunks", d
        raise UnknownLogFormat(f"{path}: a directory without a flight log (no {NPZ_NAME})")
    if not path.exists() and (chunk_dir_for(path) / "meta.json").is_file():
        return "chunks", chunk_dir_for(path)
    return "npz", path


def is_flight_log(path: Path) -> bool:
    """Whether ``path`` is one of our logs (from the content: a zip with ``__meta__``, or a
    chunk directory), whole or not."""
    try:
        kind, where = _locate(Path(path))
        if kind == "chunks":
            meta = json.loads((where / "meta.json").read_text(encoding="utf-8"))
            return bool(meta.get("format") == FORMAT)
        # our own file handle: np.load leaks its own when the zip is bad (ResourceWarning)
        with open(where, "rb") as fh, np.load(fh, allow_pickle=False) as z:
            return "__meta__" in z.files and json.loads(str(z["__meta__"])).get("format") == FORMAT
    except (*_NPZ_ERRORS, UnknownLogFormat):
        return False


def read_flight_log(path: Path) -> FlightLog:
    """Read a log: a ``.npz``, a log directory, or the chunk directory a crash left (also when
    given the ``flight.npz`` path it would have been exported to). Raises
    :class:`UnknownLogFormat` with the reason when it is none of them or is truncated."""
    path = Path(path)
    kind, where = _locate(path)
    if kind == "chunks":
        return _read_chunks(where)
    try:
        with open(where, "rb") as fh, np.load(fh, allow_pickle=False) as z:  # (see above)
            if "__meta__" not in z.files:
                raise UnknownLogFormat(f"{where}: a zip/npz file but not a vt-offboard flight log")
            meta = json.loads(str(z["__meta__"]))
            cols = {k: np.asarray(z[k], dtype=float) for k in z.files if k != "__meta__"}
    except (zipfile.BadZipFile, EOFError, zlib.error) as exc:
        raise UnknownLogFormat(
            f"{where}: truncated or corrupt (not a complete .npz: {exc}); a flight that crashed "
            f"leaves its rows in {CHUNK_DIR_NAME}/ instead"
        ) from exc
    except (OSError, ValueError, KeyError) as exc:
        raise UnknownLogFormat(f"{where} is not a vt-offboard flight log: {exc}") from exc
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise UnknownLogFormat(f"{where} is not a vt-offboard flight log (format mismatch)")
    meta["log_notes"] = _writer_notes(meta)
    return FlightLog(cols, meta)


def _read_chunks(directory: Path) -> FlightLog:
    try:
        meta = json.loads((directory / "meta.json").read_text(encoding="utf-8"))
        columns = [str(c) for c in meta["columns"]]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise UnknownLogFormat(f"{directory}: unreadable chunk metadata: {exc}") from exc
    if meta.get("format") != FORMAT:
        raise UnknownLogFormat(f"{directory} is not a vt-offboard flight log (format mismatch)")
    parts: list[Array] = []
    bad = 0
    for f in sorted(directory.glob("chunk-*.npy")):
        try:
            a = np.load(f, allow_pickle=False)
        except (OSError, ValueError, EOFError):
            bad += 1
            continue
        if a.ndim != 2 or a.shape[1] != len(columns):
            bad += 1
            continue
        parts.append(np.asarray(a, dtype=float))
    data = np.vstack(parts) if parts else np.empty((0, len(columns)))
    cols = {c: np.ascontiguousarray(data[:, i]) for i, c in enumerate(columns)}
    notes = _writer_notes(meta)
    if not meta.get("complete"):
        flush = meta.get("log_writer", {}).get("flush_s", FLUSH_S)
        notes.insert(
            0,
            f"the flight did not close its log (a crash or a kill): {len(data)} rows recovered "
            f"from {len(parts)} chunks of {directory}; up to the last {flush:g} s are missing",
        )
    if bad:
        notes.append(f"{bad} unreadable chunk files skipped")
    meta = {k: v for k, v in meta.items() if k not in ("columns", "dtype")}
    meta["log_notes"] = notes
    return FlightLog(cols, meta)


def _writer_notes(meta: Mapping[str, Any]) -> list[str]:
    w = meta.get("log_writer")
    if not isinstance(w, dict):
        return []
    notes = []
    if w.get("dropped_rows"):
        notes.append(f"{w['dropped_rows']} rows dropped while flying (the log writer was behind)")
    if w.get("lost_rows"):
        notes.append(f"{w['lost_rows']} rows lost to write errors ({w.get('last_error', '')})")
    return notes
