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

The rooms of a flight: this module is the sequence, the loop's end checks and the report; the
set-up's steps are :mod:`vt_offboard.setup_phase`'s, each pass's sending and the status line
:mod:`vt_offboard.streaming`'s, the authority watch and the hand-over
:mod:`vt_offboard.handover`'s; what ``shadow`` shares, :mod:`vt_offboard.attach`'s.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import asdict
from typing import Any

from vt_offboard.attach import (
    ESTIMATOR_STATUS_ID,
    REBOOTED,
    clamp_hover,
    link_ended,
    read_hover_thrust,
)
from vt_offboard.authority import Control, SetpointEcho
from vt_offboard.control import VectorThrustController
from vt_offboard.errors import (
    FlightAborted,
    FlightRefused,
    ForcedExit,
    LinkTimeout,
    StopRequested,
    TakenOver,
    required,
)
from vt_offboard.flight import FlightConfig, FlightLaw, elapsed_s
from vt_offboard.fly_config import FlyConfig, link_plan
from vt_offboard.mavlink import offboard
from vt_offboard.mavlink.link import Link, open_flight_link
from vt_offboard.mavlink.session import Session
from vt_offboard.mavlink.telemetry import Heartbeat
from vt_offboard.pilot import Pilot
from vt_offboard.preflight import RouteSummary
from vt_offboard.realtime import collector_paused
from vt_offboard.recorder import FlightRecorder, FlightReport, LiveSink
from vt_offboard.setup_phase import SetUpMixin
from vt_offboard.status import Status
from vt_offboard.stop import StopRequest
from vt_offboard.streaming import StreamingMixin
from vt_offboard.supervisor import Supervisor
from vt_offboard.trajectory import Trajectory

__all__ = [
    "ESTIMATOR_STATUS_ID",
    "REBOOT_LISTEN_S",
    "Bridge",
    "FlyConfig",
    "SetpointEcho",
    "link_plan",
]

log = logging.getLogger("vt_offboard.bridge")

#: after a take-over is seen, how long the bridge listens (sending nothing) for the clock going
#: back that tells a reboot from a take-over (s, local clock)
REBOOT_LISTEN_S = 0.2


class Bridge(SetUpMixin, StreamingMixin):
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

    # -- the set-up's sequence (its steps: setup_phase.py) -----------------------------------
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
            self.rate_hz = required(self.link_plan, "the link plan").setpoint_rate_hz
        if self.link_plan is not None:
            log.info("link budget:\n%s", self.link_plan)
        self._refuse_if_flown_by_another(s)
        s.on_pass = self._on_pass
        self._request_streams(s)
        self._stop_unasked_streams(s)  # what came meanwhile; the slower ones after the gates
        hover = read_hover_thrust(s, kind, cfg.hover_thrust, log)
        fc = cfg.flight
        fc = FlightConfig(**{**asdict(fc), "hover_thrust": clamp_hover(hover, fc.hover_bounds)})
        self.law = FlightLaw(self.ctrl, self.traj, fc)
        self.pilot = Pilot(self.law, self.supervisor, kind)
        self._echo.slew = kind == "ardupilot"  # its report is its slewed target (SetpointEcho)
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

    # -- the loop -------------------------------------------------------------------------------
    def _loop(self, s: Session) -> None:
        telem = s.telemetry()
        t_fly0 = required(self._t_fly0, "the flight's start")
        self._t_flight_start_wall = time.monotonic()
        reboots = telem.reboots
        self._prev_wall = time.monotonic()
        self._prev_sample = telem.est.t_att_s
        end_reason: str | None = None
        while self.control is Control.OURS:
            s.spin(self._wait_s())  # ForcedExit propagates: nothing more is sent
            if self.control is not Control.OURS:
                break  # taken over during the pass: nothing more is sent
            wall = time.monotonic()
            now = telem.clock.now(wall)
            self._note_stall(s, wall)
            ended = link_ended(telem, reboots, wall, self.cfg.heartbeat_timeout_s)
            if ended:
                self._abort = ended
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
            if elapsed_s(now, t_fly0) >= self.cfg.duration_s + self.law_takeoff_s - 1e-6:
                self.report.outcome = "completed"
                end_reason = f"flew {self.cfg.duration_s:g} s"
                break
        self._t_fly_end = telem.clock.now(time.monotonic())
        if self.control is Control.TAKEN_OVER:
            # A rebooted autopilot shows first as a disarmed vehicle in its boot mode, before
            # its clock is seen to go back (REBOOT_CONFIRM_S): listen a moment longer, sending
            # nothing, to tell the two apart.
            end = time.monotonic() + REBOOT_LISTEN_S
            while time.monotonic() < end and telem.reboots == reboots:
                s.spin(0.01)
            if telem.reboots == reboots:
                raise TakenOver(self.report.reason)
            self.report.outcome = "link"
            self._abort = REBOOTED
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
        telem = s.telemetry()
        t_sample = telem.est.t_att_s
        queued = t_sample - self._prev_sample if math.isfinite(self._prev_sample) else 0.0
        stall = min((wall - self._prev_wall) * telem.clock.rate, max(queued, 0.0))
        self._prev_wall, self._prev_sample = wall, t_sample
        if not self.cfg.lockstep and stall > self.cfg.limits.stale_s:
            self.report.loop_stalls += 1
            self.report.max_stall_s = max(self.report.max_stall_s, stall)
            log.warning("the control loop stalled for %.2f s of the autopilot's time", stall)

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
