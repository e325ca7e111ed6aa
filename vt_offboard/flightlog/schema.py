"""The columnar flight log's schema: named float64 columns plus JSON metadata.

A log is one compressed ``.npz`` (``flight.npz``: numpy writes and reads it with no extra
dependency, it is columnar, one array per signal as pyulog keeps a ULog, and loads a long flight
in milliseconds; the metadata rides along as the JSON string ``__meta__`` so a replay can
rebuild the exact law) or, while flying or after a crash, a chunk directory ``flight.chunks/``
holding

- ``meta.json``: the metadata (``format``, ``version``, ``layout: "chunks"``, ``columns``,
  ``complete``, ``log_writer`` counters, and the flight's settings), rewritten atomically
  (temporary file + rename) whenever it changes;
- ``chunk-000000.npy``, ``chunk-000001.npy``, …: ``(rows, len(columns))`` float64 arrays of
  consecutive rows, each written to a temporary name, fsynced and renamed: a chunk is whole or
  absent, and at most the last :data:`FLUSH_S` of rows are not yet in one.

Written by :mod:`vt_offboard.flightlog.writer`, read by :mod:`vt_offboard.flightlog.reader`.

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
``w_hat_x`` …       the disturbance observer's ``ŵ`` in ``g`` (m/s², ENU; 0 with it off)
``action``          0 fly (law), 1 fallback (level, hover thrust), 2 land commanded, 3 hand-over
                    (level, hover thrust, until the autopilot confirms the mode handed to)
``armed``, ``custom_mode``  from the last HEARTBEAT
==================  ==========================================================================
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
FORMAT = "vt-offboard-flightlog"
VERSION = 2  # 2: the chunk directory and the writer's counters (readers take 1 and 2)
NPZ_NAME = "flight.npz"
TLOG_NAME = "flight.tlog"
CHUNK_DIR_NAME = "flight.chunks"
#: the files whose presence means a directory holds a flight (or an attempt at one)
FLIGHT_FILES = (NPZ_NAME, TLOG_NAME, CHUNK_DIR_NAME)
#: a chunk is written at most this long (s) after its first row: what a crash may lose
FLUSH_S = 1.0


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
        *_vec("w_hat"),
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


def chunk_dir_for(npz_path: Path) -> Path:
    """The chunk directory that goes with an export path (``flight.npz`` → ``flight.chunks``)."""
    npz_path = Path(npz_path)
    return npz_path.with_name(npz_path.stem + ".chunks")
