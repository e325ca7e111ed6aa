"""The live status line of a flight: one snapshot of the bridge, one line a user reads.

The bridge hands a :class:`Status` once a second (local clock) to whoever listens (the CLI
prints it on stderr; ``-q`` turns it off). Pure formatting: no I/O here.
"""

from __future__ import annotations

import math
from typing import NamedTuple


class Status(NamedTuple):
    """What the bridge is doing now. Times in s, distances in m, rates in Hz."""

    phase: str  # setup, prestream, flying, handover, landing, done; or what a wait waits for
    mode: str  # the autopilot's mode as its HEARTBEAT says, "" before the first
    armed: bool
    route_t_s: float  # time on the route (negative in the take-off), NaN before the flight
    duration_s: float
    error_m: float  # tracking error now (NaN without the law)
    rms_m: float  # RMS on the route so far (NaN before it)
    loop_hz: float  # setpoints sent over the last interval
    fallbacks: int
    rx_lost_pct: float  # the autopilot's messages lost (sequence gaps), % of those expected
    battery_pct: float = math.nan  # where the autopilot reports it
    waiting_s: float = math.nan  # how long the current wait has lasted


def format_status(s: Status) -> str:
    """One line: ``[flying] OFFBOARD armed | route 12.3/20 s | err 4.1 cm rms 5.0 cm | …``."""
    head = f"[{s.phase}]"
    if math.isfinite(s.waiting_s):
        head += f" {s.waiting_s:.0f} s"
    parts = [f"{head} {s.mode or 'no heartbeat yet'}{' armed' if s.armed else ' disarmed'}"]
    if math.isfinite(s.route_t_s):
        where = "take-off" if s.route_t_s < 0 else "route"
        parts.append(f"{where} {s.route_t_s:.1f}/{s.duration_s:g} s")
    if math.isfinite(s.error_m):
        err = f"err {s.error_m * 100:.1f} cm"
        if math.isfinite(s.rms_m):
            err += f" rms {s.rms_m * 100:.1f} cm"
        parts.append(err)
    if s.loop_hz > 0 or s.phase in ("flying", "handover"):
        parts.append(f"{s.loop_hz:.0f} Hz, {s.fallbacks} fallback")
    parts.append(f"link lost {s.rx_lost_pct:.1f} %")
    if math.isfinite(s.battery_pct):
        parts.append(f"battery {s.battery_pct:.0f} %")
    return " | ".join(parts)
