"""``vt-offboard shadow``: the law beside an autopilot that flies itself, commanding nothing.

The autopilot is flown by someone else (a pilot in position mode, a mission, another offboard
program). Shadow connects to it (PX4's GCS link, UDP 14550, works beside a ground station),
and at the loop rate runs the flight's own decision step (:meth:`vt_offboard.pilot.Pilot.decide`:
the law, the supervisor and its fallback policy) on the live estimate, and *discards* the
command. Each cycle's row logs what the law would have commanded beside what the autopilot's
controller commanded (its ATTITUDE_TARGET: normalised thrust and FRD body rates) and the law's
certificate (``V``, ``W``, ``ξ``); the supervisor's verdicts (fallback, land) are computed,
logged and counted, never acted on.

What goes out: our HEARTBEAT (:meth:`Session.spin`), SET_MESSAGE_INTERVAL (COMMAND_LONG 511)
for the streams, PARAM_REQUEST_READ for the hover thrust. Nothing else can: the link is a
:class:`ListenOnlyLink`, which refuses (and counts, ``tx_refused_shadow``) every other message
before it is encoded. No setpoint, no mode change, no arming, no parameter write.

The reference (Section V's ``p_d`` and its derivatives):

- by default the autopilot's own position setpoint, POSITION_TARGET_LOCAL_NED
  (:class:`SetpointReference`). PX4 v1.16 fills its velocity and acceleration fields with its
  position and velocity loops' *outputs* (measured on PX4 SIH: a client streaming 1.0 m/s
  east read back 1.39–1.59 m/s east and 0.1–0.3 m/s north and down; its acceleration is the
  velocity PID's output), not the reference's derivatives, so for PX4 (``--setpoint-derivatives
  auto``) they are taken from the setpoint's history: a least-squares quadratic through the
  last ``fit_window_s`` of setpoints, by their own timestamps, evaluated at the cycle's time.
  Why that filter: the setpoints arrive as a 10–50 Hz staircase whose samples alias against
  the stream's clock (repeated and skipped values), so finite differences spike by the whole
  step every few samples; a causal low-pass (a state-variable filter) gives smooth
  derivatives but lags the position by its group delay (4/ω: 0.2 s at ω = 20 rad/s, 0.2 m at
  1 m/s, which the law would read as a tracking error); the fit is exact for any motion of
  constant acceleration, uses the true sample times (jitter and repeats cost nothing), and
  lags by nothing. Its price: ``p_d⁽³⁾ = p_d⁽⁴⁾ = 0`` (a quadratic), so ``ġ`` and ``g̈`` carry
  no reference feed-forward but the drag term. Where an autopilot's fields are the reference's
  (``--setpoint-derivatives message``, the default for ArduPilot), they are used as given,
  field by field as the type_mask allows, the position brought to the cycle's time with them.
- or ``--trajectory``, anchored as ``fly`` anchors it (origin at the vehicle, x along its
  heading, the transfer and the ramp), from where the vehicle is when shadow starts.

The log (``DIR/flight.npz``, :mod:`vt_offboard.flightlog`) has the flight log's columns and
:data:`SHADOW_COLUMNS` after them; ``action`` is the verdict the flight would have acted on (0
the law, 1 fallback, 2 land). The comparison (:func:`vt_offboard.replay.shadow.compare`) is the
same in the printed summary and in ``vt-offboard replay DIR``.

The rooms: :mod:`~vt_offboard.shadow.link` (the link that cannot command),
:mod:`~vt_offboard.shadow.targets` (the autopilot's ATTITUDE_TARGET and setpoints, tapped),
:mod:`~vt_offboard.shadow.reference` (the setpoint as the law's reference),
:mod:`~vt_offboard.shadow.config` (what shadow is told, the columns it adds),
:mod:`~vt_offboard.shadow.report` (its report and the summary's lines),
:mod:`~vt_offboard.shadow.run` (the sequence and each cycle); what it shares with ``fly``
(streams, the hover thrust, the estimate wait, the loop's wait, the link's end) is
:mod:`vt_offboard.attach`. Every name the single ``shadow.py`` had is importable from here.
"""

from __future__ import annotations

from vt_offboard.shadow.config import MAX_VERDICTS, SHADOW_COLUMNS, ShadowConfig
from vt_offboard.shadow.link import ListenOnlyLink, shadow_may_send
from vt_offboard.shadow.reference import (
    _ACC_IGNORE,
    _FORCE,
    _NAN3,
    _POS_IGNORE,
    _VEL_IGNORE,
    _ZERO3,
    SetpointReference,
    SetpointSample,
    Vec3,
    _f3,
)
from vt_offboard.shadow.report import ShadowReport, summary_lines
from vt_offboard.shadow.run import _NO_EXTRA_REF, Shadow
from vt_offboard.shadow.targets import AutopilotCommand, TargetTap

__all__ = [
    "MAX_VERDICTS",
    "SHADOW_COLUMNS",
    "_ACC_IGNORE",
    "_FORCE",
    "_NAN3",
    "_NO_EXTRA_REF",
    "_POS_IGNORE",
    "_VEL_IGNORE",
    "_ZERO3",
    "AutopilotCommand",
    "ListenOnlyLink",
    "SetpointReference",
    "SetpointSample",
    "Shadow",
    "ShadowConfig",
    "ShadowReport",
    "TargetTap",
    "Vec3",
    "_f3",
    "shadow_may_send",
    "summary_lines",
]
