"""``flight.mcap``: the flight log as Foxglove channels, written beside ``flight.npz``.

Written once, at the end of a flight, from the exported flight log (off the control loop by
construction: the loop has ended), by ``foxglove-sdk``'s MCAP writer (zstd chunks, with an index
and statistics), to a temporary name renamed into place: the file is whole or absent. The
channels are :mod:`vt_offboard.viewer.channels`'; the flight log's metadata rides along as the
MCAP metadata record ``vt-offboard`` (JSON), so ``replay`` rebuilds the exact law from the MCAP
as from the ``.npz``. :func:`read_flight_mcap` reads the columns back (``mcap`` only).
"""

from __future__ import annotations

import bisect
import json
import logging
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from vt_offboard.errors import UnknownLogFormat
from vt_offboard.flightlog import COLUMNS, FlightLog, _writer_notes
from vt_offboard.viewer import require
from vt_offboard.viewer.channels import JSON_TOPICS, META_RECORD, FlightChannels

log = logging.getLogger("vt_offboard.viewer")
MCAP_NAME = "flight.mcap"
#: the first bytes of every MCAP file (its magic: 0x89, "MCAP", the major version "0", CR LF)
MCAP_MAGIC = b"\x89MCAP0\r\n"


def reasons_by_row(lg: FlightLog) -> list[str]:
    """The supervisor's reason of each row, from ``meta["decisions"]`` (``[wall_s, reason]`` at
    each change, recorded by :class:`~vt_offboard.recorder.FlightRecorder`); "" without it."""
    n = len(lg)
    decisions = lg.meta.get("decisions")
    if not isinstance(decisions, list) or not decisions or "wall_s" not in lg.columns:
        return [""] * n
    walls = [float(d[0]) for d in decisions]
    texts = [str(d[1]) for d in decisions]
    out = []
    for w in lg.columns["wall_s"].tolist():
        k = bisect.bisect_right(walls, w) - 1
        out.append(texts[k] if k >= 0 else "")
    return out


def write_flight_mcap(lg: FlightLog, path: Path) -> Path:
    """Write ``lg`` as ``path`` (``DIR/flight.mcap``), atomically; MissingExtra (a ConfigError)
    without ``foxglove-sdk``. Returns ``path``."""
    fg = require("foxglove", f"writing {MCAP_NAME}")
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    ctx = fg.Context()
    writer = fg.open_mcap(tmp, allow_overwrite=True, context=ctx)
    try:
        meta = {k: v for k, v in lg.meta.items() if k != "log_notes"}
        channels = FlightChannels(ctx, meta)
        nan = np.full(len(lg), math.nan)
        data = np.column_stack([lg.columns.get(c, nan) for c in COLUMNS]) if len(lg) else None
        if data is not None:
            for row, reason in zip(data.tolist(), reasons_by_row(lg), strict=True):
                channels.publish(row, reason)
            channels.flush()
        writer.write_metadata(META_RECORD, {"meta": json.dumps(meta, default=str)})
        writer.close()
        os.replace(tmp, path)
    except BaseException:
        writer.close()
        tmp.unlink(missing_ok=True)
        raise
    return path


def is_mcap(path: Path) -> bool:
    """Whether ``path`` starts with the MCAP magic."""
    try:
        with open(path, "rb") as fh:
            return fh.read(len(MCAP_MAGIC)) == MCAP_MAGIC
    except OSError:
        return False


def read_flight_mcap(path: Path) -> FlightLog:
    """The flight log inside one of our MCAP files: every column, exactly, and the metadata.
    UnknownLogFormat for an MCAP we did not write, or one that cannot be read."""
    reader_mod = require("mcap.reader", "reading an MCAP file")
    path = Path(path)
    by_topic = {s.topic: s for s in JSON_TOPICS}
    values: dict[str, list[float]] = {
        c: [] for s in JSON_TOPICS for f in s.fields for c in f.columns
    }
    counts = dict.fromkeys(by_topic, 0)
    meta: dict[str, Any] | None = None
    try:
        with open(path, "rb") as fh:
            reader = reader_mod.make_reader(fh)
            for rec in reader.iter_metadata():
                if rec.name == META_RECORD:
                    meta = json.loads(rec.metadata["meta"])
            if meta is None:
                raise UnknownLogFormat(
                    f"{path}: an MCAP file, but not one vt-offboard wrote (no '{META_RECORD}' "
                    "metadata record): replay reads its own MCAP files"
                )
            # file order (the order written, one message per row per topic), not log-time order:
            # rows with the same autopilot time keep their order
            for _, channel, message in reader.iter_messages(
                topics=list(by_topic), log_time_order=False
            ):
                spec = by_topic[channel.topic]
                obj = json.loads(message.data)
                counts[channel.topic] += 1
                for f in spec.fields:
                    v = obj.get(f.key)
                    if len(f.columns) == 1:
                        values[f.columns[0]].append(math.nan if v is None else float(v))
                    else:
                        vs = v if isinstance(v, list) else [None] * len(f.columns)
                        for c, x in zip(f.columns, vs, strict=True):
                            values[c].append(math.nan if x is None else float(x))
    except UnknownLogFormat:
        raise
    except Exception as exc:  # the mcap package raises its own errors, and JSON's, struct's …
        raise UnknownLogFormat(f"{path}: not a readable MCAP file ({exc!r})") from exc
    n = min(counts.values())
    notes = _writer_notes(meta)
    if max(counts.values()) != n:
        notes.append(f"{path.name}: topics hold different message counts {counts}: cut to {n}")
    cols = {c: np.asarray(v[:n], dtype=float) for c, v in values.items()}
    meta["log_notes"] = notes
    return FlightLog(cols, meta)
