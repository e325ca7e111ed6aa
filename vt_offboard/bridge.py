"""The offboard bridge: telemetry in, the paper's law, SET_ATTITUDE_TARGET out, safely.

Flow: discover the autopilot from its HEARTBEAT, request the streams, read the hover thrust,
wait for a position estimate, pre-stream setpoints, enter OFFBOARD (PX4) or GUIDED (ArduPilot),
arm when asked, start the trajectory clock (anchored at the vehicle), fly until the duration is
over, then hand the vehicle to the autopilot's land (or hold) mode. The loop is event-driven on
new attitude samples with a minimum output rate, in the autopilot's clock. The supervisor decides
each cycle whether the law may run; a stale or invalid state never produces a setpoint.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal

from pymavlink.dialects.v20 import common as mavlink

from vt_offboard.control import VectorThrustController
from vt_offboard.errors import (
    CommandRejected,
    ConfigError,
    FlightAborted,
    FlightRefused,
    LinkTimeout,
)
from vt_offboard.flight import FlightConfig, FlightLaw, elapsed_s
from vt_offboard.flightlog import LogDirError
from vt_offboard.frames import ned_to_enu
from vt_offboard.mavlink import offboard
from vt_offboard.mavlink.link import Link, open_transport
from vt_offboard.mavlink.session import Session
from vt_offboard.mavlink.signing import LinkSecurity
from vt_offboard.mavlink.telemetry import MSG_ATTITUDE, REDUNDANT_STREAM_HZ
from vt_offboard.pilot import AttitudeTarget, Pilot
from vt_offboard.preflight import RouteSummary, check_route
from vt_offboard.recorder import FlightRecorder, FlightReport
from vt_offboard.supervisor import Action, SafetyLimits, Supervisor
from vt_offboard.trajectory import Trajectory

log = logging.getLogger("vt_offboard.bridge")


@dataclass(frozen=True)
class FlyConfig:
    """Everything ``vt-offboard fly`` is told (units in the names; see ``--help``)."""

    connect: str = "udpin:0.0.0.0:14540"
    autopilot: Literal["auto", "px4", "ardupilot"] = "auto"
    duration_s: float = 20.0
    rate_hz: float = 100.0
    arm: bool = False
    on_exit: Literal["land", "hold"] = "land"
    wait_landed: bool = False
    log_dir: Path | None = None
    hover_thrust: float | None = None
    fix_guid_options: bool = False
    system_id: int = 245
    discover_timeout_s: float = 10.0
    position_timeout_s: float = 5.0
    heartbeat_timeout_s: float = 3.0
    prestream_s: float = 1.0
    #: The autopilot's clock advances only when we answer its samples (``sitl-mock --lockstep``):
    #: take its time from its telemetry alone, never extrapolated from the wall clock.
    lockstep: bool = False
    flight: FlightConfig = field(default_factory=FlightConfig)
    limits: SafetyLimits = field(default_factory=SafetyLimits)
    #: signing key, --setup-signing, --target-system (issue 10; the key is not in the repr)
    security: LinkSecurity = field(default_factory=LinkSecurity)

    def __post_init__(self) -> None:
        if not 20.0 <= self.rate_hz <= 500.0:
            raise ConfigError(
                f"--rate-hz must be in [20, 500] (MAVSDK resends at ≥ 20 Hz), got {self.rate_hz}"
            )
        if not self.duration_s > 0:
            raise ConfigError(f"--duration must be > 0 s, got {self.duration_s}")
        if self.autopilot not in ("auto", "px4", "ardupilot"):
            raise ConfigError(f"--autopilot must be auto, px4 or ardupilot, got {self.autopilot!r}")
        if self.on_exit not in ("land", "hold"):
            raise ConfigError(f"--on-exit must be land or hold, got {self.on_exit!r}")
        if self.hover_thrust is not None and not 0.05 < self.hover_thrust < 0.95:
            raise ConfigError(f"--hover-thrust must be in (0.05, 0.95), got {self.hover_thrust}")


class Bridge:
    """One flight of the law through one autopilot: the session's sequence (discover, streams,
    parameters, checks, pre-stream, mode and arming, the loop, the hand-over) and the sending.
    Each cycle's decision is the :class:`~vt_offboard.pilot.Pilot`'s; the log and the report's
    figures are the :class:`~vt_offboard.recorder.FlightRecorder`'s."""

    def __init__(
        self,
        config: FlyConfig,
        controller: VectorThrustController,
        trajectory: Trajectory,
        meta: dict[str, Any] | None = None,
        link: Link | None = None,
    ) -> None:
        self.cfg = config
        self.ctrl = controller
        self.traj = trajectory
        self.meta = meta or {}
        self._link = link
        self.report = FlightReport()
        self.session: Session | None = None
        self.law: FlightLaw | None = None
        self.supervisor = Supervisor(config.limits)
        flight_s = config.duration_s + config.flight.takeoff_s + 120.0  # + set-up, landing
        self.recorder = FlightRecorder(config.log_dir, config.rate_hz, flight_s)
        self.phase = "idle"
        self._next_out_ap = -math.inf
        self._abort: str | None = None
        self._t_fly0: float | None = None
        self._prestream_t0: float | None = None
        self._handed_over = False
        self.route: RouteSummary | None = None
        self._t_fly_end: float | None = None
        self.pilot: Pilot | None = None
        self._guid_options: int | None = None  # ArduPilot's, as read (or confirmed after a fix)
        self.stop_requested = False

    # -- public ---------------------------------------------------------------------------------
    def run(self) -> FlightReport:
        """Fly; raises FlightRefused / CommandRejected / LinkTimeout / FlightAborted on failure."""
        link = self._link or self._open_link()
        self.session = s = Session(link, lockstep=self.cfg.lockstep, security=self.cfg.security)
        try:
            self._fly(s)
        except BaseException as exc:
            # Every way out (an exception anywhere, Ctrl-C or a signal during set-up) hands an
            # armed vehicle to its land (or hold) mode before it propagates.
            self._hand_over_on(exc, s)
            raise
        finally:
            if self._link is None:
                link.close()  # first: the tlog's last frames are written, its losses known
            self._finish_report()
        return self.report

    def _hand_over_on(self, exc: BaseException, s: Session) -> None:
        """``exc`` ends the flight: unless already handed over (or never armed), land/hold now."""
        if self._handed_over or s.telem is None or not self.report.autopilot:
            return
        hb = s.telem.heartbeat
        if self.phase not in ("flying", "prestream") and not (hb and hb.armed):
            return
        if not (hb and hb.armed) and self.phase == "prestream":
            self.phase = "idle"  # never armed: just stop streaming
            return
        interrupted = isinstance(exc, KeyboardInterrupt)
        if not self.report.outcome:
            self.report.outcome = "interrupted" if interrupted else "error"
        self.report.reason = self.report.reason or (
            (str(exc) or "Ctrl-C") if interrupted else f"{type(exc).__name__}: {exc}"
        )
        log.error("flight ended by %s: handing the vehicle over", self.report.reason)
        self.phase = "ending"
        try:
            self._end(s, self.report.autopilot)
        except Exception as exc2:  # the hand-over itself failed: say so, keep the first error
            log.error("hand-over failed: %s", exc2)

    # -- setup ----------------------------------------------------------------------------------
    def _open_link(self) -> Link:
        transport = open_transport(self.cfg.connect)  # ConfigError / LinkError name the link
        tlog = None
        try:
            log_dir = self.recorder.log_dir()
            if log_dir is not None:
                tlog = log_dir / "flight.tlog"
                self.report.tlog_path = str(tlog)
            sec = self.cfg.security
            return Link(
                transport,
                system_id=self.cfg.system_id,
                tlog=tlog,
                signing_key=sec.signing_key,
                link_id=sec.link_id,
            )
        except BaseException as exc:
            transport.close()
            if isinstance(exc, OSError):  # the tlog's: the log directory's fault, not the link's
                raise LogDirError(f"log directory {tlog and tlog.parent}: {exc}") from exc
            raise

    def _fly(self, s: Session) -> None:
        cfg = self.cfg
        info = s.discover(cfg.discover_timeout_s)
        kind = info.kind
        self.report.autopilot = kind
        if kind == "other":
            raise FlightRefused(f"autopilot type {info.autopilot} is neither PX4 nor ArduPilot")
        if cfg.autopilot not in ("auto", kind):
            raise FlightRefused(f"--autopilot {cfg.autopilot} but the HEARTBEAT says {kind}")
        log.info("autopilot: %s (system %d, component %d)", kind, info.system_id, info.component_id)
        s.on_pass = self._on_pass
        for msg_id, hz in (
            (mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, cfg.rate_hz),
            (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, cfg.rate_hz),
            (mavlink.MAVLINK_MSG_ID_ODOMETRY, cfg.rate_hz),
            (mavlink.MAVLINK_MSG_ID_HIGHRES_IMU, 50.0),
            (mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 5.0),
        ):
            s.set_interval(msg_id, hz)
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
        assert s.telem is not None
        hb = s.telem.heartbeat
        if not cfg.arm and not (hb and hb.armed):
            raise FlightRefused(
                "the vehicle is not armed: arm it from the ground station or pass --arm"
            )
        self._check_route(s)
        if kind == "ardupilot":
            self._guid_options = offboard.check_ardupilot_thrust(s, cfg.fix_guid_options)
            self.pilot.guid_options = self._guid_options
        self._open_log(kind)
        self._prestream(s)
        self._slow_redundant_streams(s)
        try:
            offboard.set_offboard_mode(s, kind)
            if cfg.arm and not (s.telem.heartbeat and s.telem.heartbeat.armed):
                offboard.arm(s)
        except (CommandRejected, LinkTimeout):
            self.phase = "idle"  # nothing is sent after a refusal
            raise
        self._start_flight(s)
        self._loop(s, kind)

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

    def _open_log(self, kind: str) -> None:
        meta = {
            "source": "fly",
            "autopilot": kind,
            "connect": self.cfg.connect,
            "rate_hz": self.cfg.rate_hz,
            "flight": asdict(self.cfg.flight),
            "limits": asdict(self.cfg.limits),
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
        self.recorder.note_anchor(anchor)
        self.phase = "flying"
        log.info(
            "trajectory started at autopilot time %.3f s, anchored at %s, yaw %.1f°",
            now,
            anchor.origin_enu,
            math.degrees(anchor.yaw_enu),
        )

    @property
    def law_takeoff_s(self) -> float:
        """Length of the transfer before the route (s)."""
        return self.law.cfg.takeoff_s if self.law else 0.0

    # -- the loop -------------------------------------------------------------------------------
    def _loop(self, s: Session, kind: str) -> None:
        assert s.telem is not None
        assert self._t_fly0 is not None
        reboots = s.telem.reboots
        left_at: float | None = None
        prev_wall = time.monotonic()
        prev_sample = s.telem.est.t_att_s
        try:
            while True:
                s.spin(self._wait_s())
                wall = time.monotonic()
                now = s.telem.clock.now(wall)
                # A loop that stalls longer than the stale limit (in the autopilot's time) has
                # let the vehicle fly on an old setpoint: land. A stall shows twice: as wall
                # time between passes (scaled by the clock model's speed estimate) and as the
                # autopilot's own time the samples queued meanwhile span; the smaller is taken,
                # so that neither a wrong speed estimate nor an autopilot that paused (its
                # silence is the stale rule's) is taken for a stall. In lockstep it waits.
                t_sample = s.telem.est.t_att_s
                queued = t_sample - prev_sample if math.isfinite(prev_sample) else 0.0
                stall = min((wall - prev_wall) * s.telem.clock.rate, max(queued, 0.0))
                prev_wall, prev_sample = wall, t_sample
                if not self.cfg.lockstep and stall > self.cfg.limits.stale_s:
                    self._abort = (
                        f"the control loop stalled for {stall:.2f} s of the autopilot's time "
                        f"(> --stale-s {self.cfg.limits.stale_s:g} s)"
                    )
                    self.report.outcome = "aborted"
                    break
                if s.telem.reboots != reboots:
                    self._abort = "the autopilot rebooted (its clock went back)"
                    self.report.outcome = "link"
                    break
                hb = s.telem.heartbeat
                if hb is None or s.telem.heartbeat_age_s(wall) > self.cfg.heartbeat_timeout_s:
                    self._abort = f"no HEARTBEAT for {self.cfg.heartbeat_timeout_s:g} s: link lost"
                    self.report.outcome = "link"
                    break
                if (
                    offboard.is_offboard(kind, hb.custom_mode)
                    or elapsed_s(now, self._t_fly0) <= 1.0
                ):
                    left_at = None
                elif left_at is None:
                    left_at = wall
                elif (
                    wall - left_at > 0.1
                ):  # a reboot shows first as a new mode: let its clock speak
                    mode = offboard.mode_name(kind, hb.custom_mode)
                    self._abort = f"the autopilot left offboard control (mode {mode})"
                    self.report.outcome = "aborted"
                    break
                if self._abort:
                    break
                if self.stop_requested:
                    self.report.outcome, self.report.reason = "interrupted", "stopped by the user"
                    break
                # elapsed_s: the same verdict at the same sample wherever the clock started; 1 µs
                # of slack for a duration + take-off sum that lands a hair above a whole step
                if elapsed_s(now, self._t_fly0) >= self.cfg.duration_s + self.law_takeoff_s - 1e-6:
                    self.report.outcome, self.report.reason = (
                        "completed",
                        f"flew {self.cfg.duration_s:g} s",
                    )
                    break
        except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM/SIGHUP through the CLI
            self.report.outcome, self.report.reason = "interrupted", str(exc) or "Ctrl-C"
        self.phase = "ending"
        self._t_fly_end = s.telem.clock.now(time.monotonic())
        self._end(s, kind)
        if self._abort:
            self.report.reason = self._abort
            if self.report.outcome == "link":
                raise LinkTimeout(self._abort)
            raise FlightAborted(self._abort)

    def _end(self, s: Session, kind: str) -> None:
        """Hand the vehicle to the autopilot: land (default) or hold."""
        self._handed_over = True
        if self.report.outcome == "link":
            self.phase = "idle"
            return
        try:
            if self.cfg.on_exit == "hold" and not self._abort:
                offboard.hold(s, kind)
            else:
                offboard.land(s, kind)
        except (CommandRejected, LinkTimeout) as exc:
            log.error("could not hand the vehicle over: %s", exc)
            assert s.telem is not None
            hb = s.telem.heartbeat
            age = s.telem.heartbeat_age_s(time.monotonic())
            if isinstance(exc, LinkTimeout) and age > 1.0:
                self.report.outcome = "link"
                self._abort = (
                    f"{self._abort or self.report.reason}; no HEARTBEAT for {age:.1f} s: link lost"
                )
            else:
                self.report.reason += f"; handover failed: {exc}"
        self.phase = "idle"
        if self.cfg.wait_landed and (self.cfg.on_exit == "land" or self._abort):
            assert s.telem is not None
            end = time.monotonic() + 60.0 / max(s.telem.clock.rate, 1e-3)
            while time.monotonic() < end:
                s.spin(0.02)
                hb = s.telem.heartbeat
                if hb and not hb.armed:
                    break

    def _wait_s(self) -> float:
        """How long the loop may sleep in ``select``: until the next minimum-rate setpoint is due
        (converted to local time with the clock model), at most 20 ms; new data wakes it at once."""
        s = self.session
        if s is None or s.telem is None:
            return 0.005
        now = s.telem.clock.now(time.monotonic())
        due = (self._next_out_ap - now) / max(s.telem.clock.rate, 1e-3)
        return min(max(due, 0.0), 0.02)

    # -- every pass of the receive loop -----------------------------------------------------------
    def _on_pass(self, new_att: bool, recv_wall: float, wall: float) -> None:
        s = self.session
        if s is None or s.telem is None or self.phase in ("idle", "ending"):
            return
        # A cycle on a new sample is computed for the sample's instant (the reference, the
        # position brought forward and the stale check all at its time); a cycle on the timer,
        # when samples stop, at the autopilot's time now, so that staleness shows.
        now = s.telem.est.t_att_s if new_att else s.telem.clock.now(wall)
        if not (new_att or now >= self._next_out_ap or not math.isfinite(now)):
            return
        # after a sample-driven cycle the timer waits a little longer than one period, so that
        # telemetry at about the minimum rate does not get an extra timer cycle between samples
        self._next_out_ap = now + (1.2 if new_att else 1.0) / self.cfg.rate_hz
        if self.phase == "prestream":
            if self._prestream_t0 is None:
                self._prestream_t0 = s.telem.est.t_att_s
            self._send_idle()
            return
        self._cycle(now, recv_wall if new_att else wall)

    def _send_idle(self) -> None:
        """Pre-stream: idle on the ground, the safe command aloft (:meth:`Pilot.prestream`)."""
        s = self.session
        assert s is not None
        assert s.telem is not None
        assert self.pilot is not None
        on_ground = s.landed_state in (0, mavlink.MAV_LANDED_STATE_ON_GROUND)
        hb = s.telem.heartbeat
        self._send(self.pilot.prestream(s.telem.est, on_ground, bool(hb and hb.armed)))

    def _send(self, cmd: AttitudeTarget) -> None:
        s = self.session
        assert s is not None
        assert s.info is not None
        assert s.telem is not None
        # stamped with the attitude sample it answers: a lockstep autopilot waits for exactly it
        t_att = s.telem.est.t_att_s
        t_ms = round(t_att * 1000) & 0xFFFFFFFF if math.isfinite(t_att) else 0
        s.link.send(
            s.link.mav.set_attitude_target_encode(
                t_ms,
                s.info.system_id,
                s.info.component_id,
                cmd.type_mask,
                list(cmd.q_wxyz),
                *cmd.rates_frd,
                cmd.thrust_norm,
            )
        )

    def _cycle(self, now: float, recv_wall: float) -> None:
        """One decision (:meth:`Pilot.decide`), sent and recorded; a LAND ends the flight."""
        s = self.session
        assert s is not None
        assert s.telem is not None
        assert self.pilot is not None
        e = s.telem.est
        d = self.pilot.decide(e, now, s.landed_state)
        if d.command is not None:
            self._send(d.command)
        if d.action is Action.LAND:
            log.error("abort: %s", d.reason)
            self._abort = d.reason
            self.phase = "ending"
        sent = time.monotonic()
        t_traj = now - (self._t_fly0 or now) - self.law_takeoff_s
        self.recorder.record(now, sent, recv_wall, e, d, s.telem.heartbeat, t_traj)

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
        self.recorder.finish(r, s.link.tlog_stats() if s is not None else {})
