"""One shadow run (:class:`Shadow`): discover, ask for the streams, read the hover thrust, wait
for an estimate, then decide at the loop rate and log, sending nothing that commands."""

from __future__ import annotations

import collections
import logging
import math
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from vt_offboard.attach import (
    clamp_hover,
    cycle_instant,
    estimate_streams,
    link_ended,
    log_settings,
    loop_wait_s,
    next_cycle_due,
    read_hover_thrust,
    wait_estimate,
)
from vt_offboard.control import VectorThrustController
from vt_offboard.errors import ConfigError, ForcedExit, LinkTimeout, StopRequested, required
from vt_offboard.flight import Anchor, FlightLaw, elapsed_s
from vt_offboard.flightlog import read_flight_log
from vt_offboard.frames import paper_attitude_floats
from vt_offboard.mavlink.link import open_flight_link
from vt_offboard.mavlink.session import Session
from vt_offboard.pilot import Decision, Pilot
from vt_offboard.recorder import FlightRecorder
from vt_offboard.replay.shadow import compare
from vt_offboard.shadow.config import MAX_VERDICTS, SHADOW_COLUMNS, ShadowConfig
from vt_offboard.shadow.link import ListenOnlyLink
from vt_offboard.shadow.reference import _ZERO3, SetpointReference
from vt_offboard.shadow.report import ShadowReport
from vt_offboard.shadow.targets import TargetTap
from vt_offboard.stop import StopRequest
from vt_offboard.supervisor import Action, Supervisor
from vt_offboard.trajectory import Trajectory

log = logging.getLogger("vt_offboard.shadow")

#: the reference's velocity and acceleration columns of a cycle that ran no law
_NO_EXTRA_REF = (math.nan,) * 6


