"""The offboard bridge: telemetry in, the paper's law, SET_ATTITUDE_TARGET out, safely.

Flow: discover the autopilot from its HEARTBEAT (refusing a vehicle another controller flies),
request the streams, read the hover thrust, wait for a position estimate, pre-stream setpoints,
enter OFFBOARD (PX4) or GUIDED (ArduPilot), arm when asked, start the trajectory clock (anchored
at the vehicle), fly until the duration is over, then hand the vehicle to the autopilot's land
(or hold) mode. The loop is event-driven on new attitude samples with a minimum output rate, in
the autopilot's clock. The supervisor decides each cycle whether the law may run; a stale or
invalid state never produces a setpoint.

Who controls the vehicle is :mod:`vt_offboard.authority`'s table: once someone else changes the
mode, disarms, or streams setpoints, the bridge sends nothing more (:class:`TakenOver`, exit 7).
Its own hand-over streams a level-attitude setpoint at the loop rate until the autopilot confirms
the new mode. Stop requests (:mod:`vt_offboard.stop`) are looked at by every wait: before the
vehicle is ours they end the run having commanded nothing; after, they start the hand-over.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import asdict
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from vt_offboard.authority import Control, Event, SetpointEcho
from vt_offboard.control import VectorThrustController
from vt_offboard.errors import (
    CommandRejected,
    FlightAborted,
    FlightRefused,
    ForcedExit,
    LinkTimeout,
    StopRequested,
    TakenOver,
)
from vt_offboard.flight import FlightConfig, FlightLaw, elapsed_s
from vt_offboard.fly_config import FlyConfig, link_plan
from vt_offboard.frames import ned_to_enu
from vt_offboard.mavlink import offboard
from vt_offboard.mavlink.budget import POSITION_STREAMS, unasked_streams
from vt_offboard.mavlink.link import Link, open_flight_link
from vt_offboard.mavlink.session import Session
from vt_offboard.mavlink.telemetry import MSG_ATTITUDE, REDUNDANT_STREAM_HZ, Heartbeat
from vt_offboard.pilot import Pilot
from vt_offboard.preflight import RouteSummary, check_route
from vt_offboard.realtime import collector_paused
from vt_offboard.recorder import FlightRecorder, FlightReport, LiveSink
from vt_offboard.status import Status
from vt_offboard.stop import StopRequest
from vt_offboard.streaming import StreamingMixin
from vt_offboard.supervisor import Supervisor
from vt_offboard.trajectory import Trajectory

__all__ = ["Bridge", "FlyConfig", "SetpointEcho", "link_plan"]

log = logging.getLogger("vt_offboard.bridge")

#: the estimator's status message: PX4's ESTIMATOR_STATUS, ArduPilot's EKF_STATUS_REPORT (193,
#: its own dialect)
ESTIMATOR_STATUS_ID = {"px4": mavlink.MAVLINK_MSG_ID_ESTIMATOR_STATUS, "ardupilot": 193}
#: after a take-over is seen, how long the bridge listens (sending nothing) for the clock going
#: back that tells a reboot from a take-over (s, local clock)
REBOOT_LISTEN_S = 0.2


class Bridge(StreamingMixin):
    """One flight of the law through one autopilot: the session's sequence (discover, streams,
    parameters, checks, pre-stream, mode and arming, the loop, the hand-over) and the sending.
    Each cycle's decision is the :class:`~vt_offboard.pilot.Pilot`'s; who may command the
    vehicle is :mod:`vt_offboard.authority`'s; the log and the report's figures are the
    :class:`~vt_offboard.recorder.FlightRecorder`'s."""

    def __init__(
        self,
        config: FlyConfig,
        controller: VectorThrustController,
        trajectory: Trajectory,
        meta: dict[str, Any] | None = None,
        link: Link | None = None,
        stop: StopRequest | None = None,
        live: LiveSink | None = None,
    ) -> None:
        self.cfg = config
        self.ctrl = controller
        self.traj = trajectory
        self.meta = meta or {}
        self._link = link
        #: stop requests: the CLI's signal handlers record into it; tests call ``record``
        self.stop = stop or StopRequest()
        self.report = FlightReport()
        #: the link budget over a link of known capacity (None: unlimited, UDP); ConfigError
        #: (exit 2) before anything connects when the link cannot carry the law
        self.link_plan = link_plan(config) if link is None else None
        #: the setpoint rate flown (Hz): ``--rate-hz``, or what the link budget leaves
        self.rate_hz = self.link_plan.setpoint_rate_hz if self.link_plan else config.rate_hz
        self.session: Session | None = None
        self.law: FlightLaw | None = None
        self.supervisor = Supervisor(config.limits)
        flight_s = config.duration_s + config.flight.takeoff_s + 120.0  # + set-up, landing
        #: ``live``: the live view (``--live``), fed every logged row off the loop
        self.recorder = FlightRecorder(config.log_dir, config.rate_hz, flight_s, live=live)
        #: what the bridge is doing, for logs, tests and the status line: idle, setup,
        #: prestream, flying, handover, landing, done
        self.phase = "idle"
        self.control = Control.SETUP
        self._streaming = False  # the pre-stream has begun
        self._next_out_ap = -math.inf
        self._abort: str | None = None
        self._t_fly0: float | None = None
        self._prestream_t0: float | None = None
        self.route: RouteSummary | None = None
        self._t_fly_end: float | None = None
        self.pilot: Pilot | None = None
        self._guid_options: int | None = None  # ArduPilot's, as read (or confirmed after a fix)
        self._kind = ""
        self._unasked: set[int] = set()  # streams the plan did not ask for, asked to stop
        self._echo = SetpointEcho()
        self._hb_seen: Heartbeat | None = None  # the last HEARTBEAT the authority rules read
        self._armed_seen = False
        self._entered_wall = -math.inf
        self._mode_before_entry: int | None = None
        self._offboard_confirmed = False
        self._handover_mode: offboard.HandOverMode | None = None
        self._t_flight_start_wall = -math.inf
        self._prev_wall = -math.inf
        self._prev_sample = -math.inf
        #: called with a :class:`~vt_offboard.status.Status` once a second (the CLI's line)
        self.on_status: Callable[[Status], None] | None = None
        self._status_next = -math.inf
        self._status_cycles = 0
        self._wait: tuple[str, float] | None = None  # what a long wait waits for, since when

    @property
    def taken_over(self) -> bool:
        """Someone else has the vehicle (:attr:`Control.TAKEN_OVER`)."""
        return self.control is Control.TAKEN_OVER

    @property
    def stop_requested(self) -> bool:
        """A stop request arrived (signals; tests record one with ``stop.record``)."""
        return self.stop.requested

    # -- public ---------------------------------------------------------------------------------
    def run(self) -> FlightReport:
        """Fly. Raises FlightRefused / CommandRejected / LinkTimeout / FlightAborted /
        TakenOver / ForcedExit; a stop request before the vehicle was ours returns the report
        (outcome ``stopped``), having commanded nothing."""
        link = self._link or self._open_link()
        self.session = s = Session(
            link, lockstep=self.cfg.lockstep, security=self.cfg.security, stop=self.stop
        )
        try:
            with collector_paused():
                self._fly(s)
        except StopRequested:
            self._stop_streaming()
            self.report.outcome = "stopped"
            self.report.reason = f"{self.stop.reason} before the flight: nothing commanded"
            log.warning("%s", self.report.reason)
        except ForcedExit:
            self._stop_streaming()
            self.report.outcome = "forced"
            self.report.reason = (
                f"{self.stop.reason}, then forced: nothing more sent, the vehicle was left to "
                "the autopilot's offboard-loss failsafe"
            )
            raise
        except TakenOver:
            raise
        except BaseException as exc:
            # Every other way out (an error anywhere) hands a vehicle that is ours to its land
            # (or hold) mode before it propagates; a vehicle that is not ours is left alone.
            self._hand_over_on(exc, s)
            raise
        finally:
            if self._link is None:
                link.close()  # first: the tlog's last frames are written, its losses known
            self._finish_report()
        return self.report

    # -- setup ----------------------------------------------------------------------------------
    def _open_link(self) -> Link:
        link, tlog = open_flight_link(
            self.cfg.connect,
            Link,
            system_id=self.cfg.system_id,
            security=self.cfg.security,
            log_dir=self.recorder.log_dir,
        )
        if tlog is not None:
            self.report.tlog_path = str(tlog)
        return link

    def _fly(self, s: Session) -> None:
        cfg = self.cfg
        self.phase = "setup"
        info = s.discover(cfg.discover_timeout_s)
        kind = self._kind = info.kind
        self.report.autopilot = kind
        if kind == "other":
            raise FlightRefused(f"autopilot type {info.autopilot} is neither PX4 nor ArduPilot")
        if cfg.autopilot not in ("auto", kind):
            raise FlightRefused(f"--autopilot {cfg.autopilot} but the HEARTBEAT says {kind}")
        log.info("autopilot: %s (system %d, component %d)", kind, info.system_id, info.component_id)
        if cfg.lockstep and getattr(s.link.transport, "pacer", None) is not None:
            # a lockstep simulator's link model paces in its own (simulated) time; pacing in
            # wall time as well would slow the answers it waits for
            s.link.transport.pacer = None  # type: ignore[attr-defined]
        if self.link_plan is not None and self.link_plan.autopilot != kind:
            # planned before the HEARTBEAT named the autopilot: its own streams now
            self.link_plan = link_plan(cfg, kind)
            assert self.link_plan is not None
            self.rate_hz = self.link_plan.setpoint_rate_hz
        if self.link_plan is not None:
            log.info("link budget:\n%s", self.link_plan)
        self._refuse_if_flown_by_another(s)
        s.on_pass = self._on_pass
        self._request_streams(s)
        self._stop_unasked_streams(s)  # what came meanwhile; the slower ones after the gates
        hover = cfg.hover_thrust
        if hover is None:
            name = "MPC_THR_HOVER" if kind == "px4" else "MOT_THST_HOVER"
            hover = s.read_param(name)
            if hover is None or not 0.05 < hover < 0.95:
                log.warning("no usable %s (%s): starting the hover estimate at 0.5", name, hover)
                hover = 0.5
            log.info("hover thrust from %s: %.4f", name, hover)
        fc = cfg.flight
        lo, hi = fc.hover_bounds
        fc = FlightConfig(**{**asdict(fc), "hover_thrust": float(min(max(hover, lo), hi))})
        self.law = FlightLaw(self.ctrl, self.traj, fc)
        self.pilot = Pilot(self.law, self.supervisor, kind)
        self._wait_position(s)
        self._wait_ready(s)
        self._stop_unasked_streams(s)
        telem = s.telem
        if telem is None:
            raise LinkTimeout("no telemetry from the autopilot")
        hb = telem.heartbeat
        if not cfg.arm and not (hb and hb.armed):
            raise FlightRefused(
                "the vehicle is not armed: arm it from the ground station or pass --arm"
            )
        self._check_route(s)
        if kind == "ardupilot":
            fix = cfg.fix_guid_options and not cfg.dry_run  # a dry run writes no parameter
            self._guid_options = offboard.check_ardupilot_thrust(
                s, fix, would_fix=cfg.fix_guid_options
            )
            self.pilot.guid_options = self._guid_options
        self._open_log(kind)
        if cfg.dry_run:
            self._dry_run_summary(s, hover)
            return
        self._prestream(s)
        self._slow_redundant_streams(s)
        self._enter(s, kind)
        self._start_flight(s)
        self._loop(s)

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
                (mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, r),
                (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, r),
                (mavlink.MAVLINK_MSG_ID_ODOMETRY, r),
                (mavlink.MAVLINK_MSG_ID_HIGHRES_IMU, 50.0),
                (mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 5.0),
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

    def _dry_run_summary(self, s: Session, hover: float) -> None:
        """``--dry-run``: every check passed; what would be flown, for the report (the CLI
        prints it). Nothing that changes the vehicle was sent."""
        assert s.telem is not None
        assert self.route is not None
        hb = s.telem.heartbeat
        r = self.route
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

    def _enter(self, s: Session, kind: str) -> None:
        """OFFBOARD/GUIDED, then arming when asked. Not interruptible: a stop request that
        arrives meanwhile is acted on once the vehicle's state is known (armed: the hand-over;
        not armed: nothing more is commanded)."""
        telem = s.telem
        assert telem is not None  # discover() made it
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

    def _check_route(self, s: Session) -> None:
        """The whole route, anchored where the vehicle is now, against the limits and the law's
        assumptions (:mod:`vt_offboard.preflight`); RouteRejected (exit 2) before anything moves."""
        assert s.telem is not None
        assert self.law is not None
        e = s.telem.est
        self.law.start(e.t_att_s, e.position_ned, e.q_wxyz)  # provisional: re-anchored at take-off
        start = ned_to_enu(e.position_ned)
        self.route = r = check_route(
            self.law,
            (float(start[0]), float(start[1]), float(start[2])),
            self.cfg.duration_s,
            self.cfg.rate_hz,
            self.cfg.limits,
        )
        log.info(
            "route checked (%d samples): %.2f..%.2f m up, %.2f m out, g(t) needs r = (%.2f, %.2f)"
            " m/s², cone α⋆ %.1f°",
            r.samples,
            r.min_height_m,
            r.max_height_m,
            r.max_horizontal_m,
            r.r_xy_needed,
            r.r_z_needed,
            r.alpha_star_deg,
        )

    def _prestream(self, s: Session) -> None:
        """Stream idle/level setpoints for ``prestream_s`` of the autopilot's time, counted from
        the first sample answered (a wall-clock bound guards a clock that stands still)."""
        assert s.telem is not None
        self.phase = "prestream"
        self._streaming = True
        self._prestream_t0 = None
        wall_end = time.monotonic() + 5.0 + 2.0 * self.cfg.prestream_s
        while time.monotonic() < wall_end:
            s.spin(0.005)
            t0 = self._prestream_t0
            now = s.telem.clock.now(time.monotonic())
            if t0 is not None and elapsed_s(now, t0) >= self.cfg.prestream_s:
                return
        raise LinkTimeout("the autopilot's clock did not advance while pre-streaming setpoints")

    def _slow_redundant_streams(self, s: Session) -> None:
        """Ask for :meth:`Telemetry.redundant_streams` at ``REDUNDANT_STREAM_HZ``: after the
        pre-stream, when the preferred streams have shown that they flow at the asked rate."""
        assert s.telem is not None
        if self.link_plan is not None:
            return  # the plan has set every stream's rate already
        for msg_id in s.telem.redundant_streams():
            if s.set_interval(msg_id, REDUNDANT_STREAM_HZ):
                log.info(
                    "%s slowed to %g Hz: %s carries the same",
                    mavlink.mavlink_map[msg_id].msgname,
                    REDUNDANT_STREAM_HZ,
                    "ATTITUDE_QUATERNION" if msg_id == MSG_ATTITUDE else "ODOMETRY",
                )

    def _wait_position(self, s: Session) -> None:
        """Wait ``position_timeout_s`` of the autopilot's time for a position and an attitude (a
        simulator slowed down by a busy machine gets its time), with a wall-clock bound for an
        autopilot whose clock does not run at all."""
        assert s.telem is not None
        wall_end = time.monotonic() + 4 * self.cfg.position_timeout_s + 10.0
        t0: float | None = None
        while time.monotonic() < wall_end:
            with self._waiting("waiting for a position estimate"):
                s.spin(0.02)
            if s.telem.est.has_position and s.telem.est.has_attitude:
                return
            now = s.telem.clock.t_last_s
            if now is not None:
                t0 = now if t0 is None else t0
                if now - t0 >= self.cfg.position_timeout_s:
                    break
        raise FlightRefused(
            "no position estimate (LOCAL_POSITION_NED or ODOMETRY) within "
            f"{self.cfg.position_timeout_s:g} s"
        )

    def _wait_ready(self, s: Session) -> None:
        """The health gates (:meth:`~vt_offboard.mavlink.health.Health.not_ready`): a vehicle
        that is not ready yet is waited for, up to ``wait_ready_s`` of its time from the start
        of the wait, saying what is awaited; then FlightRefused (exit 5) with every reason."""
        assert s.telem is not None
        opts = self.cfg.health
        t0 = s.telem.clock.now(time.monotonic())
        wall_end = time.monotonic() + 4 * self.cfg.wait_ready_s + 10.0
        said: list[str] = []
        # a moment for the streams just asked for to bring their first samples
        settle_end = t0 + 1.5
        while True:
            now = s.telem.clock.now(time.monotonic())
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

    def _open_log(self, kind: str) -> None:
        meta = {
            "source": "fly",
            "autopilot": kind,
            "connect": self.cfg.connect,
            "rate_hz": self.cfg.rate_hz,
            "flight": asdict(self.cfg.flight),
            "limits": asdict(self.cfg.limits),
            "xi_eps": self.ctrl.v_theta.eps,  # ξ's bound, for the Foxglove views (issue 21)
            **self.meta,
        }
        self.report.log_path = self.recorder.open(meta)

    def _start_flight(self, s: Session) -> None:
        assert s.telem is not None
        assert self.law is not None
        e = s.telem.est
        now = s.telem.clock.now(time.monotonic())
        anchor = self.law.start(now, e.position_ned, e.q_wxyz)
        self.supervisor.arm_fence(e.position_ned)
        self._t_fly0 = now
        self.recorder.note_anchor(anchor, self.supervisor.start_enu)
        self.phase = "flying"
        log.info(
            "trajectory started at autopilot time %.3f s, anchored at %s, yaw %.1f°",
            now,
            anchor.origin_enu,
            math.degrees(anchor.yaw_enu),
        )

    # -- authority --------------------------------------------------------------------------------

    # -- the loop -------------------------------------------------------------------------------
    def _loop(self, s: Session) -> None:
        assert s.telem is not None
        assert self._t_fly0 is not None
        self._t_flight_start_wall = time.monotonic()
        reboots = s.telem.reboots
        self._prev_wall = time.monotonic()
        self._prev_sample = s.telem.est.t_att_s
        end_reason: str | None = None
        while self.control is Control.OURS:
            s.spin(self._wait_s())  # ForcedExit propagates: nothing more is sent
            if self.control is not Control.OURS:
                break  # taken over during the pass: nothing more is sent
            wall = time.monotonic()
            now = s.telem.clock.now(wall)
            self._note_stall(s, wall)
            if s.telem.reboots != reboots:
                self._abort = "the autopilot rebooted (its clock went back)"
                self.report.outcome = "link"
                break
            age = s.telem.link_age_s(wall)
            if age > self.cfg.heartbeat_timeout_s:
                self._abort = (
                    f"nothing from the autopilot for {self.cfg.heartbeat_timeout_s:g} s: link lost"
                )
                self.report.outcome = "link"
                break
            why = s.health.in_flight(now, self.cfg.health)
            if why is not None and self._abort is None:
                log.error("health: %s: handing the vehicle over", why)
                self.report.outcome, end_reason = "health", why
                break
            if self._abort:
                self.report.outcome = "aborted"
                end_reason = self._abort
                break
            if self.stop.requested:
                self.report.outcome, end_reason = "interrupted", self.stop.reason
                break
            # elapsed_s: the same verdict at the same sample wherever the clock started; 1 µs
            # of slack for a duration + take-off sum that lands a hair above a whole step
            if elapsed_s(now, self._t_fly0) >= self.cfg.duration_s + self.law_takeoff_s - 1e-6:
                self.report.outcome = "completed"
                end_reason = f"flew {self.cfg.duration_s:g} s"
                break
        self._t_fly_end = s.telem.clock.now(time.monotonic())
        if self.control is Control.TAKEN_OVER:
            # A rebooted autopilot shows first as a disarmed vehicle in its boot mode, before
            # its clock is seen to go back (REBOOT_CONFIRM_S): listen a moment longer, sending
            # nothing, to tell the two apart.
            end = time.monotonic() + REBOOT_LISTEN_S
            while time.monotonic() < end and s.telem.reboots == reboots:
                s.spin(0.01)
            if s.telem.reboots == reboots:
                raise TakenOver(self.report.reason)
            self.report.outcome = "link"
            self._abort = "the autopilot rebooted (its clock went back)"
        if self.report.outcome == "link":
            # nothing to hand over through a dead link: silence lets the autopilot's own
            # offboard-loss failsafe act (its timeouts are the ones it was configured with)
            self._streaming = False
            self.control = Control.HANDED_OVER
            self.phase = "done"
            self.report.reason = self._abort or ""
            raise LinkTimeout(self.report.reason)
        self.report.reason = end_reason or ""
        self._hand_over(s)
        if self.taken_over:
            raise TakenOver(self.report.reason)
        if self._abort:
            raise FlightAborted(self._abort)

    def _note_stall(self, s: Session, wall: float) -> None:
        """A pass that came late: counted and reported, not a reason to end the flight (the
        stale rule guards what the late pass computes from). A stall shows twice: as wall time
        between passes (scaled by the clock model's speed estimate) and as the autopilot's own
        time the samples queued meanwhile span; the smaller is taken, so that neither a wrong
        speed estimate nor an autopilot that paused is taken for a stall."""
        assert s.telem is not None
        t_sample = s.telem.est.t_att_s
        queued = t_sample - self._prev_sample if math.isfinite(self._prev_sample) else 0.0
        stall = min((wall - self._prev_wall) * s.telem.clock.rate, max(queued, 0.0))
        self._prev_wall, self._prev_sample = wall, t_sample
        if not self.cfg.lockstep and stall > self.cfg.limits.stale_s:
            self.report.loop_stalls += 1
            self.report.max_stall_s = max(self.report.max_stall_s, stall)
            log.warning("the control loop stalled for %.2f s of the autopilot's time", stall)

    # -- every pass of the receive loop -----------------------------------------------------------

    # -- the report -----------------------------------------------------------------------------
    def _finish_report(self) -> None:
        r = self.report
        s = self.session
        if s is not None:
            r.link_counters = dict(s.link.counters)
            if s.telem is not None:
                r.rejected_samples = dict(s.telem.rejected)
        if self._t_fly0 is not None and self._t_fly_end is not None:
            r.flight_time_s = float(self._t_fly_end - self._t_fly0)
        if self.law is not None:
            r.hover_thrust = self.law.hover
            r.drag_per_mass = self.law.drag_per_mass
        r.authority = self.control.value
        self.recorder.finish(r, s.link.tlog_stats() if s is not None else {})
