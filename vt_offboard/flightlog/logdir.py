"""Log directories: a flight never overwrites a previous one (:func:`prepare_log_dir`).

When the directory asked for already holds a flight (``flight.npz``, ``flight.tlog`` or
``flight.chunks``), the flight goes to the first of ``DIR-2``, ``DIR-3``, … that holds none. The
directory is claimed (its ``flight.chunks`` created exclusively), and checked writable and with
room for the whole flight before anything is sent; a problem raises :class:`LogDirError`
(exit 2), naming the directory.
"""

from __future__ import annotations

import logging
import os
import shutil
from pathlib import Path

from vt_offboard.errors import LogDirError
from vt_offboard.flightlog.schema import CHUNK_DIR_NAME, FLIGHT_FILES

log = logging.getLogger("vt_offboard.flightlog")

#: bytes of disk a cycle may take: the chunk row and its export (uncompressed, the worst case)
#: plus the .tlog's share (0.7-1.2 kB per cycle measured at 100 Hz: every message in and out)
BYTES_PER_CYCLE = 2 * 8 * 67 + 1500
#: room kept free on top of the estimate (metadata, plots, the file system's own needs)
SPARE_BYTES = 16 << 20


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
