"""What the autopilot's own controller commands and where it is told to go: its
ATTITUDE_TARGET kept, its POSITION_TARGET_LOCAL_NED fed to the reference, from the messages
the listen-only link hands over."""

from __future__ import annotations

import collections
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from vt_offboard.shadow.reference import SetpointReference, Vec3


@dataclass(frozen=True, slots=True)
class AutopilotCommand:
    """One ATTITUDE_TARGET: the autopilot's time (s), type mask, thrust (0..1), rates (FRD)."""

    t_s: float
    type_mask: int
    thrust_norm: float
    rates_frd: Vec3


class TargetTap:
    """Keeps the autopilot's latest ATTITUDE_TARGET and feeds its POSITION_TARGET_LOCAL_NED to
    the reference; only messages of the autopilot (``ids``, set once discovered)."""

    def __init__(self, setpoints: SetpointReference | None) -> None:
        self.ids: tuple[int, int] | None = None
        self.setpoints = setpoints
        self.command: AutopilotCommand | None = None
        self.counts: collections.Counter[str] = collections.Counter()

    def __call__(self, m: Any) -> None:
        if self.ids is None or (m.get_srcSystem(), m.get_srcComponent()) != self.ids:
            return
        kind = m.get_type()
        if kind == "ATTITUDE_TARGET":
            t = m.time_boot_ms * 1e-3
            rates = (float(m.body_roll_rate), float(m.body_pitch_rate), float(m.body_yaw_rate))
            prev = self.command
            if prev is not None and t < prev.t_s:
                self.counts["attitude_target_out_of_order"] += 1
                return
            self.command = AutopilotCommand(t, int(m.type_mask), float(m.thrust), rates)
            self.counts["attitude_target"] += 1
        elif kind == "POSITION_TARGET_LOCAL_NED":
            self.counts["position_target"] += 1
            if self.setpoints is None:
                return
            if m.coordinate_frame != mavlink.MAV_FRAME_LOCAL_NED:
                self.setpoints.refused[f"frame {m.coordinate_frame}"] += 1
                return
            self.setpoints.add(
                m.time_boot_ms * 1e-3,
                int(m.type_mask),
                (float(m.x), float(m.y), float(m.z)),
                (float(m.vx), float(m.vy), float(m.vz)),
                (float(m.afx), float(m.afy), float(m.afz)),
            )
