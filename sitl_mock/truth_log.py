"""The truth log: the mock's ground truth as CSV (NED/FRD, SI), one row every 50 Hz of
simulated time, for tests and benchmarks that judge a flight by what really happened."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

from sitl_mock.autopilot import Autopilot

#: The truth log's columns (NED/FRD, SI), one row every 50 Hz of simulated time.
TRUTH_COLUMNS = (
    "t_s",
    "x_ned",
    "y_ned",
    "z_ned",
    "vx_ned",
    "vy_ned",
    "vz_ned",
    "qw",
    "qx",
    "qy",
    "qz",
    "p_frd",
    "q_frd",
    "r_frd",
    "armed",
    "custom_mode",
    "on_ground",
)

#: the log's rate (Hz of simulated time)
TRUTH_RATE_HZ = 50


class TruthLog:
    """One CSV file of :data:`TRUTH_COLUMNS`, opened with its header, one row per
    :meth:`write`."""

    def __init__(self, path: Path) -> None:
        self._fh = open(path, "w", newline="", encoding="utf-8")  # noqa: SIM115 (closed in close)
        self._csv: Any = csv.writer(self._fh)
        self._csv.writerow(TRUTH_COLUMNS)

    def write(self, ap: Autopilot) -> None:
        """The autopilot's true state now: one row."""
        s = ap.state
        self._csv.writerow(
            [
                f"{ap.t_s:.4f}",
                *s.position_ned,
                *s.velocity_ned,
                *s.q_wxyz,
                *s.rates_frd,
                int(ap.armed),
                ap.mode.custom_mode,
                int(s.on_ground),
            ]
        )

    def close(self) -> None:
        """Flush and close the file."""
        self._fh.close()
