"""Who controls the vehicle: the authority rules of a flight, as one table.

The pilot always wins. The bridge commands a mode only to enter OFFBOARD (PX4) / GUIDED
(ArduPilot) at the start, and to hand the vehicle over when *it* ends the flight (the end of the
route, a stop request, a supervisor abort, the fallback timeout). Any other change — an RC
switch, a ground station, the autopilot's own failsafe (battery, geofence, RC or data-link
loss, its land detector), a disarm or a kill switch, another controller's setpoints — means
someone else has the vehicle: from then on the bridge sends no setpoint and no command of any
kind, never re-enters OFFBOARD, and reports who took over.

The rules are written the way PX4's commander writes its mode transitions: every (state, event)
pair has one outcome (:data:`RULES`), and :func:`step` is the only way to move. What each state
lets the bridge do on the wire is :attr:`Control.stream` (what the loop sends every period) and
:attr:`Control.may_command` (whether a mode command may go out). Pure: no I/O, no clock.
"""

from __future__ import annotations

import collections
import math
from enum import Enum
from typing import NamedTuple

from pymavlink.dialects.v20 import common as mavlink

from vt_offboard.pilot import AttitudeTarget


class Stream(Enum):
    """What the loop sends every period in a state."""

    NOTHING = "nothing"
    #: idle on the ground / the safe command aloft, before the flight (the pre-stream)
    PRESTREAM = "prestream"
    LAW = "law"  # the law's decision (it may itself be the fallback)
    #: level attitude at the hover thrust (an attitude setpoint, never the last body rates)
    SAFE = "safe"


class Control(Enum):
    """The state of authority over the vehicle."""

    #: before OFFBOARD/GUIDED was entered: set-up and the pre-stream, the vehicle is not ours
    SETUP = "setup"
    #: OFFBOARD/GUIDED entered by our command; the law flies
    OURS = "ours"
    #: we decided to end the flight and asked for a hand-over mode; the safe setpoint streams
    #: until the autopilot confirms it
    HANDING_OVER = "handing over"
    #: the autopilot confirmed our hand-over mode (or disarmed during it): nothing more to send
    HANDED_OVER = "handed over"
    #: someone else has the vehicle: nothing is ever sent again
    TAKEN_OVER = "taken over"

    @property
    def stream(self) -> Stream:
        """What the loop sends every period in this state."""
        return _STREAM[self]

    @property
    def may_command(self) -> bool:
        """Whether a mode (or arming) command may go out in this state."""
        return self in (Control.SETUP, Control.HANDING_OVER)


_STREAM = {
    Control.SETUP: Stream.PRESTREAM,
    Control.OURS: Stream.LAW,
    Control.HANDING_OVER: Stream.SAFE,
    Control.HANDED_OVER: Stream.NOTHING,
    Control.TAKEN_OVER: Stream.NOTHING,
}


class Event(Enum):
    """What can happen to authority (from the autopilot's HEARTBEATs and ACKs, or from us)."""

    #: our OFFBOARD/GUIDED command was accepted (and, if asked, arming)
    ENTERED = "entered offboard"
    #: a HEARTBEAT shows a mode that is neither OFFBOARD/GUIDED nor the hand-over mode we asked
    OTHER_MODE = "another mode"
    #: the hand-over mode we asked for is confirmed (an accepted ACK, or a HEARTBEAT in it)
    HANDOVER_CONFIRMED = "hand-over confirmed"
    #: a HEARTBEAT shows the vehicle disarmed after it was armed under us
    DISARMED = "disarmed"
    #: another controller's setpoints reach the vehicle
    OTHER_CONTROLLER = "another controller"
    #: we end the flight: the route's end, a stop request, a supervisor abort, the fallback timeout
    WE_END = "we end the flight"


class Rule(NamedTuple):
    """One outcome: the next state and what the bridge says about it (empty: nothing)."""

    next: Control
    note: str = ""


