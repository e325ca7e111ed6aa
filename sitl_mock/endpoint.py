"""The mock's endpoint: the thin loop that ties the link, the autopilot, the streams, the
commands, the environment and the clock together. Runs in its own thread.

Time: simulated, fixed-step physics (:mod:`sitl_mock.clock`); ``speedup`` N runs N× faster than
real time, and every timestamp (``time_boot_ms``, ``time_usec``, SYSTEM_TIME) is simulated time so
a client that keys its loop to telemetry stays in step. The jobs live in their modules:
:mod:`sitl_mock.config` (what the mock is told, checked), :mod:`sitl_mock.link` (socket, codec,
peers, counters), :mod:`sitl_mock.streams` (the stream table), :mod:`sitl_mock.encoders` (one
encoder per message), :mod:`sitl_mock.health` (the health reported), :mod:`sitl_mock.handlers` (what
each received message does), :mod:`sitl_mock.commands` (COMMAND_LONG, SET_MODE, PARAM_*: pure),
:mod:`sitl_mock.reported` (latency and estimator: what the telemetry reports),
:mod:`sitl_mock.environment` (wind, telemetry noise), :mod:`sitl_mock.truth_log` (the ground truth
as CSV), :mod:`sitl_mock.clock` (the step grid, the pacing, the lockstep state). This module keeps
the loop, what is sent each step and lockstep's sequencing.
"""

from __future__ import annotations

import collections
import logging
import math
import threading
import time
from typing import Any

from sitl_mock.autopilot import Autopilot
from sitl_mock.clock import ClockStats, LockstepState, StepGrid, Take
from sitl_mock.config import MockConfig, NoiseConfig, WindConfig
from sitl_mock.dynamics import BodyState
from sitl_mock.environment import Environment
from sitl_mock.handlers import MessageHandlers
from sitl_mock.link import Link
from sitl_mock.modes import Behaviour, Flavour
from sitl_mock.reported import ReportedState
from sitl_mock.serial_link import SerialLink
from sitl_mock.streams import (
    DEFAULT_RATES_HZ,
    HEARTBEAT,
    SAMPLE,
    Frame,
    Packed,
    StreamTable,
    Telemetry,
    default_rates_hz,
)
from sitl_mock.truth_log import TRUTH_COLUMNS, TRUTH_RATE_HZ, TruthLog
from sitl_mock.warm import warm_up

#: ``MockConfig``, ``NoiseConfig``, ``WindConfig`` re-exported: their home is
#: :mod:`sitl_mock.config`; older code imports them from here
__all__ = [
    "DEFAULT_RATES_HZ",
    "TRUTH_COLUMNS",
    "ClockStats",
    "MockConfig",
    "MockEndpoint",
    "NoiseConfig",
    "WindConfig",
]

log = logging.getLogger("sitl_mock")


