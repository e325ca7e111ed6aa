"""What a flight's ``.tlog`` recorded, read independently of ``vt_offboard``.

- :func:`read_tlog`: every frame (pymavlink's reader), with the wall time our link stamped on
  it, who sent it, and the message;
- :class:`BootClock`: an autopilot's time (s since boot) ↔ that wall time, from the
  ``time_boot_ms`` of the messages the autopilot sent that the tlog holds. A message reaches us
  after it was stamped, never before, so the *lower envelope* of (wall − t_boot / rate) is the
  link's smallest delay: the map is that envelope, over a window around the instant asked, with
  the local rate (the simulation's speed, which sags under load).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from pymavlink import mavutil


@dataclass(frozen=True)
class TlogFrame:
    """One frame of a tlog: when our link stamped it (UNIX s), its sender, its message."""

    wall_s: float
    src_system: int
    src_component: int
    type: str
    msg: Any


def read_tlog(path: Path) -> list[TlogFrame]:
    """Every decodable frame of ``path``, in file order (pymavlink's tlog reader)."""
    log = mavutil.mavlink_connection(str(path))
    out: list[TlogFrame] = []
    try:
        while (m := log.recv_match()) is not None:
            if m.get_type() == "BAD_DATA":
                continue
            out.append(
                TlogFrame(
                    float(m._timestamp),
                    int(m.get_srcSystem()),
                    int(m.get_srcComponent()),
                    m.get_type(),
                    m,
                )
            )
    finally:
        log.close()
    return out


def sent_by(frames: list[TlogFrame], system: int, types: tuple[str, ...] = ()) -> list[TlogFrame]:
    """Frames ``system`` sent (of ``types``, or every type)."""
    return [f for f in frames if f.src_system == system and (not types or f.type in types)]


def autopilot_heartbeats(frames: list[TlogFrame], system: int) -> list[TlogFrame]:
    """The HEARTBEATs of ``system``'s autopilot (component 1) among ``frames``."""
    return [
        f
        for f in frames
        if f.type == "HEARTBEAT" and f.src_system == system and f.src_component == 1
    ]


class BootClock:
    """An autopilot's time since boot ↔ the tlog's wall time, from the stamped messages
    (``time_boot_ms``) system ``system`` sent in that tlog."""

    def __init__(self, frames: list[TlogFrame], system: int) -> None:
        pairs = [
            (f.msg.time_boot_ms / 1000.0, f.wall_s)
            for f in frames
            if f.src_system == system and hasattr(f.msg, "time_boot_ms")
        ]
        if len(pairs) < 20:
            raise ValueError(
                f"the tlog holds {len(pairs)} stamped messages from system {system}: too few"
            )
        p = np.array(sorted(pairs))
        self.t_boot, self.wall = p[:, 0], p[:, 1]

    def _window(self, t_boot_s: float, half_s: float) -> NDArray[np.bool_]:
        dist = np.abs(self.t_boot - t_boot_s)
        sel: NDArray[np.bool_] = dist <= half_s
        if sel.sum() < 10:  # sparse (the start of a log): the 10 nearest
            sel = dist <= np.partition(dist, 9)[9]
        return sel

    def rate_at(self, t_boot_s: float, half_s: float = 3.0) -> float:
        """Autopilot seconds per wall second around ``t_boot_s`` (the simulation's speed)."""
        sel = self._window(t_boot_s, half_s)
        slope = np.polyfit(self.t_boot[sel], self.wall[sel], 1)[0]  # wall s per autopilot s
        return float(1.0 / slope)

    def wall_at(self, t_boot_s: float, half_s: float = 0.5) -> float:
        """The wall time (tlog's clock) of autopilot time ``t_boot_s``: the lower envelope."""
        r = self.rate_at(t_boot_s)
        sel = self._window(t_boot_s, half_s)
        offset = float(np.min(self.wall[sel] - self.t_boot[sel] / r))
        return offset + t_boot_s / r

    def boot_at(self, wall_s: float) -> float:
        """The autopilot time of tlog wall time ``wall_s`` (the inverse of :meth:`wall_at`)."""
        t = float(np.interp(wall_s, self.wall, self.t_boot))  # a first guess, late by the delay
        for _ in range(3):
            t += (wall_s - self.wall_at(t)) * self.rate_at(t)
        return t
