"""The flight log's reader: a ``.npz``, a log directory, or the chunks a crash left
(:mod:`vt_offboard.flightlog.schema`), with notes on what the writer lost."""

from __future__ import annotations

import json
import zipfile
import zlib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from vt_offboard.errors import UnknownLogFormat
from vt_offboard.flightlog.schema import (
    CHUNK_DIR_NAME,
    FLUSH_S,
    FORMAT,
    NPZ_NAME,
    Array,
    FlightLog,
    chunk_dir_for,
)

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
