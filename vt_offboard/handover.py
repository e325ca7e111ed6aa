"""Who has the vehicle, as the bridge lives it: the authority rules (:mod:`vt_offboard.authority`)
read from the autopilot's HEARTBEATs and ATTITUDE_TARGETs on every pass, a take-over noted and
reported, and the bridge's own hand-over: the safe setpoint streaming until the autopilot
confirms the mode, land <-> hold where refused, never silent, never a disarm in the air.

A part of :class:`vt_offboard.bridge.Bridge` (its state is the bridge's, declared below).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Iterator
from contextlib import contextmanager

from vt_offboard.attach import loop_wait_s
from vt_offboard.authority import Control, Event, SetpointEcho
from vt_offboard.authority import step as authority_step
from vt_offboard.errors import CommandRejected, LinkTimeout, required
from vt_offboard.fly_config import FlyConfig
from vt_offboard.mavlink import offboard
from vt_offboard.mavlink.session import Session
from vt_offboard.mavlink.telemetry import Heartbeat
from vt_offboard.recorder import FlightReport

log = logging.getLogger("vt_offboard.bridge")

#: after our OFFBOARD/GUIDED was accepted, HEARTBEATs may still show the mode before it (PX4's
#: lags by up to 1 s); one that still does after this long (s, local clock) is believed
ENTRY_GRACE_S = 3.0
#: while the autopilot refuses every hand-over mode, ask again this often (s) and say so
REFUSED_RETRY_S = 5.0
#: how long ``--wait-landed`` watches for the disarm after a hand-over to land (s of the
#: autopilot's time)
WAIT_LANDED_S = 60.0


class HandOverMixin:
    """The authority rules and the hand-over, on the bridge's state."""

    # the bridge's state these read and write (set in Bridge.__init__)
    cfg: FlyConfig
    session: Session | None
    report: FlightReport
    control: Control
    phase: str
    _kind: str
    _streaming: bool
    _abort: str | None
    _next_out_ap: float
    _echo: SetpointEcho
    _hb_seen: Heartbeat | None
    _armed_seen: bool
    _entered_wall: float
    _mode_before_entry: int | None
    _offboard_confirmed: bool
    _handover_mode: offboard.HandOverMode | None
    _t_flight_start_wall: float
    _wait: tuple[str, float] | None

    def _stop_streaming(self) -> None:
        self._streaming = False
        if self.control in (Control.SETUP, Control.OURS, Control.HANDING_OVER):
            self.control = Control.HANDED_OVER if self.control is Control.SETUP else self.control
        self.phase = "done"

    def _hand_over_on(self, exc: BaseException, s: Session) -> None:
        """``exc`` ends the flight: a vehicle that is ours is handed over now."""
        self._streaming = False
        if self.control is not Control.OURS or s.telem is None:
            self.phase = "done"
            return
        if not self.report.outcome:
            self.report.outcome = "error"
        self.report.reason = self.report.reason or f"{type(exc).__name__}: {exc}"
        log.error("flight ended by %s: handing the vehicle over", self.report.reason)
        try:
            self._hand_over(s)
        except Exception as exc2:  # the hand-over itself failed: say so, keep the first error
            log.error("hand-over failed: %s", exc2)

    def _apply(self, event: Event, detail: str = "") -> None:
        """Move the authority state by its table; a take-over is logged and reported once."""
        rule = authority_step(self.control, event)
        before, self.control = self.control, rule.next
        if rule.next is before:
            if rule.note and event is Event.WE_END:
                log.warning("%s", rule.note)
            return
        log.info("authority: %s -> %s (%s)", before.value, rule.next.value, event.value)
        if rule.next is Control.TAKEN_OVER:
            self._streaming = False
            self._note_take_over(f"{rule.note}: {detail}" if detail else rule.note)

    def _note_take_over(self, why: str) -> None:
        s = required(self.session, "the session")
        self.report.outcome = "taken_over"
        self.report.reason = why
        recent = time.monotonic() - 5.0
        self.report.taken_over = {
            "why": why,
            "mode": self._mode_now(),
            "armed": bool(s.telem and s.telem.heartbeat and s.telem.heartbeat.armed),
            "texts": [text for wall, _, text in s.texts if wall >= recent],
            "acks": [
                {"command": a.command, "result": a.result, "target_system": a.target_system}
                for a in s.all_acks
                if a.wall_s >= recent
            ],
            "other_setpoints": s.other_setpoint[1:] if s.other_setpoint else None,
        }
        log.error("taken over: %s; sending nothing more", why)

    def _mode_now(self) -> str:
        s = self.session
        hb = s.telem.heartbeat if s and s.telem else None
        return offboard.mode_name(self._kind, hb.custom_mode) if hb else "unknown"

    def _watch_authority(self, wall: float) -> None:
        """Every pass: the newest HEARTBEAT and the setpoints of others, read into events."""
        s = self.session
        if (
            s is None
            or s.telem is None
            or self.control
            in (
                Control.HANDED_OVER,
                Control.TAKEN_OVER,
            )
        ):
            return
        if s.other_setpoint is not None and s.other_setpoint[0] >= self._t_flight_start_wall:
            _, sysid, kind = s.other_setpoint
            self._apply(Event.OTHER_CONTROLLER, f"system {sysid} sends {kind}")
            return
        at = s.attitude_target
        if at is not None and self.control is Control.OURS and self._echo.report(*at):
            self._apply(
                Event.OTHER_CONTROLLER,
                "the autopilot follows setpoints that are not ours (ATTITUDE_TARGET)",
            )
            return
        hb = s.telem.heartbeat
        if hb is None or hb is self._hb_seen:
            return
        self._hb_seen = hb
        if self.control is Control.SETUP:
            return
        if hb.armed:
            self._armed_seen = True
        elif self._armed_seen:
            self._apply(Event.DISARMED, f"mode {self._mode_now()}")
            return
        kind = self._kind
        if offboard.is_offboard(kind, hb.custom_mode):
            self._offboard_confirmed = True
            return
        target = self._handover_mode
        if target is not None and offboard.in_mode(kind, hb.custom_mode, target):
            self._apply(Event.HANDOVER_CONFIRMED)
            return
        if (
            not self._offboard_confirmed
            and hb.custom_mode == self._mode_before_entry
            and wall - self._entered_wall < ENTRY_GRACE_S
        ):
            return  # a HEARTBEAT sent before our mode change took: the mode is old, not new
        self._apply(Event.OTHER_MODE, f"mode {self._mode_now()}")

    def _hand_over(self, s: Session) -> None:
        """Hand the vehicle to the autopilot (land, or hold with ``--on-exit hold``): the safe
        setpoint streams at the loop rate from now until the autopilot confirms the mode (an
        accepted ACK or a HEARTBEAT in it); each mode is asked for on a short deadline, the
        other one where it is refused; while everything is refused the safe setpoint keeps
        streaming (never a disarm in the air) and the bridge says so."""
        self._apply(Event.WE_END)
        if self.control is not Control.HANDING_OVER:
            return
        self.phase = "handover"
        if s.telem is not None:
            self.report.handover_t_s = s.telem.clock.now(time.monotonic())
        preferred_land = self.report.outcome == "health"
        self._streaming = True
        if not s.lockstep:
            # the first safe setpoint goes out on the next pass, whether a sample came or not
            self._next_out_ap = -math.inf
        # In lockstep the autopilot's clock stands still until we answer its next sample, and
        # the safe setpoint answers it: a timer cycle before it would repeat the instant of the
        # sample already answered (one more row whenever the simulator is slower than a
        # receive wait: a flight that differed with the machine's load)
        s.interruptible = False
        # an abort or a health reason lands, whatever --on-exit says
        preferred: offboard.HandOverMode = (
            "hold"
            if self.cfg.on_exit == "hold" and not self._abort and not preferred_land
            else "land"
        )
        refusals: list[str] = []
        t_start = time.monotonic()
        while self.control is Control.HANDING_OVER:
            for mode in offboard.hand_over_order(preferred):
                self._handover_mode = mode
                answered = False
                try:
                    offboard.request_mode(
                        s,
                        self._kind,
                        mode,
                        done=lambda: self.control is not Control.HANDING_OVER or self._link_lost(),
                    )
                    answered = True
                except (CommandRejected, LinkTimeout) as exc:
                    refusals.append(str(exc))
                    self.report.handover_refusals = refusals[-4:]
                    log.error("hand-over to %s: %s", mode, exc)
                if self._link_lost():
                    self._lost_during_hand_over(s)
                if answered and self.control is Control.HANDING_OVER:
                    self._apply(Event.HANDOVER_CONFIRMED)  # the accepted ACK
                if self.control is not Control.HANDING_OVER:
                    break
            else:
                log.error(
                    "the autopilot refuses every hand-over (%s): streaming a level hover; "
                    "take the vehicle with the RC or the ground station (three Ctrl-C leave it "
                    "to the autopilot's failsafe)",
                    "; ".join(refusals[-2:]),
                )
                end = time.monotonic() + REFUSED_RETRY_S
                while self.control is Control.HANDING_OVER and time.monotonic() < end:
                    s.spin(self._wait_s())
                    if self._link_lost():
                        self._lost_during_hand_over(s)
        self.report.handover_s = time.monotonic() - t_start
        self._streaming = False
        if self.control is Control.HANDED_OVER:
            log.info(
                "handed over to %s, confirmed in %.2f s",
                self._handover_mode,
                self.report.handover_s,
            )
            self._wait_landed(s)
        self.phase = "done"

    def _link_lost(self) -> bool:
        """Nothing from the autopilot for ``heartbeat_timeout_s`` (its time): the link is lost."""
        s = self.session
        if s is None or s.telem is None:
            return False
        return s.telem.link_age_s(time.monotonic()) > self.cfg.heartbeat_timeout_s

    def _lost_during_hand_over(self, s: Session) -> None:
        """The link died while handing over: nothing can be confirmed through it; silence lets
        the autopilot's own offboard-loss failsafe act. Raises LinkTimeout."""
        telem = s.telemetry()
        age = telem.link_age_s(time.monotonic())
        self.report.outcome = "link"
        self._abort = (
            f"{self._abort or self.report.reason}; nothing from the autopilot for {age:.1f} s "
            "during the hand-over: link lost"
        )
        self._streaming = False
        self.control = Control.HANDED_OVER
        self.phase = "done"
        self.report.reason = self._abort
        raise LinkTimeout(self._abort)

    def _wait_landed(self, s: Session) -> None:
        """``--wait-landed``: watch (sending nothing) until the autopilot disarms."""
        if not (self.cfg.wait_landed and (self._handover_mode == "land")):
            return
        telem = s.telemetry()
        self.phase = "landing"
        end = time.monotonic() + WAIT_LANDED_S / max(telem.clock.rate, 1e-3)
        while time.monotonic() < end:
            with self._waiting("waiting for the landing (disarm)"):
                s.spin(0.02)
            hb = telem.heartbeat
            if hb and not hb.armed:
                break

    def _wait_s(self) -> float:
        """How long the loop may sleep in ``select``: until the next minimum-rate setpoint is due
        (converted to local time with the clock model), at most 20 ms; new data wakes it at once."""
        return loop_wait_s(self.session, self._next_out_ap)

    @contextmanager
    def _waiting(self, what: str) -> Iterator[None]:
        """A long wait, shown in the status line as what it waits for and for how long."""
        self._wait = (what, time.monotonic())
        try:
            yield
        finally:
            self._wait = None
