"""Questions the mock flights' tests ask of a ``.tlog`` (read by :func:`tests.peers.tlog.read_tlog`,
pymavlink's own reader, independently of the bridge's code): which frames we sent (our system
id) and which the autopilot sent, each with the wall time our link stamped on it. The verdicts
of the authority tests come from here and from the mock."""

from __future__ import annotations

import math
from typing import Any

from tests.peers.tlog import TlogFrame
from vt_offboard.fly_config import FlyConfig

#: the system id the bridge sends as unless told otherwise (its setting's default, declared once)
OUR_SYSTEM = FlyConfig().system_id


def sent_after(frames: list[TlogFrame], t_wall: float, kinds: tuple[str, ...]) -> list[TlogFrame]:
    """The frames of ``kinds`` that we sent after ``t_wall``."""
    return [
        f for f in frames if f.src_system == OUR_SYSTEM and f.type in kinds and f.wall_s > t_wall
    ]


def first_heartbeat(frames: list[TlogFrame], pred: Any, after_s: float = -math.inf) -> TlogFrame:
    """The autopilot's first HEARTBEAT after ``after_s`` (wall) for which ``pred(msg)`` holds
    (AssertionError if none)."""
    for f in frames:
        if (
            f.type == "HEARTBEAT"
            and f.src_system != OUR_SYSTEM
            and f.wall_s > after_s
            and pred(f.msg)
        ):
            return f
    raise AssertionError("no such HEARTBEAT in the tlog")


def offboard_armed(m: Any) -> bool:
    """A PX4 HEARTBEAT in OFFBOARD (main mode 6), armed."""
    return bool(m.base_mode & 128) and (m.custom_mode >> 16) & 0xFF == 6
