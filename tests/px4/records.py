"""What PX4 recorded, read independently of ``vt_offboard``: :func:`px4_timeline` /
:func:`px4_commands`, PX4's ULog ``vehicle_status`` (nav_state, arming_state, failsafe, each
change at its own ``nav_state_timestamp``) and every command PX4 received (``vehicle_command``,
with its source system). The tlog side (the frames our link recorded, PX4's clock in them) is
every autopilot's: :mod:`tests.peers.tlog`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from pyulog import ULog  # type: ignore[import-untyped]

Array = NDArray[np.float64]

#: vehicle_status.nav_state values (PX4 v1.16 msg/VehicleStatus.msg)
NAV_AUTO_LOITER, NAV_OFFBOARD, NAV_AUTO_LAND = 4, 14, 18
#: vehicle_status.arming_state
ARMING_STANDBY, ARMING_ARMED = 1, 2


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
