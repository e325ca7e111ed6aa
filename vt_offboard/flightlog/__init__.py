"""The columnar flight log (``flight.npz``: named float64 columns and JSON metadata), one
module per job:

- :mod:`~vt_offboard.flightlog.schema`: the format, the columns (:data:`COLUMNS`, defined
  once) and the log in memory (:class:`FlightLog`);
- :mod:`~vt_offboard.flightlog.logdir`: the log directory of a flight, claimed and checked
  before anything is sent (:func:`prepare_log_dir`);
- :mod:`~vt_offboard.flightlog.writer`: rows from the control loop to disk, off the loop
  (:class:`FlightLogWriter`), and a whole log at once (:func:`write_flight_log`);
- :mod:`~vt_offboard.flightlog.reader`: a log read back, whole or as a crash left it
  (:func:`read_flight_log`).

Every name is re-exported here: ``from vt_offboard.flightlog import ...`` is the one import.
"""

from __future__ import annotations

from vt_offboard.errors import LogDirError, UnknownLogFormat
from vt_offboard.flightlog.logdir import (
    BYTES_PER_CYCLE,
    SPARE_BYTES,
    estimate_log_bytes,
    holds_flight,
    prepare_log_dir,
)
from vt_offboard.flightlog.reader import (
    _locate,
    _read_chunks,
    _writer_notes,
    is_flight_log,
    read_flight_log,
)
from vt_offboard.flightlog.schema import (
    CHUNK_DIR_NAME,
    COLUMNS,
    FLIGHT_FILES,
    FLUSH_S,
    FORMAT,
    NPZ_NAME,
    TLOG_NAME,
    VERSION,
    Array,
    FlightLog,
    _vec,
    chunk_dir_for,
)
from vt_offboard.flightlog.writer import (
    CHUNK_ROWS,
    POLL_S,
    QUEUE_ROWS,
    FlightLogWriter,
    write_flight_log,
)

__all__ = [
    "BYTES_PER_CYCLE",
    "CHUNK_DIR_NAME",
    "CHUNK_ROWS",
    "COLUMNS",
    "FLIGHT_FILES",
    "FLUSH_S",
    "FORMAT",
    "NPZ_NAME",
    "POLL_S",
    "QUEUE_ROWS",
    "SPARE_BYTES",
    "TLOG_NAME",
    "VERSION",
    "Array",
    "FlightLog",
    "FlightLogWriter",
    "LogDirError",
    "UnknownLogFormat",
    "_locate",
    "_read_chunks",
    "_vec",
    "_writer_notes",
    "chunk_dir_for",
    "estimate_log_bytes",
    "holds_flight",
    "is_flight_log",
    "prepare_log_dir",
    "read_flight_log",
    "write_flight_log",
]