# -- the sequence ------------------------------------------------------------------------------
class Shadow:
    """One shadow run: discover, ask for the streams, read the hover thrust, wait for an
    estimate, then decide at the loop rate and log, sending nothing but what
    :func:`shadow_may_send` allows, until ``duration_s`` of the autopilot's time, a stop
    request (Ctrl-C: the log is written, exit 0) or a lost link."""

    def __init__(
        self,
        config: ShadowConfig,
        controller: VectorThrustController,
        trajectory: Trajectory | None,
        meta: dict[str, Any] | None = None,
        stop: StopRequest | None = None,
    ) -> None:
        self.cfg = config
        self.ctrl = controller
        self.traj = trajectory
        self.meta = meta or {}
        self.stop = stop or StopRequest()
        self.report = ShadowReport()
        self.recorder = FlightRecorder(config.log_dir, config.rate_hz, config.duration_s + 60.0)
        self.supervisor = Supervisor(config.limits)
        self.setpoints: SetpointReference | None = None
        self.tap = TargetTap(None)
        self.session: Session | None = None
        self.link: ListenOnlyLink | None = None
        self.law: FlightLaw | None = None
        self.pilot: Pilot | None = None
        self._t_start: float | None = None
        self._t_end: float | None = None
        self._next_out_ap = -math.inf
        self._last_action: Action | None = None
        self._verdicts: list[dict[str, Any]] = []
        self._counts: collections.Counter[str] = collections.Counter()
        self._first: dict[str, dict[str, Any]] = {}

    def run(self) -> ShadowReport:
        """Shadow the autopilot. Raises LinkTimeout (no HEARTBEAT, the link lost, a reboot);
        a stop request ends it with the report (outcome ``stopped``)."""
        link = self.link = self._open_link()
        self.session = s = Session(link, security=self.cfg.security, stop=self.stop)
        self._open_log()
        try:
            self._shadow(s)
        except (StopRequested, ForcedExit):
            self.report.outcome = "stopped"
            self.report.reason = f"{self.stop.reason}: nothing was ever commanded"
            log.warning("%s", self.report.reason)
        finally:
            link.close()  # first: the tlog's last frames are written
            self._finish()
        return self.report

    def _open_link(self) -> ListenOnlyLink:
        # the log directory is claimed and checked before the link (and its tlog) opens
        link, tlog = open_flight_link(
            self.cfg.connect,
            ListenOnlyLink,
            system_id=self.cfg.system_id,
            security=self.cfg.security,
            log_dir=self.recorder.log_dir,
            tap=self.tap,
        )
        if tlog is not None:
            self.report.tlog_path = str(tlog)
        return link

    def _open_log(self) -> None:
        # opened before discovery: a run stopped at once still leaves its (empty) flight.npz
        meta = {
            "source": "shadow",
            **log_settings(self.cfg),
            "shadow_columns": list(SHADOW_COLUMNS),
            **self.meta,
        }
        self.report.log_path = self.recorder.open(meta, SHADOW_COLUMNS)

    def _shadow(self, s: Session) -> None:
        cfg = self.cfg
        info = s.discover(cfg.discover_timeout_s)
        kind = info.kind
        self.report.autopilot = kind
        if cfg.autopilot not in ("auto", kind):
            raise ConfigError(f"--autopilot {cfg.autopilot} but the HEARTBEAT says {kind}")
        log.info("shadowing %s (system %d, component %d)", kind, info.system_id, info.component_id)
        self.tap.ids = (info.system_id, info.component_id)
        if self.traj is None:
            deriv = cfg.setpoint_derivatives
            if deriv == "auto":  # PX4's velocity and acceleration are its loops' outputs
                deriv = "fit" if kind == "px4" else "message"
            self.setpoints = SetpointReference(deriv, cfg.fit_window_s)
            self.tap.setpoints = self.setpoints
            self.report.reference = (
                f"the autopilot's POSITION_TARGET_LOCAL_NED (derivatives: {deriv})"
            )
        else:
            self.report.reference = "--trajectory, anchored at the vehicle as fly anchors it"
        s.on_pass = self._on_pass  # ours: it decides and logs, and sends nothing
        self._request_streams(s)
        hover = self._hover_thrust(s, kind)
        fc = replace(cfg.flight, hover_thrust=hover)
        if self.setpoints is not None:
            # the route's clock starts with shadow; no transfer or ramp on the autopilot's own
            # setpoint (the anchor puts the transfer before the start, :meth:`_start`)
            fc = replace(fc, ramp_s=0.0)
        self.law = FlightLaw(self.ctrl, self.traj or self.setpoints, fc)  # type: ignore[arg-type]
        self.pilot = Pilot(self.law, self.supervisor, kind if kind != "other" else "px4")
        self._wait_estimate(s)
        self._start(s)
        self._loop(s)

    def _request_streams(self, s: Session) -> None:
        """The estimate at the loop rate, the autopilot's commands and setpoints at
        ``target_hz``: SET_MESSAGE_INTERVAL, which changes what this link carries only."""
        hz = self.cfg.target_hz
        for msg_id, rate in (
            *estimate_streams(self.cfg.rate_hz),
            (mavlink.MAVLINK_MSG_ID_ATTITUDE_TARGET, hz),
            (mavlink.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED, hz),
        ):
            s.set_interval(msg_id, rate)  # a refusal is logged; shadow goes on with less

    def _hover_thrust(self, s: Session, kind: str) -> float:
        hover = read_hover_thrust(s, kind, self.cfg.hover_thrust, log, say=False)
        return clamp_hover(hover, self.cfg.flight.hover_bounds)

    def _wait_estimate(self, s: Session) -> None:
        """A position and an attitude within ``position_timeout_s`` of the autopilot's time
        (a wall-clock bound for an autopilot whose clock does not run)."""
        if wait_estimate(s, self.cfg.position_timeout_s, lambda: s.spin(0.02)):
            return
        raise LinkTimeout(
            f"no position estimate (LOCAL_POSITION_NED or ODOMETRY) and attitude within "
            f"{self.cfg.position_timeout_s:g} s"
        )

    def _start(self, s: Session) -> None:
        """Start the route's clock at the newest attitude sample, anchored: the trajectory as
        ``fly`` anchors it, or the setpoints in the local frame turned to the vehicle's
        heading (the law holds that heading, as ``fly`` does)."""
        telem = s.telemetry()
        law = required(self.law, "the law (the setup)")
        e = telem.est
        t0 = e.t_att_s
        if self.setpoints is not None:
            yaw = paper_attitude_floats(e.q_wxyz, _ZERO3)[4]
            self.setpoints.anchor(t0, yaw)
            # the transfer lies before the start: route time 0 is shadow's first sample
            law.anchor = Anchor((0.0, 0.0, 0.0), yaw, t0 - law.cfg.takeoff_s)
        else:
            self.recorder.note_anchor(law.start(t0, e.position_ned, e.q_wxyz))
        self.supervisor.arm_fence(e.position_ned, s.landed_state)
        self._t_start = t0
        log.info("shadow started at autopilot time %.3f s", t0)

    def _loop(self, s: Session) -> None:
        telem = s.telemetry()
        t_start = required(self._t_start, "the start")
        cfg = self.cfg
        reboots = telem.reboots
        wall_end = time.monotonic() + 4 * cfg.duration_s + 10.0  # a clock that stops
        while True:
            s.spin(self._wait_s())
            wall = time.monotonic()
            now = telem.clock.now(wall)
            why = link_ended(telem, reboots, wall, cfg.heartbeat_timeout_s)
            if not why and wall > wall_end:
                why = "the autopilot's clock stopped advancing"
            if not why and elapsed_s(now, t_start) >= cfg.duration_s:
                self.report.outcome = "completed"
                self.report.reason = f"shadowed {cfg.duration_s:g} s, nothing commanded"
                return
            if why:
                self.report.outcome, self.report.reason = "link", why
                raise LinkTimeout(why)

    def _wait_s(self) -> float:
        return loop_wait_s(self.session, self._next_out_ap)

    # -- every pass
    def _on_pass(self, new_att: bool, recv_wall: float, wall: float) -> None:
        """A cycle on each new attitude sample, or on the timer at ``rate_hz`` when samples
        stop (staleness then shows), as the bridge's loop; the decision is logged, not sent."""
        s = self.session
        t0 = self._t_start
        if s is None or s.telem is None or t0 is None:
            return
        now = cycle_instant(s.telem, new_att, wall)
        if not (new_att or now >= self._next_out_ap) or not now >= t0:
            return
        self._next_out_ap = next_cycle_due(now, new_att, self.cfg.rate_hz)
        self._cycle(s, now, recv_wall if new_att else wall)

    def _cycle(self, s: Session, now: float, recv_wall: float) -> None:
        telem = s.telemetry()
        pilot = required(self.pilot, "the pilot (the setup)")
        law = required(self.law, "the law (the setup)")
        sp = self.setpoints
        if sp is not None and sp.latest is None:
            self.report.no_reference_cycles += 1
            return
        e = telem.est
        at = self.tap.command
        if at is not None and now - at.t_s <= self.cfg.limits.stale_s:
            # the thrust models (hover estimate, disturbance observer) see what was flown: the
            # autopilot's thrust; a stale one (PX4's, frozen, in rates-only offboard) is not
            law.thrust_flown(at.thrust_norm)
        d = pilot.decide(e, now, s.landed_state)  # pure; its command is discarded
        decided = time.monotonic()
        self._note_verdict(now, d)
        cyc = d.cycle
        t_traj = cyc.t_traj_s if cyc is not None else now - (self._t_start or now)
        ap = (
            (at.t_s, at.thrust_norm, *at.rates_frd, float(at.type_mask))
            if at is not None
            else (math.nan,) * 6
        )
        latest = sp.latest if sp is not None else None
        spv = (latest.t_s, float(latest.type_mask)) if latest is not None else (math.nan,) * 2
        ref: tuple[float, ...] = _NO_EXTRA_REF
        if cyc is not None:
            _, v, a, _, _ = law.reference_floats(now)
            ref = (*v, *a)
        self.recorder.record(
            now, decided, recv_wall, e, d, telem.heartbeat, t_traj, (*ap, *spv, *ref)
        )

    def _note_verdict(self, now: float, d: Decision) -> None:
        """Count the verdict; keep each change of it (time, action, reason) and the first of
        each kind: where the flight would have fallen back or aborted."""
        a = d.action
        self._counts[a.value] += 1
        if a is not Action.FLY and a.value not in self._first:
            self._first[a.value] = {"t_s": now, "reason": d.reason}
        if a is not self._last_action:
            self._last_action = a
            if len(self._verdicts) < MAX_VERDICTS:
                self._verdicts.append({"t_s": now, "action": a.value, "reason": d.reason})
            if a is not Action.FLY:
                log.info("would have %s: %s", "landed" if a is Action.LAND else a.value, d.reason)

    # -- the report
    def _finish(self) -> None:
        r = self.report
        s, link = self.session, self.link
        if link is not None:
            r.link_counters = dict(link.counters)
            r.sent = dict(link.sent)
        if s is not None and s.telem is not None:
            r.rejected_samples = dict(s.telem.rejected)
            if self._t_start is not None:
                r.flight_time_s = float(s.telem.clock.now(time.monotonic()) - self._t_start)
        if self.law is not None:
            r.hover_thrust = self.law.hover
        r.targets = dict(self.tap.counts)
        if self.setpoints is not None:
            r.setpoints_refused = dict(self.setpoints.refused)
        r.authority = "never ours: shadow commands nothing"
        w = self.recorder.writer
        shadow_meta = {
            "reference": r.reference,
            "verdict_counts": dict(self._counts),
            "first_verdicts": dict(self._first),
            "verdicts": list(self._verdicts),
            "verdicts_kept": MAX_VERDICTS,
            "autopilot_ids": list(self.tap.ids) if self.tap.ids else None,
        }
        if w is not None:
            w.meta["autopilot"] = r.autopilot
            w.meta["shadow"] = shadow_meta
        self.recorder.finish(r, link.tlog_stats() if link is not None else {})
        if r.log_path.endswith(".npz"):
            # the summary is what replay reads: the log as written, through the same function
            lg = read_flight_log(Path(r.log_path))
            r.comparison = compare(lg.columns, lg.meta.get("shadow", {}))
