"""What the logs read through pymavlink (``.tlog``, dataflash ``.bin``) share: the layout of the
rows they collect, and pymavlink's messages read to the end or a corrupt tail."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from vt_offboard.replay.readers.data import Array, FlightData

# The rows read from a tlog or a dataflash log, one layout per message kind: the autopilot time
# (s) first, then the message's fields in the order they are read; the slices name the columns of
# the (n, width) array the rows become.
_T = 0
# ATTITUDE_QUATERNION: q (w, x, y, z), the body rates (FRD, rad/s)
_ATT_Q, _ATT_RATES, _ATT_WIDTH = slice(1, 5), slice(5, 8), 8
# ATTITUDE: roll, pitch, yaw (rad), the body rates; dataflash ATT: the angles alone
_EULER, _EULER_RATES, _EULER_WIDTH, _DF_ATT_WIDTH = slice(1, 4), slice(4, 7), 7, 4
# LOCAL_POSITION_NED, POSITION_TARGET_LOCAL_NED, dataflash XKF1/NKF1: position, velocity (NED)
_POS, _VEL, _POS_WIDTH = slice(1, 4), slice(4, 7), 7
# ODOMETRY: _POS and _VEL, then q (w, x, y, z) and 1 where the velocity is in the body frame
_ODO_Q, _ODO_BODY, _ODO_WIDTH = slice(7, 11), 11, 12
# (SET_)ATTITUDE_TARGET: the body-rate command (FRD, rad/s), the thrust
_CMD_RATES, _CMD_THRUST, _CMD_WIDTH = slice(1, 4), 4, 5
# dataflash RATE: the body rates, then the rates the autopilot asked for (FRD, rad/s)
_DF_RATES, _DF_RATES_WANTED, _DF_RATE_WIDTH = slice(1, 4), slice(4, 7), 7


#: a reader's progress: the fraction of the file read so far, 0 to 1
Reading = Callable[[float], None]


def _arr(rows: list[list[float]], k: int) -> Array:
    return np.array(rows, dtype=float).reshape(-1, k)


def _messages(
    mlog: Any, d: FlightData, why: str, show: Reading | None = None, **match: Any
) -> Iterator[Any]:
    """pymavlink's messages until the end or a corrupt tail (noted); closes the file.
    ``show`` hears the fraction of the file read, now and then (the command line's bar)."""
    size = max(1, d.path.stat().st_size)
    count = 0
    try:
        while True:
            count += 1
            if show is not None and count % 20000 == 0:
                pos = getattr(mlog, "offset", None)
                if pos is None and hasattr(mlog, "f"):
                    pos = mlog.f.tell()
                show(min(1.0, (pos or 0) / size))
            try:
                m = mlog.recv_match(**match)
            except Exception as exc:  # a corrupt tail: keep what was read
                d.notes.append(f"{why}: {exc}")
                return
            if m is None:
                if show is not None:
                    show(1.0)
                return
            yield m
    finally:
        close = getattr(mlog, "close", None)
        if close is not None:
            # DFReader's close() raises BufferError when a message still holds a view of its
            # mmap (a corrupt dataflash log, issue 10's replay fuzz); the file goes with it
            with contextlib.suppress(BufferError):
                close()
