"""Every pass of the bridge's receive loop: what is sent (the pre-stream, the law's decision, the
hand-over's safe setpoint, nothing), when (on each attitude sample, at least at the loop rate:
a timer cycle between samples re-sends the law's last command, :class:`vt_offboard.pilot.Pilot`),
and the last check before the wire; the live status line's snapshot once a second.

A part of :class:`vt_offboard.bridge.Bridge` (its state is the bridge's, declared below).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable

from vt_offboard.attach import cycle_instant, next_cycle_due
from vt_offboard.authority import Stream
from vt_offboard.errors import required
from vt_offboard.flight import FlightLaw, elapsed_s
from vt_offboard.handover import HandOverMixin
from vt_offboard.pilot import AttitudeTarget, Decision, Pilot
from vt_offboard.recorder import FlightRecorder
from vt_offboard.status import Status
from vt_offboard.supervisor import Action

log = logging.getLogger("vt_offboard.bridge")


class StreamingMixin(HandOverMixin):
    """The per-pass sending and the status line, on the bridge's state."""

    # the bridge's state these read and write (set in Bridge.__init__)
    law: FlightLaw | None
    pilot: Pilot | None
    recorder: FlightRecorder
    rate_hz: float
    _t_fly0: float | None
    _prestream_t0: float | None
    on_status: Callable[[Status], None] | None
    _status_next: float
    _status_cycles: int

    @property
    def law_takeoff_s(self) -> float:
        """Length of the transfer before the route (s)."""
        return self.law.cfg.takeoff_s if self.law else 0.0

    def _on_pass(self, new_att: bool, recv_wall: float, wall: float) -> None:
        s = self.session
        if s is None or s.telem is None:
            return
        self._watch_authority(wall)
        if self.on_status is not None and wall >= self._status_next:
            self._emit_status(wall)
        stream = self.control.stream
        if stream is Stream.NOTHING or not self._streaming:
            return
        now = cycle_instant(s.telem, new_att, wall)
        if not (new_att or now >= self._next_out_ap or not math.isfinite(now)):
            return
        self._next_out_ap = next_cycle_due(now, new_att, self.rate_hz)
        if stream is Stream.PRESTREAM:
            if self._prestream_t0 is None:
                self._prestream_t0 = s.telem.est.t_att_s
            self._send_prestream()
        elif stream is Stream.SAFE:
            self._send_safe(now, recv_wall if new_att else wall)
        else:
            self._cycle(now, recv_wall if new_att else wall)

    def _emit_status(self, wall: float) -> None:
        """The live status line's snapshot, once a second."""
        s = required(self.session, "the session")
        t = s.telemetry()
        on_status = required(self.on_status, "the status line")
        first = not math.isfinite(self._status_next)
        self._status_next = wall + 1.0
        cycles = self.recorder.cycles
        loop_hz = 0.0 if first else float(cycles - self._status_cycles)
        self._status_cycles = cycles
        hb = t.heartbeat
        expected = t.rx_seen + t.rx_lost
        route_t = math.nan
        if self._t_fly0 is not None and self.phase in ("flying", "handover"):
            route_t = t.clock.now(wall) - self._t_fly0 - self.law_takeoff_s
        phase, waiting = self.phase, math.nan
        if self._wait is not None:
            phase, waiting = self._wait[0], wall - self._wait[1]
        on_status(
            Status(
                phase=phase,
                mode=self._mode_now() if hb else "",
                armed=bool(hb and hb.armed),
                route_t_s=route_t,
                duration_s=self.cfg.duration_s,
                error_m=self.recorder.error_now_m if self.phase == "flying" else math.nan,
                rms_m=self.recorder.rms_so_far_m,
                loop_hz=loop_hz,
                fallbacks=self.recorder.fallback_cycles,
                rx_lost_pct=100.0 * t.rx_lost / expected if expected else 0.0,
                waiting_s=waiting,
            )
        )

    def _route_t_s(self, now: float) -> float:
        """The route's clock at autopilot time ``now`` (s; negative in the transfer): the law's
        own (``elapsed_s``, rounded to the µs), so the log's rows and the report's agree on
        where the route begins."""
        return elapsed_s(now, self._t_fly0 or now) - self.law_takeoff_s

    def _send_prestream(self) -> None:
        """Pre-stream: idle on the ground, the safe command aloft (:meth:`Pilot.prestream`)."""
        s = required(self.session, "the session")
        telem = s.telemetry()
        pilot = required(self.pilot, "the pilot (the setup)")
        hb = telem.heartbeat
        self._send(pilot.prestream(telem.est, s.landed_state, bool(hb and hb.armed)))

    def _send_safe(self, now: float, recv_wall: float) -> None:
        """The hand-over's setpoint: level attitude at the hover thrust (:meth:`Pilot.off`)."""
        telem = required(self.session, "the session").telemetry()
        pilot = required(self.pilot, "the pilot (the setup)")
        e = telem.est
        cmd = pilot.off(e)
        self._send(cmd)
        t_traj = self._route_t_s(now)
        d = Decision(Action.HANDOVER, cmd, "hand-over")
        self.recorder.record(now, time.monotonic(), recv_wall, e, d, telem.heartbeat, t_traj)

    def _send(self, cmd: AttitudeTarget) -> bool:
        """SET_ATTITUDE_TARGET, unless a field is not finite (then nothing, counted: the last
        check before the wire; :meth:`Pilot.decide` has already made such a cycle a fallback)."""
        s = required(self.session, "the session")
        info = s.autopilot()
        telem = s.telemetry()
        if not cmd.is_finite():
            s.link.counters["tx_refused_non_finite"] += 1
            log.error("a setpoint with a non-finite field was not sent: %s", cmd)
            return False
        # stamped with the attitude sample it answers: a lockstep autopilot waits for exactly it
        t_att = telem.est.t_att_s
        t_ms = round(t_att * 1000) & 0xFFFFFFFF if math.isfinite(t_att) else 0
        s.link.send(
            s.link.mav.set_attitude_target_encode(
                t_ms,
                info.system_id,
                info.component_id,
                cmd.type_mask,
                list(cmd.q_wxyz),
                *cmd.rates_frd,
                cmd.thrust_norm,
            )
        )
        self._echo.sent(time.monotonic(), cmd)
        return True

    def _cycle(self, now: float, recv_wall: float) -> None:
        """One decision (:meth:`Pilot.decide`), sent and recorded; a LAND ends the flight."""
        s = required(self.session, "the session")
        telem = s.telemetry()
        e = telem.est
        d = required(self.pilot, "the pilot (the setup)").decide(e, now, s.landed_state)
        if d.command is not None:
            self._send(d.command)
        if d.action is Action.LAND and self._abort is None:
            log.error("abort: %s", d.reason)
            self._abort = d.reason
            # the hand-over starts on this pass: its safe setpoint is the next thing sent
            self._next_out_ap = -math.inf
        sent = time.monotonic()
        t_traj = self._route_t_s(now)
        self.recorder.record(now, sent, recv_wall, e, d, telem.heartbeat, t_traj)