C, E = Control, Event
#: every (state, event) pair and its outcome
RULES: dict[tuple[Control, Event], Rule] = {
    # set-up: the vehicle is not ours yet; a mode change by someone else stops us before we start
    (C.SETUP, E.ENTERED): Rule(C.OURS),
    (C.SETUP, E.OTHER_MODE): Rule(C.SETUP),  # not ours to judge yet: we have not entered
    (C.SETUP, E.HANDOVER_CONFIRMED): Rule(C.SETUP),
    (C.SETUP, E.DISARMED): Rule(C.SETUP),
    (C.SETUP, E.OTHER_CONTROLLER): Rule(
        C.TAKEN_OVER, "another controller is flying the vehicle: not starting"
    ),
    (C.SETUP, E.WE_END): Rule(C.HANDED_OVER, "stopped before the flight: nothing commanded"),
    # ours: anything not of our doing is a take-over
    (C.OURS, E.ENTERED): Rule(C.OURS),
    (C.OURS, E.OTHER_MODE): Rule(C.TAKEN_OVER, "the vehicle left offboard control, not by us"),
    (C.OURS, E.HANDOVER_CONFIRMED): Rule(
        C.TAKEN_OVER, "the vehicle left offboard control, not by us"
    ),
    (C.OURS, E.DISARMED): Rule(C.TAKEN_OVER, "the vehicle was disarmed, not by us"),
    (C.OURS, E.OTHER_CONTROLLER): Rule(C.TAKEN_OVER, "another controller's setpoints"),
    (C.OURS, E.WE_END): Rule(C.HANDING_OVER, "handing the vehicle over"),
    # handing over: the safe setpoint streams until the autopilot confirms; a pilot's mode wins
    (C.HANDING_OVER, E.ENTERED): Rule(C.HANDING_OVER),
    (C.HANDING_OVER, E.OTHER_MODE): Rule(
        C.TAKEN_OVER, "the vehicle was switched to another mode during the hand-over"
    ),
    (C.HANDING_OVER, E.HANDOVER_CONFIRMED): Rule(C.HANDED_OVER, "hand-over confirmed"),
    (C.HANDING_OVER, E.DISARMED): Rule(C.HANDED_OVER, "disarmed during the hand-over"),
    (C.HANDING_OVER, E.OTHER_CONTROLLER): Rule(
        C.TAKEN_OVER, "another controller's setpoints during the hand-over"
    ),
    (C.HANDING_OVER, E.WE_END): Rule(C.HANDING_OVER, "already handing over: noted"),
    # the end states keep what they are: nothing is sent, nothing commanded
    **{(C.HANDED_OVER, e): Rule(C.HANDED_OVER) for e in Event},
    **{(C.TAKEN_OVER, e): Rule(C.TAKEN_OVER) for e in Event},
}


def step(state: Control, event: Event) -> Rule:
    """The outcome of ``event`` in ``state`` (the table, :data:`RULES`)."""
    return RULES[state, event]


