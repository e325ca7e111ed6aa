"""The columnar flight log: one ``.npz`` file of named float64 columns plus JSON metadata.

Why ``.npz``: numpy writes and reads it with no extra dependency, it is columnar (one array per
signal, as pyulog keeps a ULog), compressed, and loads a long flight in milliseconds; the
metadata (controller settings, trajectory, anchor, autopilot) rides along as a JSON string so a
replay can rebuild the exact law. Written atomically (temporary file + rename) at checkpoints and
at the end, so a crash loses at most one checkpoint interval.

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
``action``          0 fly (law), 1 fallback (level, hover thrust), 2 land commanded
``armed``, ``custom_mode``  from the last HEARTBEAT
==================  ==========================================================================
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vt_offboard.errors import UnknownLogFormat

Array = NDArray[np.float64]
FORMAT = "vt-offboard-flightlog"
VERSION = 1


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
        "action",
        "armed",
        "custom_mode",
    ]
)


@dataclass
class FlightLog:
    """A flight log in memory: columns by name, and the metadata."""

    columns: dict[str, Array]
    meta: dict[str, Any]

    def __len__(self) -> int:
        return len(self.columns["t_s"]) if "t_s" in self.columns else 0

    def vec(self, name: str) -> Array:
        """An (N, 3) array of ``name_x, name_y, name_z``."""
        return np.column_stack([self.columns[c] for c in _vec(name)])


class FlightLogWriter:
    """Accumulates rows and writes the ``.npz`` atomically on :meth:`save`."""

    def __init__(self, path: Path, meta: Mapping[str, Any]) -> None:
        self.path = Path(path)
        self.meta = dict(meta)
        self._rows: list[list[float]] = []
        self._index = {c: i for i, c in enumerate(COLUMNS)}

    def append(self, values: Mapping[str, float | Iterable[float]]) -> None:
        """One row; vector values fill ``name_x/_y/_z``; missing columns are NaN."""
        row = [np.nan] * len(COLUMNS)
        for key, val in values.items():
            if key in self._index:
                row[self._index[key]] = float(val)  # type: ignore[arg-type]
            elif isinstance(val, Iterable):
                for c, x in zip(_vec(key), val, strict=True):
                    row[self._index[c]] = float(x)
            else:
                raise KeyError(f"unknown flight-log column {key!r}")
        self._rows.append(row)

    def save(self) -> Path:
        """Write (or rewrite) the file atomically; returns its path."""
        data = np.array(self._rows, dtype=float).reshape(-1, len(COLUMNS))
        cols = {c: data[:, i] for i, c in enumerate(COLUMNS)}
        meta = {"format": FORMAT, "version": VERSION, **self.meta}
        tmp = self.path.with_suffix(".tmp.npz")
        np.savez_compressed(tmp, __meta__=np.array(json.dumps(meta, default=str)), **cols)  # type: ignore[arg-type]
        os.replace(tmp, self.path)
        return self.path


def write_flight_log(path: Path, columns: Mapping[str, Array], meta: Mapping[str, Any]) -> Path:
    """Write a whole log at once (e.g. from ``simulate``)."""
    meta = {"format": FORMAT, "version": VERSION, **meta}
    np.savez_compressed(
        path,
        __meta__=np.array(json.dumps(meta, default=str)),
        **{k: np.asarray(v, float) for k, v in columns.items()},  # type: ignore[arg-type]
    )
    return Path(path)


def is_flight_log(path: Path) -> bool:
    """Whether ``path`` is one of our logs (checked from the content: a zip with ``__meta__``)."""
    try:
        with np.load(path, allow_pickle=False) as z:
            return "__meta__" in z.files and json.loads(str(z["__meta__"])).get("format") == FORMAT
    except (OSError, ValueError, KeyError, json.JSONDecodeError):
        return False


def read_flight_log(path: Path) -> FlightLog:
    """Read a log; raises :class:`UnknownLogFormat` when it is not one."""
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["__meta__"]))
            cols = {k: np.asarray(z[k], dtype=float) for k in z.files if k != "__meta__"}
    except (OSError, ValueError, KeyError, json.JSONDecodeError) as exc:
        raise UnknownLogFormat(f"{path} is not a vt-offboard flight log: {exc}") from exc
    if meta.get("format") != FORMAT:
        raise UnknownLogFormat(
            f"{path} is not a vt-offboard flight log (format {meta.get('format')!r})"
        )
    return FlightLog(cols, meta)
