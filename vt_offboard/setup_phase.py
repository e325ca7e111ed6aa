"""The bridge's set-up, before its loop: the vehicle refused when another controller flies it,
the streams asked (and those the plan did not ask for, stopped), the gates waited for (a
position estimate, the vehicle's health), the whole route checked, the log opened, ``--dry-run``'s
summary, the pre-stream, the redundant streams slowed, the entry (OFFBOARD/GUIDED, arming) and
the route's clock started at the vehicle.

A part of :class:`vt_offboard.bridge.Bridge` (its state is the bridge's, declared below); the
steps ``shadow`` shares are :mod:`vt_offboard.attach`'s.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import asdict
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from vt_offboard.attach import (
    ESTIMATOR_STATUS_ID,
    REBOOTED,
    estimate_streams,
    log_settings,
    wait_estimate,
)
from vt_offboard.authority import Control, Event
from vt_offboard.control import VectorThrustController
from vt_offboard.errors import (
    CommandRejected,
    FlightRefused,
    LinkTimeout,
    StopRequested,
    TakenOver,
    required,
)
from vt_offboard.flight import FlightLaw, elapsed_s
from vt_offboard.frames import ned_to_enu
from vt_offboard.handover import HandOverMixin
from vt_offboard.mavlink import offboard
from vt_offboard.mavlink.budget import POSITION_STREAMS, LinkPlan, unasked_streams
from vt_offboard.mavlink.session import Session
from vt_offboard.mavlink.telemetry import MSG_ATTITUDE, REDUNDANT_STREAM_HZ
from vt_offboard.preflight import RouteSummary, check_route
from vt_offboard.recorder import FlightRecorder
from vt_offboard.stop import StopRequest
from vt_offboard.supervisor import Supervisor

log = logging.getLogger("vt_offboard.bridge")

#: wall time (s) the autopilot's clock may stand still while we pre-stream before the link is
#: taken for stopped (and before a first sample, this plus twice ``prestream_s``); far beyond
#: a lockstep step
PRESTREAM_STALL_S = 5.0
#: wall time (s) the pre-stream may take at most, however slowly the clock advances (the
#: default 1 s of it at a hundredth of real time)
PRESTREAM_WALL_MAX_S = 120.0


class SetUpMixin(HandOverMixin):
    """The set-up's steps, in the order :meth:`Bridge._fly` takes them, on the bridge's state."""

    # the bridge's state these read and write (set in Bridge.__init__)
    ctrl: VectorThrustController
    meta: dict[str, Any]
    stop: StopRequest
    link_plan: LinkPlan | None
    rate_hz: float
    law: FlightLaw | None
    supervisor: Supervisor
    recorder: FlightRecorder
    route: RouteSummary | None
    _guid_options: int | None
    _unasked: set[int]
    _prestream_t0: float | None
    _t_fly0: float | None

    def _refuse_if_flown_by_another(self, s: Session) -> None:
        """One controller at a time: a vehicle already armed in OFFBOARD/GUIDED is being flown
        by another controller. Refused (exit 5) unless ``--take-over`` says to take it."""
        hb = s.telem.heartbeat if s.telem else None
        if hb is None or not (hb.armed and offboard.is_offboard(self._kind, hb.custom_mode)):
            return
        mode = offboard.mode_name(self._kind, hb.custom_mode)
        if not self.cfg.take_over:
            raise FlightRefused(
                f"the vehicle is already armed in {mode}: another controller is flying it. "
                "Stop that one first, or pass --take-over to take the vehicle from it"
            )
        log.warning("the vehicle is armed in %s under another controller: taking it over", mode)

    def _request_streams(self, s: Session) -> None:
        """The streams the law flies on at the setpoint rate and the others at theirs: over a
        link of known capacity (a serial port's baud, ``--link-bytes-per-s``) the link budget's
        plan (:func:`~vt_offboard.mavlink.budget.plan_link`, made before the link opened);
        over UDP every position stream at the setpoint rate, the redundant one slowed once the
        preferred one shows that it flows (:meth:`_slow_redundant_streams`)."""
        plan = self.link_plan
        r = self.rate_hz
        if plan is None:
            wanted = [
                *estimate_streams(r),
                # the health gates: sensors and battery, the GPS fix, the estimator's flags
                (mavlink.MAVLINK_MSG_ID_SYS_STATUS, 2.0),
                (mavlink.MAVLINK_MSG_ID_BATTERY_STATUS, 1.0),
                (mavlink.MAVLINK_MSG_ID_GPS_RAW_INT, 2.0),
                (ESTIMATOR_STATUS_ID[self._kind], 5.0),
                # the setpoint the autopilot follows: another controller's shows there
                (mavlink.MAVLINK_MSG_ID_ATTITUDE_TARGET, 10.0),
            ]
        else:
            # the position stream not flown on is stopped, not slowed: the telemetry would take
            # ODOMETRY, once seen, over the LOCAL_POSITION_NED the plan flies on
            wanted = [
                (i, 0.0 if i in POSITION_STREAMS and i != plan.position_msg_id else hz)
                for i, hz in plan.stream_rates_hz.items()
                if i != mavlink.MAVLINK_MSG_ID_HEARTBEAT
            ]
            # the autopilot's own defaults the bridge does not read: they count against the link
            for i in plan.streams_off:
                s.set_interval(i, 0.0, quiet=True)
                self._unasked.add(i)
        for msg_id, hz in wanted:
            ok = s.set_interval(msg_id, hz)
            if not ok and plan is not None and msg_id == plan.position_msg_id:
                # the planned position stream refused (ArduPilot has no ODOMETRY): the other
                other = next(i for i in POSITION_STREAMS if i != msg_id)
                log.warning("flying on %s instead", mavlink.mavlink_map[other].msgname)
                s.set_interval(other, r)

    def _stop_unasked_streams(self, s: Session) -> None:
        """Over a planned link, ask the autopilot to stop every stream it sent that the plan did
        not ask for (its link's defaults, seen since discovery): they would share the link with
        the plan's, and PX4 slows every stream of a serial link alike to fit its data rate."""
        plan = self.link_plan
        if plan is None:
            return
        unasked = [i for i in unasked_streams(s.seen_msg_ids, plan) if i not in self._unasked]
        self._unasked.update(unasked)  # each asked once: a refusal (not a stream) stays one
        stopped = [i for i in unasked if s.set_interval(i, 0.0, quiet=True)]
        if unasked:
            log.info(
                "streams the plan did not ask for: %d, %d stopped (%s)",
                len(unasked),
                len(stopped),
                ", ".join(str(i) for i in stopped),
            )

    def _wait_position(self, s: Session) -> None:
        """Wait ``position_timeout_s`` of the autopilot's time for a position and an attitude (a
        simulator slowed down by a busy machine gets its time), with a wall-clock bound for an
        autopilot whose clock does not run at all."""

        def spin() -> None:
            with self._waiting("waiting for a position estimate"):
                s.spin(0.02)

        if wait_estimate(s, self.cfg.position_timeout_s, spin):
            return
        raise FlightRefused(
            "no position estimate (LOCAL_POSITION_NED or ODOMETRY) within "
            f"{self.cfg.position_timeout_s:g} s"
        )

    def _wait_ready(self, s: Session) -> None:
        """The health gates (:meth:`~vt_offboard.mavlink.health.Health.not_ready`): a vehicle
        that is not ready yet is waited for, up to ``wait_ready_s`` of its time from the start
        of the wait, saying what is awaited; then FlightRefused (exit 5) with every reason."""
        telem = s.telemetry()
        opts = self.cfg.health
        t0 = telem.clock.now(time.monotonic())
        wall_end = time.monotonic() + 4 * self.cfg.wait_ready_s + 10.0
        said: list[str] = []
        # a moment for the streams just asked for to bring their first samples
        settle_end = t0 + 1.5
        while True:
            now = telem.clock.now(time.monotonic())
            reasons = s.health.not_ready(self._kind, opts)
            if not reasons and now >= settle_end:
                break
            if reasons and reasons != said and now >= settle_end:
                log.warning("waiting for the vehicle to be ready: %s", "; ".join(reasons))
                said = reasons
            if now - t0 >= self.cfg.wait_ready_s or time.monotonic() > wall_end:
                raise FlightRefused(
                    f"not ready after {self.cfg.wait_ready_s:g} s: {'; '.join(reasons)}"
                )
            what = f"waiting for: {reasons[0]}" if reasons else "reading the vehicle's health"
            with self._waiting(what):
                s.spin(0.02)
        for note in s.health.notes(self._kind, opts):
            log.info("health: %s", note)
        self.report.health_start = s.health.snapshot()

    def _check_route(self, s: Session) -> None:
        """The whole route, anchored where the vehicle is now, against the limits and the law's
        assumptions (:mod:`vt_offboard.preflight`); RouteRejected (exit 2) before anything moves."""
        telem = s.telemetry()
        law = required(self.law, "the law (the setup)")
        e = telem.est
        law.start(e.t_att_s, e.position_ned, e.q_wxyz)  # provisional: re-anchored at take-off
        start = ned_to_enu(e.position_ned)
        self.route = r = check_route(
            law,
            (float(start[0]), float(start[1]), float(start[2])),
            self.cfg.duration_s,
            self.cfg.rate_hz,
            self.cfg.limits,
        )
        log.info(
            "route checked (%d samples): %.2f..%.2f m up, %.2f m out, g(t) needs r = (%.2f, %.2f)"
            " m/s² (ŵ's bound (%g, %g) included), cone α⋆ %.1f°",
            r.samples,
            r.min_height_m,
            r.max_height_m,
            r.max_horizontal_m,
            r.r_xy_needed,
            r.r_z_needed,
            *r.w_bound_m_s2,
            r.alpha_star_deg,
        )

    def _open_log(self, kind: str) -> None:
        meta = {
            "source": "fly",
            "autopilot": kind,
            **log_settings(self.cfg),
            "xi_eps": self.ctrl.v_theta.eps,  # ξ's bound, for the Foxglove views (issue 21)
            # what the pre-flight check found: g + ŵ's box and its cone α⋆ (the replay's)
            "route": None if self.route is None else asdict(self.route),
            **self.meta,
        }
        self.report.log_path = self.recorder.open(meta)

    def _dry_run_summary(self, s: Session, hover: float) -> None:
        """``--dry-run``: every check passed; what would be flown, for the report (the CLI
        prints it). Nothing that changes the vehicle was sent."""
        telem = s.telemetry()
        r = required(self.route, "the route (the setup)")
        hb = telem.heartbeat
        ctrl = self.ctrl
        self.report.outcome = "dry_run"
        self.report.reason = "every check passed; nothing was sent that changes the vehicle"
        self.report.dry_run = {
            "autopilot": self._kind,
            "mode": self._mode_now(),
            "armed": bool(hb and hb.armed),
            "would_arm": self.cfg.arm and not (hb and hb.armed),
            "hover_thrust": hover,
            "setpoint_rate_hz": self.rate_hz,
            "link_plan": str(self.link_plan) if self.link_plan else "UDP: unlimited",
            "route": asdict(r),
            "law_r_xy_m_s2": ctrl.g_box[0],
            "law_r_z_m_s2": ctrl.g_box[1],
            "u_inf_xy_m_s2": ctrl.law.u_inf[0],
            "u_inf_z_m_s2": ctrl.law.u_inf[1],
            "guid_options": self._guid_options,
        }
        self.phase = "done"
        self._streaming = False

    def _prestream(self, s: Session) -> None:
        """Stream idle/level setpoints for ``prestream_s`` of the autopilot's time, counted from
        the first sample answered. A link that has stopped is a LinkTimeout naming how: no
        sample answered in ``PRESTREAM_STALL_S`` + 2 × ``prestream_s``, a clock that stands
        still for ``PRESTREAM_STALL_S`` of wall time, an autopilot that rebooted. A clock that
        advances slowly is a loaded lockstep simulator, waited for (a fixed wall-clock budget
        failed a lockstep flight under a datagram flood at a load average of 8), up to
        ``PRESTREAM_WALL_MAX_S``."""
        telem = s.telemetry()
        self.phase = "prestream"
        self._streaming = True
        self._prestream_t0 = None
        reboots = telem.reboots
        start = time.monotonic()
        stall_end = start + PRESTREAM_STALL_S
        latest = -math.inf
        while True:
            s.spin(0.005)
            wall = time.monotonic()
            t0 = self._prestream_t0
            now = telem.clock.now(wall)
            if t0 is not None and elapsed_s(now, t0) >= self.cfg.prestream_s:
                return
            if math.isfinite(now) and now != latest:  # any change: a clock set back moves too
                latest, stall_end = now, wall + PRESTREAM_STALL_S
            why = ""
            if telem.reboots != reboots:
                why = f"{REBOOTED} while pre-streaming setpoints"
            elif t0 is None:
                if wall - start >= PRESTREAM_STALL_S + 2 * self.cfg.prestream_s:
                    why = f"no attitude sample to answer in {wall - start:.1f} s of pre-streaming"
            else:
                done = f"{elapsed_s(now, t0):.3f} of {self.cfg.prestream_s} s of its time"
                if wall >= stall_end:
                    why = (
                        f"the autopilot's clock stood still for {PRESTREAM_STALL_S:g} s while "
                        f"pre-streaming setpoints ({done} in {wall - start:.1f} s of wall time)"
                    )
                elif wall - start >= PRESTREAM_WALL_MAX_S:
                    why = (
                        f"the pre-stream took {PRESTREAM_WALL_MAX_S:g} s of wall time for {done}: "
                        "the autopilot's clock runs too slowly"
                    )
            if why:
                raise LinkTimeout(why)

    def _slow_redundant_streams(self, s: Session) -> None:
        """Ask for :meth:`Telemetry.redundant_streams` at ``REDUNDANT_STREAM_HZ``: after the
        pre-stream, when the preferred streams have shown that they flow at the asked rate."""
        telem = s.telemetry()
        if self.link_plan is not None:
            return  # the plan has set every stream's rate already
        for msg_id in telem.redundant_streams():
            if s.set_interval(msg_id, REDUNDANT_STREAM_HZ):
                log.info(
                    "%s slowed to %g Hz: %s carries the same",
                    mavlink.mavlink_map[msg_id].msgname,
                    REDUNDANT_STREAM_HZ,
                    "ATTITUDE_QUATERNION" if msg_id == MSG_ATTITUDE else "ODOMETRY",
                )

    def _enter(self, s: Session, kind: str) -> None:
        """OFFBOARD/GUIDED, then arming when asked. Not interruptible: a stop request that
        arrives meanwhile is acted on once the vehicle's state is known (armed: the hand-over;
        not armed: nothing more is commanded)."""
        telem = s.telemetry()
        s.check_stop()
        if self.control is Control.TAKEN_OVER:  # another controller showed during the set-up
            raise TakenOver(self.report.reason)
        s.interruptible = False
        hb = telem.heartbeat
        self._mode_before_entry = hb.custom_mode if hb else None
        try:
            offboard.set_offboard_mode(s, kind)
            hb = telem.heartbeat
            armed = bool(hb and hb.armed)
            if self.stop.requested and not armed:
                raise StopRequested(self.stop.reason)
            if self.cfg.arm and not armed:
                offboard.arm(s)
        except (CommandRejected, LinkTimeout):
            self._streaming = False  # nothing is sent after a refusal
            self.phase = "done"
            raise
        self._entered_wall = time.monotonic()
        self._apply(Event.ENTERED)

    def _start_flight(self, s: Session) -> None:
        telem = s.telemetry()
        law = required(self.law, "the law (the setup)")
        e = telem.est
        now = telem.clock.now(time.monotonic())
        anchor = law.start(now, e.position_ned, e.q_wxyz)
        self.supervisor.arm_fence(e.position_ned, s.landed_state)
        self._t_fly0 = now
        self.recorder.note_anchor(anchor, self.supervisor.start_enu)
        self.phase = "flying"
        log.info(
            "trajectory started at autopilot time %.3f s, anchored at %s, yaw %.1f°",
            now,
            anchor.origin_enu,
            math.degrees(anchor.yaw_enu),
        )
