"""Our own ``flight.mcap`` (:mod:`vt_offboard.viewer.mcap_file`): the flight log's columns read
back exactly from its channels (needs the ``mcap`` package, the live extra)."""

from __future__ import annotations

from pathlib import Path

from vt_offboard.replay.readers.data import FlightData
from vt_offboard.replay.readers.own import _own_data


def read_mcap(path: Path) -> FlightData:
    """Our ``flight.mcap``: the flight log read back from its channels, then as :func:`read_own`
    (an MCAP we did not write: UnknownLogFormat, saying so)."""
    from vt_offboard.viewer.mcap_file import read_flight_mcap  # noqa: PLC0415 (the live extra)

    return _own_data(path, read_flight_mcap(path), "mcap")
