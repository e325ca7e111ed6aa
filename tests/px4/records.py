"""What PX4 and the bridge's tlog recorded, read independently of ``vt_offboard``.

- :func:`read_tlog`: every frame of a ``.tlog`` (pymavlink's reader), with the wall time our
  link stamped on it, who sent it, and the message;
- :class:`Px4Clock`: PX4's time (s since boot) ↔ that wall time, from the ``time_boot_ms`` of
  the messages PX4 sent that the tlog holds. A message reaches us after it was stamped, never
  before, so the *lower envelope* of (wall − t_px4 / rate) is the link's smallest delay: the map
  is that envelope, over a window around the instant asked, with the local rate (PX4's
  simulation speed, which sags under load);
- :func:`px4_timeline` / :func:`px4_commands`: PX4's ULog ``vehicle_status`` (nav_state,
  arming_state, failsafe, each change at its own ``nav_state_timestamp``) and every command
  PX4 received (``vehicle_command``, with its source system).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from pymavlink import mavutil
from pyulog import ULog  # type: ignore[import-untyped]

Array = NDArray[np.float64]

#: vehicle_status.nav_state values (PX4 v1.16 msg/VehicleStatus.msg)
NAV_AUTO_LOITER, NAV_OFFBOARD, NAV_AUTO_LAND = 4, 14, 18
#: vehicle_status.arming_state
ARMING_STANDBY, ARMING_ARMED = 1, 2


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


def px4_heartbeats(frames: list[TlogFrame], px4_system: int) -> list[TlogFrame]:
    """PX4's autopilot HEARTBEATs (component 1) among ``frames``."""
    return [
        f
        for f in frames
        if f.type == "HEARTBEAT" and f.src_system == px4_system and f.src_component == 1
    ]


def sent_by(frames: list[TlogFrame], system: int, types: tuple[str, ...] = ()) -> list[TlogFrame]:
    """Frames ``system`` sent (of ``types``, or every type)."""
    return [f for f in frames if f.src_system == system and (not types or f.type in types)]


class Px4Clock:
    """PX4's time ↔ the tlog's wall time, from PX4's stamped messages in that tlog."""

    def __init__(self, frames: list[TlogFrame], px4_system: int) -> None:
        pairs = [
            (f.msg.time_boot_ms / 1000.0, f.wall_s)
            for f in frames
            if f.src_system == px4_system and hasattr(f.msg, "time_boot_ms")
        ]
        if len(pairs) < 20:
            raise ValueError(f"the tlog holds {len(pairs)} stamped messages from PX4: too few")
        p = np.array(sorted(pairs))
        self.t_px4, self.wall = p[:, 0], p[:, 1]

    def _window(self, t_px4_s: float, half_s: float) -> NDArray[np.bool_]:
        dist = np.abs(self.t_px4 - t_px4_s)
        sel: NDArray[np.bool_] = dist <= half_s
        if sel.sum() < 10:  # sparse (the start of a log): the 10 nearest
            sel = dist <= np.partition(dist, 9)[9]
        return sel

    def rate_at(self, t_px4_s: float, half_s: float = 3.0) -> float:
        """PX4 seconds per wall second around ``t_px4_s`` (its simulation speed)."""
        sel = self._window(t_px4_s, half_s)
        slope = np.polyfit(self.t_px4[sel], self.wall[sel], 1)[0]  # wall s per PX4 s
        return float(1.0 / slope)

    def wall_at(self, t_px4_s: float, half_s: float = 0.5) -> float:
        """The wall time (tlog's clock) of PX4 time ``t_px4_s``: the lower envelope."""
        r = self.rate_at(t_px4_s)
        sel = self._window(t_px4_s, half_s)
        offset = float(np.min(self.wall[sel] - self.t_px4[sel] / r))
        return offset + t_px4_s / r

    def px4_at(self, wall_s: float) -> float:
        """The PX4 time of tlog wall time ``wall_s`` (the inverse of :meth:`wall_at`)."""
        t = float(np.interp(wall_s, self.wall, self.t_px4))  # a first guess, late by the delay
        for _ in range(3):
            t += (wall_s - self.wall_at(t)) * self.rate_at(t)
        return t


@dataclass(frozen=True)
class StatusChange:
    """One logged vehicle_status state: from when (PX4 s), nav_state, arming_state, failsafe."""

    t_s: float
    nav_state: int
    arming_state: int
    failsafe: bool


def _topic(ulog: ULog, name: str) -> dict[str, Array] | None:
    for d in ulog.data_list:
        if d.name == name and d.multi_id == 0:
            return d.data  # type: ignore[no-any-return]
    return None


def px4_timeline(ulog: ULog) -> list[StatusChange]:
    """vehicle_status as a list of distinct states, each from the time PX4 entered it.

    The nav_state's own ``nav_state_timestamp`` dates a mode change (the sample's timestamp
    can be later: the logger takes vehicle_status at its own interval); an arming or failsafe
    change without a new mode is dated by the sample."""
    st = _topic(ulog, "vehicle_status")
    if st is None:
        raise KeyError("vehicle_status not in the ULog")
    out: list[StatusChange] = []
    for i in range(len(st["timestamp"])):
        nav, arm, fs = int(st["nav_state"][i]), int(st["arming_state"][i]), bool(st["failsafe"][i])
        if out and (out[-1].nav_state, out[-1].arming_state, out[-1].failsafe) == (nav, arm, fs):
            continue
        t = float(st["timestamp"][i]) * 1e-6
        if "nav_state_timestamp" in st and (not out or out[-1].nav_state != nav):
            t = min(t, float(st["nav_state_timestamp"][i]) * 1e-6)
        out.append(StatusChange(t, nav, arm, fs))
    return out


@dataclass(frozen=True)
class Px4Command:
    """One command PX4 received (its ULog ``vehicle_command``)."""

    t_s: float
    command: int
    source_system: int
    params: tuple[float, ...]


def px4_commands(ulog: ULog) -> list[Px4Command]:
    """Every ``vehicle_command`` in the ULog, in time order (external and internal)."""
    vc = _topic(ulog, "vehicle_command")
    if vc is None:
        return []
    return [
        Px4Command(
            float(vc["timestamp"][i]) * 1e-6,
            int(vc["command"][i]),
            int(vc["source_system"][i]),
            tuple(float(vc[f"param{k}"][i]) for k in range(1, 8)),
        )
        for i in range(len(vc["timestamp"]))
    ]


def topic(ulog: ULog, name: str) -> dict[str, Array]:
    """A topic's columns (instance 0); KeyError naming it when the ULog lacks it."""
    d = _topic(ulog, name)
    if d is None:
        raise KeyError(f"{name} not in the ULog")
    return d
