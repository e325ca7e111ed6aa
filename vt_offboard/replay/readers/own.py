"""Our own flight log (``flight.npz``, a log directory or the chunks a crash left:
:mod:`vt_offboard.flightlog`) as a :class:`~vt_offboard.replay.readers.data.FlightData`."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vt_offboard.errors import UnknownLogFormat
from vt_offboard.flightlog import FlightLog, read_flight_log
from vt_offboard.replay.readers.data import FlightData, Topic, _segments_from_values


def read_own(path: Path) -> FlightData:
    """Our flight logs (``fly``, ``demo``, ``simulate``)."""
    return _own_data(path, read_flight_log(path), "own")


def _own_data(path: Path, lg: FlightLog, fmt: str) -> FlightData:
    c = lg.columns
    d = FlightData(fmt, path, own=lg)
    d.notes.extend(lg.meta.get("log_notes", []))
    if "t_s" not in c:
        raise UnknownLogFormat(f"{path}: a vt-offboard log without its time column t_s")
    t = c["t_s"]
    if "qw" in c and np.isfinite(c["qw"]).any():
        d.attitude = Topic(t, {"q_wxyz": np.column_stack([c["qw"], c["qx"], c["qy"], c["qz"]])})
        d.rates = Topic(
            t, {"rates_frd": np.column_stack([c["rollspeed"], c["pitchspeed"], c["yawspeed"]])}
        )
        d.position = Topic(
            t,
            {
                "position_ned": np.column_stack([c["x_ned"], c["y_ned"], c["z_ned"]]),
                "velocity_ned": np.column_stack([c["vx_ned"], c["vy_ned"], c["vz_ned"]]),
            },
        )
    else:
        d.notes.append("simulated run: the paper-frame state is taken from the log directly")
    if "thrust_norm" in c and np.isfinite(c["thrust_norm"]).any():
        d.command = Topic(t, {"rates_frd": lg.vec("rate_cmd"), "thrust": c["thrust_norm"]})
    if "custom_mode" in c:
        d.modes = _segments_from_values(
            t, c["action"], {0: "law", 1: "fallback", 2: "land", 3: "handover"}
        )
    return d
