"""The Foxglove channels' times never go back, though the autopilot's clock may (a free-running
flight's rows step back a few ms now and then): a live viewer takes an earlier message as a seek
back and clears what it drew. Read back with the ``mcap`` package's reader, in file order."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("foxglove")
pytest.importorskip("mcap")

from mcap.reader import make_reader

from vt_offboard.flightlog import COLUMNS, FlightLog
from vt_offboard.viewer.mcap_file import write_flight_mcap


def test_log_times_never_decrease_and_the_messages_keep_the_autopilots_t_s(
    tmp_path: Path,
) -> None:
    # 100 Hz with two steps back (3 ms and 1 ms), as a free-running demo flight logged them
    t_s = 5.0 + 0.01 * np.arange(40)
    t_s[10] = t_s[9] - 0.003
    t_s[25] = t_s[24] - 0.001
    n = len(t_s)
    cols = {c: np.full(n, math.nan) for c in COLUMNS}
    cols["t_s"] = t_s
    for c in ("x_ned", "y_ned", "z_ned", "qx", "qy", "qz"):
        cols[c] = np.zeros(n)
    cols["qw"] = np.ones(n)
    path = write_flight_mcap(FlightLog(columns=cols, meta={}), tmp_path / "flight.mcap")

    # what each row's log time must be, worked out apart from the writer: the running maximum
    held_ns = [round(max(t_s[: i + 1]) * 1e9) for i in range(n)]
    log_times: dict[str, list[int]] = {}
    telemetry_t_s: list[float] = []
    with open(path, "rb") as fh:
        for _schema, channel, message in make_reader(fh).iter_messages(log_time_order=False):
            log_times.setdefault(channel.topic, []).append(message.log_time)
            if channel.topic == "/vehicle/telemetry":
                telemetry_t_s.append(json.loads(message.data)["t_s"])
    for topic, times in log_times.items():
        assert all(b >= a for a, b in itertools.pairwise(times)), topic
    assert log_times["/vehicle/telemetry"] == held_ns
    assert log_times["/tf"] == held_ns
    assert telemetry_t_s == t_s.tolist()  # the raw clock, steps back included