class SetpointEcho:
    """Another controller, seen in the autopilot's report of the setpoint it follows.

    PX4 v1.16 and the mock report in ATTITUDE_TARGET the body rates they follow, bit for bit
    the float32 of one of our recent rates commands (measured on PX4 SIH: 372 of 372 samples,
    0.1–10.5 ms after we sent; its thrust and attitude fields are stale in rates mode, and its
    type_mask is always 0, so only the rates are compared). A report whose rates match none of
    the rates commands we sent in the last second (nor, with ``slew``, lie between our newest:
    below) means somebody else's setpoints — another
    controller's, or the autopilot's own after a mode change — are being followed. The rule is
    armed only once the autopilot has shown that it echoes (``MIN_MATCHES`` matches), so one
    that reports something else never trips it; while we send attitude commands (the fallback,
    the hand-over) nothing is compared.

    ArduCopter reports its own rate target, which its input shaping (``ATC_RATE_FF_ENAB``,
    ``ATC_ACCEL_R/P/Y_MAX``) slews per axis towards our latest command, at most
    ``ATC_ACCEL_*_MAX · dt`` per 400 Hz step: it equals our command bit for bit once reached,
    and lies between the previous command and the new one while a larger step is slewed
    (measured on ArduCopter 4.7-dev SITL: pitch 0.1742 reported between our 0.0782 and 0.1809,
    the other two axes at the new command exactly; 0.0782 + 2 × 19.2 rad/s² × 2.5 ms, the
    default 110000 cdeg/s²). A report inside the box of two consecutive commands of ours, on
    every axis, is therefore ours too; and, where a step had not been slewed through before the
    next command came (the target then moves from between the first two towards the third),
    inside the box of three. Only exact echoes arm the rule. ``slew`` (the bridge sets it for
    ArduPilot) turns this on; an autopilot that echoes bit for bit keeps the exact rule, which
    sees another controller sooner."""

    MIN_MATCHES = 3
    WINDOW = 10  # the last reports looked at (1 s at the 10 Hz asked for) ...
    MISMATCHES = 2  # ... of which this many matched none of ours: another controller
    KEEP_S = 1.0
    SLEW_SPAN = 3  # consecutive commands of ours a slewed report may lie between (above) ...
    SLEW_LOOKBACK = 8  # ... among our newest (a report's delay: a few commands on any link)

    def __init__(self, slew: bool = False) -> None:
        #: reports between our newest commands count as ours (ArduCopter's input shaping)
        self.slew = slew
        self._sent: collections.deque[tuple[float, tuple[float, float, float]]] = collections.deque(
            maxlen=512
        )
        self._recent: collections.deque[bool] = collections.deque(maxlen=self.WINDOW)
        self.matches = 0
        self._last_report_wall = -math.inf
        #: reports before this (local s) may still show what was followed before our rates
        self._compare_from = -math.inf

    #: after a switch from attitude to rates commands, reports are compared from this long on
    SETTLE_S = 0.2

    def sent(self, wall_s: float, cmd: AttitudeTarget) -> None:
        """A command we sent at local time ``wall_s``."""
        if cmd.type_mask & mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE:
            if not self._sent:
                self._compare_from = wall_s + self.SETTLE_S
            self._sent.append((wall_s, cmd.rates_frd))
        else:
            self._sent.clear()  # an attitude command: the reports that follow are not echoes
            self._recent.clear()

    @staticmethod
    def _close(a: float, b: float) -> bool:
        # float32 on the wire: 2⁻²³ relative; a margin of 8 ulps
        return abs(a - b) <= 1e-6 * max(1.0, abs(a))

    def report(
        self, wall_s: float, _type_mask: int, rates_frd: tuple[float, float, float], _thrust: float
    ) -> bool:
        """An ATTITUDE_TARGET received at ``wall_s``; True when another controller shows."""
        if wall_s <= self._last_report_wall or not self._sent or wall_s < self._compare_from:
            return False
        self._last_report_wall = wall_s
        close = self._close
        recent = [r for w, r in self._sent if wall_s - w <= self.KEEP_S]
        match = any(
            close(r[0], rates_frd[0]) and close(r[1], rates_frd[1]) and close(r[2], rates_frd[2])
            for r in recent
        )
        if self.matches < self.MIN_MATCHES:
            # not judged yet: an autopilot reports its own target until it follows ours
            # (ArduCopter on the ground after arming: rates ~1e-5, thrust 0, for seconds), and
            # those reports are not another controller's; a slewed report does not arm it
            self.matches += match
            return False
        self.matches += match
        # a slew is towards one of our newest commands: only those are looked between (over
        # the whole second, a hover's commands straddle zero on every axis somewhere, 0.8 % of
        # triples on ArduCopter SITL, and another controller's zeros would pass as ours)
        last = recent[-self.SLEW_LOOKBACK :]
        ours = match or (
            self.slew
            and any(
                self._within(rates_frd, last[i : i + self.SLEW_SPAN]) for i in range(len(last) - 1)
            )
        )
        self._recent.append(ours)
        return sum(not m for m in self._recent) >= self.MISMATCHES

    @staticmethod
    def _within(got: tuple[float, float, float], cmds: list[tuple[float, float, float]]) -> bool:
        """``got`` within the box of consecutive commands ``cmds`` on every axis (float32
        margin): the autopilot's target slewed from one of them towards the next."""
        for axis, v in enumerate(got):
            lo = min(c[axis] for c in cmds)
            hi = max(c[axis] for c in cmds)
            if not (lo - 1e-6 * max(1.0, abs(lo)) <= v <= hi + 1e-6 * max(1.0, abs(hi))):
                return False
        return True
