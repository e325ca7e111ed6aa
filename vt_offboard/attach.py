"""Attaching to a live autopilot: the steps ``fly`` (:mod:`vt_offboard.bridge`) and ``shadow``
(:mod:`vt_offboard.shadow`) share, defined once. The streams the law reads, the hover thrust
read from the autopilot's parameter, the wait for a position estimate in the autopilot's time,
when a cycle runs and for which instant, how long a loop may sleep until the next is due,
the two ways a live link ends (a reboot, silence), and the settings every log of a live run
records. What a caller does with a failure (its error, its exit code) stays the caller's.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import asdict
from typing import Any, Protocol

from pymavlink.dialects.v20 import common as mavlink

from vt_offboard.errors import LinkTimeout
from vt_offboard.flight import FlightConfig
from vt_offboard.mavlink.session import Session
from vt_offboard.mavlink.telemetry import Telemetry
from vt_offboard.supervisor import SafetyLimits

#: the estimator's status message: PX4's ESTIMATOR_STATUS, ArduPilot's EKF_STATUS_REPORT (193,
#: its own dialect)
ESTIMATOR_STATUS_ID = {"px4": mavlink.MAVLINK_MSG_ID_ESTIMATOR_STATUS, "ardupilot": 193}
#: the autopilots' hover thrust parameter (normalised thrust, 0..1)
HOVER_PARAM = {"px4": "MPC_THR_HOVER", "ardupilot": "MOT_THST_HOVER"}
#: the hover thrust taken when the parameter is missing or outside (0.05, 0.95)
HOVER_FALLBACK = 0.5


def estimate_streams(rate_hz: float) -> list[tuple[int, float]]:
    """The streams the law's estimate is made of, with their rates (Hz): the attitude and both
    position streams at the loop rate ``rate_hz``, the IMU (the drag estimate) at 50 Hz, the
    landed state at 5 Hz."""
    return [
        (mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, rate_hz),
        (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, rate_hz),
        (mavlink.MAVLINK_MSG_ID_ODOMETRY, rate_hz),
        (mavlink.MAVLINK_MSG_ID_HIGHRES_IMU, 50.0),
        (mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 5.0),
    ]


def read_hover_thrust(
    s: Session, kind: str, given: float | None, log: logging.Logger, say: bool = True
) -> float:
    """The hover thrust to start the estimate at (normalised, 0..1): ``given`` (``--hover``),
    else the autopilot's parameter (PX4's ``MPC_THR_HOVER``, any other's ``MOT_THST_HOVER``),
    else :data:`HOVER_FALLBACK` with a warning. ``say``: log
    the value read (on the caller's ``log``). Not clamped: :func:`clamp_hover` does that."""
    if given is not None:
        return given
    name = HOVER_PARAM["px4" if kind == "px4" else "ardupilot"]
    hover = s.read_param(name)
    if hover is None or not 0.05 < hover < 0.95:
        log.warning("no usable %s (%s): starting the hover estimate at 0.5", name, hover)
        hover = HOVER_FALLBACK
    if say:
        log.info("hover thrust from %s: %.4f", name, hover)
    return hover


def clamp_hover(hover: float, bounds: tuple[float, float]) -> float:
    """``hover`` within the flight's ``hover_bounds`` (normalised thrust)."""
    lo, hi = bounds
    return float(min(max(hover, lo), hi))


def wait_estimate(s: Session, timeout_s: float, spin: Callable[[], object]) -> bool:
    """Spin (``spin``: one receive pass) until the estimate has a position and an attitude;
    False once ``timeout_s`` of the autopilot's time has passed without (a simulator slowed
    down by a busy machine gets its time), or a wall-clock bound of ``4 timeout_s + 10`` s for
    an autopilot whose clock does not run at all."""
    telem = s.telem
    if telem is None:  # discover() makes it: a session that never discovered has no estimate
        raise LinkTimeout("no telemetry from the autopilot")
    wall_end = time.monotonic() + 4 * timeout_s + 10.0
    t0: float | None = None
    while time.monotonic() < wall_end:
        spin()
        if telem.est.has_position and telem.est.has_attitude:
            return True
        now = telem.clock.t_last_s
        if now is not None:
            t0 = now if t0 is None else t0
            if now - t0 >= timeout_s:
                break
    return False


def cycle_instant(telem: Telemetry, new_att: bool, wall: float) -> float:
    """The autopilot time a cycle is computed for: a cycle on a new attitude sample at the
    sample's instant (the reference, the position brought forward and the stale check all at its
    time); a cycle on the timer, when samples stop, at the autopilot's time now (``wall``, local),
    so that staleness shows (the pilot then holds the law's last command while the sample is
    fresh: :class:`vt_offboard.pilot.Pilot`)."""
    return telem.est.t_att_s if new_att else telem.clock.now(wall)


def next_cycle_due(now: float, new_att: bool, rate_hz: float) -> float:
    """The autopilot time the timer's next cycle is due after a cycle at ``now``: one period
    of ``rate_hz`` after a timer cycle; 1.2 periods after a sample's, so that telemetry at about
    the loop rate does not get an extra timer cycle between its samples."""
    return now + (1.2 if new_att else 1.0) / rate_hz


def loop_wait_s(s: Session | None, next_out_ap: float) -> float:
    """How long a loop may sleep in ``select``: until the next minimum-rate cycle is due at
    autopilot time ``next_out_ap`` (converted to local time with the clock model), at most
    20 ms; new data wakes it at once."""
    if s is None or s.telem is None:
        return 0.005
    now = s.telem.clock.now(time.monotonic())
    due = (next_out_ap - now) / max(s.telem.clock.rate, 1e-3)
    return min(max(due, 0.0), 0.02)


#: why a live link ended: the autopilot rebooted
REBOOTED = "the autopilot rebooted (its clock went back)"


def link_ended(telem: Telemetry, reboots: int, wall: float, heartbeat_timeout_s: float) -> str:
    """Why the link to the autopilot has ended, or "": it rebooted since ``reboots`` were
    counted (its clock went back), or nothing came for ``heartbeat_timeout_s``."""
    if telem.reboots != reboots:
        return REBOOTED
    if telem.link_age_s(wall) > heartbeat_timeout_s:
        return f"nothing from the autopilot for {heartbeat_timeout_s:g} s: link lost"
    return ""


class LiveRunSettings(Protocol):
    """What ``FlyConfig`` and ``ShadowConfig`` both carry into their logs."""

    @property
    def connect(self) -> str: ...
    @property
    def rate_hz(self) -> float: ...
    @property
    def flight(self) -> FlightConfig: ...
    @property
    def limits(self) -> SafetyLimits: ...


def log_settings(cfg: LiveRunSettings) -> dict[str, Any]:
    """The settings a live run's log records (its metadata, after ``source``): the connection,
    the loop rate (Hz), the flight's and the limits' settings."""
    return {
        "connect": cfg.connect,
        "rate_hz": cfg.rate_hz,
        "flight": asdict(cfg.flight),
        "limits": asdict(cfg.limits),
    }
