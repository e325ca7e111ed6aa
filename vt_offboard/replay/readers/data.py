"""A recorded flight in one form (:class:`FlightData`: topics of NED/FRD samples in seconds),
what every reader of :mod:`vt_offboard.replay.readers` returns."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from vt_offboard.flightlog import FlightLog

Array = NDArray[np.float64]


@dataclass
class Topic:
    """One signal group: ``t_s`` (N,) and named columns (N,) or (N, k)."""

    t_s: Array
    cols: dict[str, Array]

    def __len__(self) -> int:
        return len(self.t_s)


@dataclass
class FlightData:
    """A recorded flight in one form. Frames: NED (world), FRD (body); times in seconds."""

    fmt: str
    path: Path
    attitude: Topic | None = None  # q_wxyz (N, 4)
    rates: Topic | None = None  # rates_frd (N, 3)
    position: Topic | None = None  # position_ned, velocity_ned (N, 3)
    setpoint: Topic | None = None  # position_ned (N, 3), optional velocity_ned / accel_ned
    command: Topic | None = None  # rates_frd (N, 3), thrust (N,) as sent/recorded
    modes: list[tuple[float, str]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    own: FlightLog | None = None


def _segments_from_values(
    t: Array, values: Array, names: dict[int, str]
) -> list[tuple[float, str]]:
    out: list[tuple[float, str]] = []
    last = None
    for ti, v in zip(t, values, strict=True):
        if not np.isfinite(v):
            continue
        name = names.get(int(v), str(int(v)))
        if name != last:
            out.append((float(ti), name))
            last = name
    return out
