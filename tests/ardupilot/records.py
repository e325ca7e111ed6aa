"""What ArduCopter's dataflash log recorded, read independently of ``vt_offboard``.

:func:`read_dataflash` parses a ``.BIN`` once with pymavlink's DFReader (the reader ArduPilot's own
tools use) into numpy columns per message type, the way pyulog holds a ULog. The messages the
tests judge by (ArduCopter 4.7-dev, ``LOG_DISARMED 0``: logged from arming; every ``TimeUS`` on the
clock of ``time_boot_ms``):

- ``MODE`` (ModeNum, Rsn) and ``ARM`` (ArmState): what mode the vehicle was in, and when armed;
- ``MAVC``: every COMMAND_LONG/INT ArduCopter acted on, with its source system (``SS``) and result;
- ``GUIA``: every SET_ATTITUDE_TARGET GUIDED took (Type 6 = its attitude/rate sub-mode; rates in
  deg/s, Thrust);
- ``XKF1`` (core ``C`` 0): EKF3's position in its origin's NED frame, what LOCAL_POSITION_NED
  carries (README: equal to the mm), 10 Hz;
- ``SIM2``: the simulator's truth, NED from the home point, 400 Hz; ``SIM``: its attitude
  (Roll, Pitch, deg), 10 Hz;
- ``CTUN``: ThI (the throttle in), ThO (out, after angle boost), ThH (hover throttle learnt);
- ``PARM``: parameter values at the start of a log and on change.

The tlog side (the frames our link recorded, and the map from ArduPilot's ``time_boot_ms`` to
the tlog's wall clock) is every autopilot's: :mod:`tests.peers.tlog`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from pymavlink import mavutil

Array = NDArray[np.float64]

#: the message types and fields the tests read
FIELDS: dict[str, tuple[str, ...]] = {
    "MODE": ("ModeNum", "Rsn"),
    "ARM": ("ArmState",),
    "MAVC": ("SS", "SC", "Cmd", "P1", "P2", "Res"),
    "GUIA": ("Type", "RollRt", "PitchRt", "YawRt", "Thrust"),
    "XKF1": ("C", "PN", "PE", "PD"),
    "SIM2": ("PN", "PE", "PD", "VN", "VE", "VD"),
    "SIM": ("Roll", "Pitch"),
    "CTUN": ("ThI", "ThO", "ThH"),
}


@dataclass(frozen=True)
class Dataflash:
    """One dataflash log: columns per message type (``t_s`` = TimeUS / 1e6 in every one) and the
    PARM values in log order (ArduPilot seconds, name, value)."""

    path: Path
    columns: dict[str, dict[str, Array]]
    params: list[tuple[float, str, float]]

    def msg(self, kind: str, t0_s: float = -np.inf, t1_s: float = np.inf) -> dict[str, Array]:
        """The columns of ``kind`` with ``t0_s <= t_s <= t1_s`` (empty columns when none)."""
        cols = self.columns[kind]
        sel = (cols["t_s"] >= t0_s) & (cols["t_s"] <= t1_s)
        return {k: v[sel] for k, v in cols.items()}

    def param(self, name: str, before_s: float = np.inf) -> float | None:
        """The last logged value of parameter ``name`` at or before ``before_s`` (None: never)."""
        vals = [v for t, n, v in self.params if n == name and t <= before_s]
        return vals[-1] if vals else None

    def modes(self, t0_s: float = -np.inf, t1_s: float = np.inf) -> list[tuple[float, int]]:
        """(ArduPilot s, ModeNum) of each MODE message in the window, with repeats of the same
        mode (ArduPilot writes the mode again at the start of a log) dropped."""
        m = self.msg("MODE", t0_s, t1_s)
        out: list[tuple[float, int]] = []
        for t, n in zip(m["t_s"], m["ModeNum"], strict=True):
            if not out or out[-1][1] != int(n):
                out.append((float(t), int(n)))
        return out

    def modes_at(self, t_s: Array, same_tick: Literal["after", "before"] = "after") -> Array:
        """The mode in force at each of ``t_s`` (the last MODE message at or before it; -1
        before the first). In SITL every record of one scheduler tick carries that tick's time,
        so a record stamped exactly at a mode change may have come before it in the tick:
        ``same_tick="before"`` gives such a record the mode before the change."""
        m = self.columns["MODE"]
        side: Literal["left", "right"] = "left" if same_tick == "before" else "right"
        i = np.searchsorted(m["t_s"], t_s, side=side) - 1
        out: Array = np.where(i >= 0, m["ModeNum"][np.maximum(i, 0)], -1.0)
        return out


def read_dataflash(path: Path) -> Dataflash:
    """Parse ``path`` (pymavlink's DFReader) into :class:`Dataflash`."""
    rows: dict[str, list[tuple[float, ...]]] = {k: [] for k in FIELDS}
    params: list[tuple[float, str, float]] = []
    log = mavutil.mavlink_connection(str(path))
    try:
        while (m := log.recv_match(type=[*FIELDS, "PARM"])) is not None:
            kind = m.get_type()
            t = m.TimeUS * 1e-6
            if kind == "PARM":
                params.append((t, str(m.Name), float(m.Value)))
            else:
                rows[kind].append((t, *(float(getattr(m, f)) for f in FIELDS[kind])))
    finally:
        log.close()
    columns: dict[str, dict[str, Array]] = {}
    for kind, names in FIELDS.items():
        a = np.array(rows[kind], dtype=float).reshape(-1, len(names) + 1)
        columns[kind] = {"t_s": a[:, 0], **{n: a[:, i + 1] for i, n in enumerate(names)}}
    return Dataflash(path, columns, params)


def read_dataflashes(paths: list[Path]) -> Dataflash:
    """Several logs of one boot (one clock) as one :class:`Dataflash`, in time order."""
    if not paths:
        raise FileNotFoundError("ArduCopter wrote no dataflash log")
    logs = [read_dataflash(p) for p in paths]
    columns: dict[str, dict[str, Array]] = {}
    for kind in FIELDS:
        merged = {
            k: np.concatenate([d.columns[kind][k] for d in logs]) for k in logs[0].columns[kind]
        }
        order = np.argsort(merged["t_s"], kind="stable")
        columns[kind] = {k: v[order] for k, v in merged.items()}
    params = sorted((p for d in logs for p in d.params), key=lambda p: p[0])
    return Dataflash(paths[-1], columns, params)
