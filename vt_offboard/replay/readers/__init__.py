"""Readers of recorded flights into one columnar form (:class:`FlightData`), NED/FRD, seconds:
the dispatch (:func:`detect_format`, :func:`read_log`), and one module per format.

Formats, detected from the content (not the suffix): our flight log (``.npz`` with ``__meta__``,
:mod:`~vt_offboard.replay.readers.own`), MAVLink telemetry logs (``.tlog``: 8-byte big-endian
UNIX µs, then a MAVLink frame, :mod:`~vt_offboard.replay.readers.tlog`), PX4 ULog (magic
``ULog``, :mod:`~vt_offboard.replay.readers.ulog`) through pyulog, ArduPilot dataflash
(``.bin``: ``0xA3 0x95`` headers, :mod:`~vt_offboard.replay.readers.dataflash`) through
pymavlink's DFReader, and our own ``flight.mcap`` (magic ``\x89MCAP0\r\n``: the flight log's
columns, read back exactly from its channels, :mod:`~vt_offboard.replay.readers.mcap`; needs
the ``mcap`` package). What they share: :mod:`~vt_offboard.replay.readers.data` (the form) and
:mod:`~vt_offboard.replay.readers.rows` (the rows read through pymavlink). A missing topic
leaves its field None and a note; a corrupt or truncated file gives what could be read, with a
note; anything else raises :class:`UnknownLogFormat`. Every reader's name is re-exported here.
"""

from __future__ import annotations

import logging
from pathlib import Path

from vt_offboard.errors import UnknownLogFormat
from vt_offboard.flightlog import is_flight_log
from vt_offboard.replay.readers.data import Array, FlightData, Topic
from vt_offboard.replay.readers.dataflash import read_bin
from vt_offboard.replay.readers.mcap import read_mcap
from vt_offboard.replay.readers.own import read_own
from vt_offboard.replay.readers.rows import Reading
from vt_offboard.replay.readers.tlog import read_tlog
from vt_offboard.replay.readers.ulog import read_ulog

__all__ = [
    "Array",
    "FlightData",
    "Topic",
    "UnknownLogFormat",
    "detect_format",
    "read_bin",
    "read_log",
    "read_mcap",
    "read_own",
    "read_tlog",
    "read_ulog",
]

log = logging.getLogger("vt_offboard.replay")


def detect_format(path: Path) -> str:
    """``own``, ``mcap``, ``tlog``, ``ulog`` or ``bin`` from the first bytes; UnknownLogFormat
    otherwise. A directory (or a ``flight.npz`` that a crash never wrote) is ours when it holds
    our chunks."""
    if path.is_dir() or not path.exists():
        if is_flight_log(path):
            return "own"
        if path.is_dir():
            raise UnknownLogFormat(f"{path}: a directory without a vt-offboard flight log")
    try:
        with open(path, "rb") as fh:
            head = fh.read(64)
    except OSError as exc:
        raise UnknownLogFormat(f"cannot read {path}: {exc}") from exc
    if head.startswith(b"ULog"):
        return "ulog"
    if head.startswith(b"\x89MCAP0\r\n"):  # the MCAP magic (vt_offboard.viewer.mcap_file)
        return "mcap"
    if head.startswith(b"PK\x03\x04"):
        return "own"  # the reader says why when it is not one of ours (or truncated)
    if len(head) >= 3 and head[0] == 0xA3 and head[1] == 0x95:
        return "bin"
    if len(head) >= 9 and head[8] in (0xFD, 0xFE):
        t_us = int.from_bytes(head[:8], "big")
        if 946_684_800_000_000 < t_us < 4_102_444_800_000_000:  # a plausible UNIX time (2000–2100)
            return "tlog"
    raise UnknownLogFormat(
        f"{path}: not a known log format (expected a vt-offboard .npz or .mcap, a MAVLink .tlog, "
        "a PX4 .ulg or an ArduPilot .bin)"
    )


def read_log(path: Path, show: Reading | None = None) -> FlightData:
    """Read any supported log; ``show`` hears the fraction read of a MAVLink log (.tlog, .bin:
    the slow ones), now and then."""
    fmt = detect_format(path)
    if fmt == "tlog":
        data = read_tlog(path, show)
    elif fmt == "bin":
        data = read_bin(path, show)
    else:
        data = {"own": read_own, "mcap": read_mcap, "ulog": read_ulog}[fmt](path)
    for name in ("attitude", "rates", "position"):
        if getattr(data, name) is None:
            data.notes.append(
                f"no {name} samples: the parts of the report that need them are skipped"
            )
    return data
