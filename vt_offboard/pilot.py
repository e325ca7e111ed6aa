"""The per-cycle flight decision as one pure step: estimate and time in, a typed command out.

``Pilot.decide(estimate, now, landed_state) -> Decision``, the way a controller is
``f(state, reference, config) -> command``: it owns the flight law, the safety supervisor and
the fallback / idle / level policy, and returns one :class:`AttitudeTarget` (what
SET_ATTITUDE_TARGET carries, NED/FRD) with the action and its reason. It does no I/O and reads
no clock (time is the autopilot's, handed in), so every safety rule is a socket-free table test.
The bridge only sequences the session, sends the command, and logs.

Policy, in order (the supervisor's rules, :mod:`vt_offboard.supervisor`):
1. missing, stale or rejected data → FALLBACK: level attitude at the hover thrust;
2. the tilt cone, the geofence → LAND at once;
3. the law (:class:`vt_offboard.flight.FlightLaw`); a state it refuses → FALLBACK;
4. the in-flight guards on its result (tracking error, ground contact, no lift-off) → LAND;
5. otherwise FLY: normalised thrust + FRD body rates (type mask 128).
Every FALLBACK reason shares one timer: lasting ``fallback_s`` it becomes LAND.

The law runs once per attitude sample. A cycle with no new sample since it last flew (the
bridge's timer, when a sample is late) passes rules 1–2 at its own time and then holds the
law's last command (a zero-order hold, marked ``held``; the guards, rule 4, run again on the
next sample, at most ``stale_s`` later), rather than running the law on that sample's attitude
and velocity against a reference moved on: measured on ArduCopter SITL's logs (11 flights, 1256
such cycles) the recomputed command was 16 mrad/s (median; 38 at p95) from the command
interpolated between its fresh neighbours, the held one 6.6 (23 at p95); the recomputed ones
were the outliers ArduCopter's input shaping then slewed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from vt_offboard.errors import InvalidStateError
from vt_offboard.flight import Cycle, FlightLaw, elapsed_s
from vt_offboard.frames import q_wxyz_level, yaw_ned_from_q
from vt_offboard.mavlink.offboard import level_thrust
from vt_offboard.mavlink.telemetry import Estimate
from vt_offboard.supervisor import Action, Supervisor, Verdict

#: SET_ATTITUDE_TARGET type masks: body rates + thrust (attitude ignored); attitude + thrust
TYPE_MASK_RATES = mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE  # 128
TYPE_MASK_ATTITUDE = (
    mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
    | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
    | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE
)
#: the attitude field of a rates command (ignored by the type mask)
_Q_NONE = (1.0, 0.0, 0.0, 0.0)
#: a position sample older than this is not brought forward to the cycle's time (s)
_IMU_FRESH_S = 0.2


class AttitudeTarget(NamedTuple):
    """What one SET_ATTITUDE_TARGET carries: its type mask, the attitude ``q_wxyz`` (body FRD to
    NED), the body rates (FRD, rad/s) and the normalised thrust (0..1). (A NamedTuple: one is
    made every cycle, and a frozen dataclass costs microseconds to make.)"""

    type_mask: int
    q_wxyz: tuple[float, float, float, float]
    rates_frd: tuple[float, float, float]
    thrust_norm: float

    @classmethod
    def rates(cls, rates_frd: Sequence[float] | np.ndarray, thrust_norm: float) -> AttitudeTarget:
        """Body rates + thrust (type mask 128): what the law flies."""
        r0, r1, r2 = rates_frd
        return cls(TYPE_MASK_RATES, _Q_NONE, (float(r0), float(r1), float(r2)), thrust_norm)

    @classmethod
    def level(cls, yaw_ned_rad: float, thrust_norm: float) -> AttitudeTarget:
        """Level attitude at a heading, rates ignored: the safe command."""
        q = q_wxyz_level(yaw_ned_rad)
        return cls(
            TYPE_MASK_ATTITUDE,
            (float(q[0]), float(q[1]), float(q[2]), float(q[3])),
            (0.0, 0.0, 0.0),
            thrust_norm,
        )

    @classmethod
    def idle(cls) -> AttitudeTarget:
        """Zero rates, zero thrust: on the ground."""
        return cls(TYPE_MASK_RATES, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0)

    def is_finite(self) -> bool:
        """Every field finite (the attitude, the rates, the thrust): what may go on the wire."""
        (q0, q1, q2, q3), (r0, r1, r2) = self.q_wxyz, self.rates_frd
        return math.isfinite(q0 + q1 + q2 + q3 + r0 + r1 + r2 + self.thrust_norm)


class Decision(NamedTuple):
    """One cycle's outcome: the action, the command to send (None for LAND: hand over), why, the
    law's evaluation when it ran (for the log), and whether it is the law's last decision held
    on a cycle without a new attitude sample (its ``cycle`` then that earlier evaluation's)."""

    action: Action
    command: AttitudeTarget | None
    reason: str = ""
    cycle: Cycle | None = None
    held: bool = False


class Pilot:
    """The flight law + the supervisor + the fallback policy, for one flight.

    ``autopilot`` (``px4`` / ``ardupilot``) and ``guid_options`` (ArduPilot's GUID_OPTIONS as
    read, None when unknown) decide what thrust holds altitude in a level command
    (:func:`vt_offboard.mavlink.offboard.level_thrust`)."""

    def __init__(
        self,
        law: FlightLaw,
        supervisor: Supervisor,
        autopilot: str = "px4",
        guid_options: int | None = None,
    ) -> None:
        self.law = law
        self.supervisor = supervisor
        self.autopilot = autopilot
        self.guid_options = guid_options
        #: the attitude sample the law last flew on (its t_att_s), and that decision
        self._held: tuple[float, Decision] | None = None

    def off(self, est: Estimate) -> AttitudeTarget:
        """The safe command: level at the current heading, the thrust that holds altitude."""
        thrust = level_thrust(self.autopilot, self.guid_options, self.law.hover)
        return AttitudeTarget.level(float(yaw_ned_from_q(est.q_wxyz)), thrust)

    def prestream(self, est: Estimate, landed_state: int, armed: bool) -> AttitudeTarget:
        """Before the flight: idle when disarmed or on the ground (MAV_LANDED_STATE_ON_GROUND),
        the safe command otherwise. An armed vehicle whose landed state is unknown (0: no
        EXTENDED_SYS_STATE yet) is taken to be airborne: zero thrust would drop it."""
        if not armed or landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND:
            return AttitudeTarget.idle()
        return self.off(est)

    def decide(self, est: Estimate, now_s: float, landed_state: int) -> Decision:
        """The decision for the estimate at autopilot time ``now_s`` (s); ``landed_state`` is the
        autopilot's MAV_LANDED_STATE (0: unknown)."""
        sup = self.supervisor
        verdict = sup.check(est, now_s)
        if verdict.action is not Action.FLY:
            return self._unsafe(verdict, est)
        held = self._held
        if held is not None and held[0] == est.t_att_s:
            # no new attitude sample: the law's last decision, marked held (the docstring; made
            # here, not on every cycle the law flies: _replace costs ~1 µs, 3 % of a decision)
            return held[1]._replace(held=True)
        start = sup.start_enu
        start_up = start[2] if start is not None else 0.0
        pn, pe, pd = est.position_ned
        vel = est.velocity_ned
        vn, ve, vd = vel
        height = -pd - start_up
        airborne = landed_state == mavlink.MAV_LANDED_STATE_IN_AIR or height > 0.3
        imu = est.accel_frd if now_s - est.t_imu_s < _IMU_FRESH_S else None
        # Position streams are slower than attitude: bring the position to the cycle's time with
        # its velocity (the supervisor bounds the age), or a moving reference would see a
        # saw-tooth error of v × (sample age).
        age = elapsed_s(now_s, est.t_pos_s)
        age = age if age > 0.0 else 0.0  # max(0, age), NaN included
        pos_now = (pn + vn * age, pe + ve * age, pd + vd * age)
        try:
            cyc = self.law.step(now_s, pos_now, vel, est.q_wxyz, est.rates_frd, imu, airborne)
        except InvalidStateError as exc:
            return self._unsafe(sup.refuse(str(exc), now_s), est)  # counts toward fallback_s
        p0, p1, p2 = cyc.p
        guard = sup.guard(
            math.sqrt(p0 * p0 + p1 * p1 + p2 * p2),
            height,
            -vd,
            cyc.p_ref_enu[2] - start_up,
            landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND,
            cyc.t_traj_s,
        )
        if guard is not None:
            self.law.interrupt()
            self._held = None
            return Decision(guard.action, None, guard.reason, cyc)
        cmd = AttitudeTarget.rates(cyc.rates_frd, cyc.thrust_norm)
        if not cmd.is_finite():  # the last check before the wire: never a NaN to the vehicle
            why = f"non-finite setpoint (rates {cmd.rates_frd}, thrust {cmd.thrust_norm})"
            return self._unsafe(sup.refuse(why, now_s), est)
        d = Decision(Action.FLY, cmd, "", cyc)
        self._held = (est.t_att_s, d)
        return d

    def _unsafe(self, verdict: Verdict, est: Estimate) -> Decision:
        # the law's command is not flown this cycle: its observer starts again when it next
        # flies (the reset rule, vt_offboard.flight.law), and nothing is held
        self.law.interrupt()
        self._held = None
        if verdict.action is Action.FALLBACK:
            off = self.off(est)
            return Decision(Action.FALLBACK, off if off.is_finite() else None, verdict.reason)
        return Decision(Action.LAND, None, verdict.reason)
