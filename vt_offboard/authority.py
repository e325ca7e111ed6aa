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

from enum import Enum
from typing import NamedTuple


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