class MockEndpoint(MessageHandlers):
    """The loop around one :class:`Autopilot`: steps the physics, serves the link between
    steps, sends the streams, answers commands. Runs in its own thread."""

    def __init__(self, config: MockConfig) -> None:
        warm_up()  # the compiled kernels ready before anything is served (sitl_mock.warm)
        self.cfg = config
        self.env = Environment(config.wind, config.noise, config.seed)
        #: what the telemetry reports: latency, estimator (sitl_mock.reported)
        self.reported = ReportedState(config)
        self.ap = self._new_autopilot()
        setup_signing = config.flavour is Flavour.ARDUPILOT  # PX4 v1.16 has none
        self.link: Link
        if config.serial is not None:
            self.link = SerialLink(
                config.serial,
                config.baud,
                config.system_id,
                config.component_id,
                fifo_bytes=config.radio_fifo_bytes,
                signing_key=config.signing_key,
                accept_setup_signing=setup_signing,
            )
        else:
            self.link = Link(
                config.bind,
                config.target,
                config.system_id,
                config.component_id,
                signing_key=config.signing_key,
                accept_setup_signing=setup_signing,
            )
        #: the radio's clock, told every step (None over UDP: nothing is paced)
        self._radio_tick = self.link.tick if config.serial is not None else None
        self._tx = self.link.tx
        self.lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.counters: collections.Counter[str] = self.link.counters
        self.received: collections.Counter[str] = self.link.received
        self.grid = StepGrid(config.physics_hz)
        self._hz = self.grid.hz
        self._dt = self.grid.dt
        self._latency_s = config.latency_s  # the config is frozen: read once, not every step
        #: physics steps since (re)boot: simulated time is ``ticks / physics_hz`` exactly, so that
        #: ``time_boot_ms`` is an exact integer function of the step count
        self._ticks = 0
        self.streams = StreamTable(
            self.grid, config.stream_rates_hz, default_rates_hz(config.flavour)
        )
        self.telemetry = Telemetry(config.local_origin_offset_ned, self.counters, config.health)
        self.clock = ClockStats(speedup=config.speedup)
        #: the truth log's rows: every ``_truth_every`` steps (50 Hz), in phase with lockstep
        self._truth_every = max(1, self._hz // TRUTH_RATE_HZ)
        self._truth_phase = 0
        self._ls = LockstepState()
        self._rebooting_until: float | None = None
        self._truth_log: TruthLog | None = None
        self._statustext_budget: dict[str, float] = {}
        self.wall_start = 0.0
        self._mute_until = -math.inf
        self._mute_all = False
        self._handlers = self._message_handlers()

    @property
    def sock(self) -> Any:
        """The UDP socket (:attr:`link` owns it)."""
        return self.link.sock

    @property
    def peers(self) -> list[tuple[str, int]]:
        """Where telemetry goes: the target and whoever talked to us."""
        return self.link.peers

    # -- fault injection (tests) ----------------------------------------------------------------
    def mute(self, seconds: float, heartbeat: bool = False) -> None:
        """Stop the telemetry streams (and with ``heartbeat`` every message) for ``seconds`` of
        simulated time: a radio dropout, for the bridge's fault tests."""
        with self.lock:
            self._mute_until = self.ap.t_s + seconds
            self._mute_all = heartbeat

    def reboot(self) -> None:
        """Reboot now, armed or not (a brown-out): silent for 1 s, then a fresh boot at t = 0."""
        with self.lock:
            self._rebooting_until = self.ap.t_s + 1.0

    # -- lifecycle ------------------------------------------------------------------------------
    @property
    def address(self) -> tuple[str, int]:
        """The (host, port) the mock listens on."""
        return self.link.address

    def start(self) -> None:
        """Start the simulation thread."""
        if self.cfg.truth_log:
            self._truth_log = TruthLog(self.cfg.truth_log)
        self._thread = threading.Thread(target=self._run, name="sitl_mock", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the thread and close the socket and the truth log."""
        self._stop.set()
        if self._thread:
            self._thread.join(timeout=5.0)
        self.link.close()
        if self._truth_log is not None:
            self._truth_log.close()

    def _new_autopilot(self) -> Autopilot:
        return Autopilot(
            self.cfg.vehicle,
            self.cfg.flavour,
            initial_yaw_rad=math.radians(self.cfg.initial_yaw_deg),
            rate_gains=self.cfg.rate_gains,
            hover_param_exact=self.cfg.hover_param_exact,
            estimate=self._control_estimate if self.cfg.estimator.enabled else None,
        )

    def _control_estimate(self, truth: BodyState) -> BodyState:
        """The estimate the autopilot's own loops fly on (now: no telemetry latency), the same
        estimator model as the telemetry's (:class:`ReportedState`)."""
        return self.reported.control_estimate(self.ap.t_s, truth)

    # -- the loop -------------------------------------------------------------------------------
    def _run(self) -> None:
        """Step the physics one step at a time, serving the socket between steps.

        Free-running, each step is due at ``wall0 + t_sim / speedup``. A mock that falls behind
        by more than ``max_catch_up_s`` does not burst to catch up: it moves its wall origin, so
        simulated time runs slower than asked (the real-time factor drops; :class:`ClockStats`
        counts it) and the clock a client sees never jumps. In lockstep, while a controller is
        engaged, the mock emits the attitude sample, then serves only the socket until the
        sample is answered, and runs the steps in between as fast as it can.
        """
        clock = self.clock
        clock.start(time.monotonic())
        self.wall_start = clock.wall0
        try:
            while not self._stop.is_set():
                if self._ls.awaiting_ms is not None:
                    self._await_answer()
                    continue
                if not self._ls.engaged:
                    wall = time.monotonic()
                    due = clock.due_wall(self._dt)
                    if wall < due:
                        try:
                            self.link.wait(due - wall)
                        except (OSError, ValueError):
                            return
                        self._drain_socket()
                        continue
                    if wall - due > self.cfg.max_catch_up_s:
                        clock.fall_behind(wall, self._dt)
                with self.lock:
                    self._step(self._dt)
                clock.advance(self._dt, time.monotonic(), paced=not self._ls.engaged)
                if not self._ls.engaged:
                    self._drain_socket()
        except Exception:
            log.exception("sitl_mock: simulation thread crashed")
            self.counters["crashes"] += 1
            raise

    def _await_answer(self) -> None:
        """Lockstep: read datagrams one at a time until the awaited sample is answered, the
        autopilot leaves offboard control (the controller handed over), or the timeout.
        Simulated time stops meanwhile: a radio link lets what it holds cross at once
        (:meth:`SerialLink.freeze`), charged to its future."""
        self.link.freeze(True)
        try:
            self._await_answer_frozen()
        finally:
            self.link.freeze(False)

    def _await_answer_frozen(self) -> None:
        ls = self._ls
        deadline = ls.sent_wall + self.cfg.lockstep_timeout_s
        while not self._stop.is_set() and ls.awaiting_ms is not None:
            wall = time.monotonic()
            if wall >= deadline:
                self.counters["lockstep_misses"] += 1
                log.debug("sitl_mock: lockstep sample %d ms not answered", ls.awaiting_ms)
                ls.awaiting_ms, ls.engaged = None, False
                return
            if ls.offboard_at_send and self.ap.mode.behaviour is not Behaviour.OFFBOARD:
                self.counters["lockstep_released"] += 1
                ls.awaiting_ms, ls.engaged = None, False
                return
            try:
                ready = self.link.wait(min(0.05, deadline - wall))
            except (OSError, ValueError):
                self._stop.set()
                return
            if ready:
                self._drain_socket(until_answer=True)

    def _engage(self, sample_ms: int) -> None:
        """Lockstep starts: the first setpoint answered the sample at ``sample_ms``. Every
        stream is put in phase with that sample and the random processes start afresh, so a
        lockstep flight is reproducible from its first setpoint, whatever the free-running
        prologue did."""
        ls = self._ls
        ls.engaged = True
        if ls.phased:
            return
        ls.phased = True
        t0 = self.grid.tick_of_ms(sample_ms)
        self.streams.rephase(t0, self._ticks)
        self.env.restart()
        self.reported.restart(t0 / self._hz)
        self._truth_phase = t0 % self._truth_every

    def _step(self, dt: float) -> None:
        ap = self.ap
        self._ticks += 1
        if self._rebooting_until is not None:
            if ap.t_s < self._rebooting_until:
                ap.t_s = self._ticks / self._hz  # silent while "rebooting"
                return
            self.ap = ap = self._new_autopilot()
            self._ticks = 0
            self._rebooting_until = None
            self.streams.reset()
            self.reported.reset()
            self._ls = LockstepState()
        calm = self.env.calm
        ap.step(dt, calm if calm is not None else self.env.wind(dt))
        ap.t_s = self._ticks / self._hz  # exact, not a running sum of dt
        if self._latency_s > 0:  # the delayed truth the telemetry reports
            self.reported.record(ap.t_s, ap.state)
        if ap.mode_changed:
            ap.mode_changed = False
            self._send_packed(self.telemetry.heartbeat(ap))
            self.streams.heartbeat_sent(self._ticks)
        while ap.outbox:
            sev, text = ap.outbox.pop(0)
            self._send(self._tx.statustext_encode(sev, text.encode()))
        self._streams()
        if self._radio_tick is not None:
            self._radio_tick(dt)
        if (
            self._truth_log is not None
            and (self._ticks - self._truth_phase) % self._truth_every == 0
        ):
            self._truth_log.write(ap)

    @property
    def t_ms(self) -> int:
        """Simulated ``time_boot_ms``: an exact function of the step count."""
        return self.grid.t_ms(self._ticks)

    # -- sending --------------------------------------------------------------------------------
    def _send(self, msg: Any) -> None:
        if self._mute_all and self.ap.t_s < self._mute_until:
            return
        self.link.send(msg)

    def _send_packed(self, packed: Packed) -> None:
        if self._mute_all and self.ap.t_s < self._mute_until:
            return
        self.link.send_payload(*packed)

    def _estimated(self) -> BodyState:
        """The estimator's report now, without the extra noise (:meth:`ReportedState.estimated`)."""
        ap = self.ap
        return self.reported.estimated(ap.t_s, ap.state)

    def _streams(self) -> None:
        """Emit what is due this step. The attitude quaternion goes last: it is the sample a
        controller answers, so everything of the same instant is already on the wire."""
        tick = self._ticks
        muted = self.ap.t_s < self._mute_until
        ls = self._ls
        if muted or self.streams.period[SAMPLE] is None:
            ls.engaged = False  # no sample to answer: lockstep has nothing to hold on to
        if tick < self.streams.soonest:
            return  # a quiet step (what StreamTable.due says first, without the call)
        due, emit_sample = self.streams.due(tick, muted)
        if not due and not emit_sample:
            return
        # one estimate for every message of this step (the noise, if any, is per message)
        estimated = self._estimated() if (emit_sample or due != [HEARTBEAT]) else None
        if estimated is None or self.env.noisy:
            for msg_id in due:
                self._emit(msg_id, estimated)
            if emit_sample:
                self._emit(SAMPLE, estimated)
        else:  # what :meth:`_emit` does, with one Frame for every message of the step
            ap = self.ap
            frame = Frame(ap, self.grid.t_ms(tick), self.grid.t_us(tick), estimated)
            encoders = self.telemetry.encoders
            for msg_id in [*due, SAMPLE] if emit_sample else due:
                if msg_id == HEARTBEAT:
                    self._send_packed(self.telemetry.heartbeat(ap))
                    continue
                encode = encoders.get(msg_id)
                packed = encode(frame) if encode is not None else None
                if packed is not None:
                    self._send_packed(packed)
        # a sample the radio dropped never reaches the controller: nothing to wait for
        if emit_sample and self.cfg.lockstep and ls.engaged and self.link.last_sent:
            ls.sample_sent(self.t_ms, self.ap.mode.behaviour is Behaviour.OFFBOARD)

    def _emit(self, msg_id: int, estimated: BodyState | None = None) -> None:
        """Send message ``msg_id`` now (a stream, or one asked for); ``estimated``: this step's
        :meth:`_estimated`, if already made."""
        ap = self.ap
        if msg_id == HEARTBEAT:
            self._send_packed(self.telemetry.heartbeat(ap))
            return
        s = estimated if estimated is not None else self._estimated()
        if self.env.noisy:
            s = self.env.add_noise(s)
        encode = self.telemetry.encoders.get(msg_id)
        if encode is None:
            return
        ticks = self._ticks
        packed = encode(Frame(ap, self.grid.t_ms(ticks), self.grid.t_us(ticks), s))
        if packed is not None:
            self._send_packed(packed)

    # -- receiving ------------------------------------------------------------------------------
    def _drain_socket(self, until_answer: bool = False) -> None:
        """Handle every datagram waiting; ``until_answer``: stop right after the one that
        answers the awaited lockstep sample (what follows it belongs to the next sample)."""
        link = self.link
        while not (until_answer and self._ls.awaiting_ms is None):
            got = link.read()
            if got is None:
                return
            msgs, addr = got
            for msg in msgs:
                kind = msg.get_type()
                self.received[kind] += 1
                with self.lock:
                    try:
                        self._handle(msg)
                    except (ValueError, TypeError, OverflowError) as exc:
                        self.counters["rx_rejected"] += 1
                        log.debug("sitl_mock: rejected %s: %s", kind, exc)
            if msgs:
                link.note_peer(addr)

    def _lockstep_takes(self, stamp_ms: int) -> bool:
        """Lockstep: whether a setpoint stamped ``stamp_ms`` is applied
        (:meth:`LockstepState.take`); the first answer to a recent sample engages."""
        take = self._ls.take(stamp_ms, self.t_ms, self.counters)
        if take == Take.ENGAGE:
            self._engage(stamp_ms)
        return take != Take.IGNORE

    def stats(self) -> dict[str, float]:
        """The clock and lockstep figures: achieved real-time factor (overall and recent), wall
        time given up when behind, lockstep answers, misses, answer latency (ms) and the mock's
        turnaround from an answer to the next sample (ms); over serial, the radio's figures
        (:meth:`SerialLink.radio_stats`)."""
        c, ls = self.clock, self._ls
        radio = self.link.radio_stats() if isinstance(self.link, SerialLink) else {}
        return radio | {
            "sim_s": c.sim_s,
            "real_time_factor": c.real_time_factor,
            "recent_factor": c.recent_factor,
            "speedup": c.speedup,
            "behind_events": float(c.behind_events),
            "behind_s": c.behind_s,
            "lockstep_answers": float(self.counters["lockstep_answers"]),
            "lockstep_misses": float(self.counters["lockstep_misses"]),
            "lockstep_ignored": float(self.counters["lockstep_ignored"]),
            "answer_latency_p50_ms": ls.latency_percentile_ms(0.5),
            "answer_latency_p99_ms": ls.latency_percentile_ms(0.99),
            "turnaround_p50_ms": ls.turnaround_percentile_ms(0.5),
            "turnaround_p99_ms": ls.turnaround_percentile_ms(0.99),
        }
