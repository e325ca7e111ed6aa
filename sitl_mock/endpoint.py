"""The mock's endpoint: the thin loop that ties the link, the autopilot, the streams, the
commands, the environment and the clock together. Runs in its own thread.

Time: simulated, fixed-step physics (:mod:`sitl_mock.clock`); ``speedup`` N runs N× faster than
real time, and every timestamp (``time_boot_ms``, ``time_usec``, SYSTEM_TIME) is simulated time so
a client that keys its loop to telemetry stays in step. The jobs live in their modules:
:mod:`sitl_mock.link` (socket, codec, peers, counters), :mod:`sitl_mock.streams` (the stream
table and one encoder per message), :mod:`sitl_mock.commands` (COMMAND_LONG, SET_MODE, PARAM_*),
:mod:`sitl_mock.environment` (wind, telemetry noise), :mod:`sitl_mock.clock` (the step grid, the
pacing, the lockstep state). This module keeps the configuration, the loop and lockstep's
sequencing.
"""

from __future__ import annotations

import collections
import csv
import logging
import math
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from pymavlink.dialects.v20 import common as mavlink

from sitl_mock import commands
from sitl_mock.autopilot import Autopilot, Behaviour, Flavour
from sitl_mock.clock import ClockStats, LockstepState, StepGrid, Take
from sitl_mock.dynamics import BodyState
from sitl_mock.environment import Environment, NoiseConfig, WindConfig
from sitl_mock.estimator import Estimator, EstimatorConfig
from sitl_mock.link import Link, SerialLink
from sitl_mock.radio import DEFAULT_FIFO_BYTES
from sitl_mock.rate_loop import RateGains
from sitl_mock.streams import (
    DEFAULT_RATES_HZ,
    HEARTBEAT,
    SAMPLE,
    Frame,
    HealthFaults,
    Packed,
    StreamTable,
    Telemetry,
    default_rates_hz,
)
from sitl_mock.vehicle import VehicleParams
from sitl_mock.warm import warm_up

__all__ = [
    "DEFAULT_RATES_HZ",
    "ClockStats",
    "MockConfig",
    "MockEndpoint",
    "NoiseConfig",
    "WindConfig",
]

log = logging.getLogger("sitl_mock")

#: The truth log's columns (NED/FRD, SI), one row every 50 Hz of simulated time.
TRUTH_COLUMNS = (
    "t_s",
    "x_ned",
    "y_ned",
    "z_ned",
    "vx_ned",
    "vy_ned",
    "vz_ned",
    "qw",
    "qx",
    "qy",
    "qz",
    "p_frd",
    "q_frd",
    "r_frd",
    "armed",
    "custom_mode",
    "on_ground",
)


@dataclass(frozen=True, slots=True)
class MockConfig:
    """Everything the mock can be told. Defaults: PX4 SITL's network and PX4's SIH quadrotor."""

    flavour: Flavour = Flavour.PX4
    bind: tuple[str, int] = ("127.0.0.1", 14580)
    #: Where telemetry goes before anyone talks to us (PX4 SITL: 127.0.0.1:14540); None: nowhere.
    target: tuple[str, int] | None = ("127.0.0.1", 14540)
    system_id: int = 1
    component_id: int = 1
    speedup: float = 1.0
    physics_hz: float = 400.0
    seed: int = 0
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    initial_yaw_deg: float = 0.0
    #: The local position frame's origin is not the take-off point on a real autopilot (PX4 SITL
    #: reports z between −0.1 and −0.7 m on the ground): this offset is added to what is reported.
    local_origin_offset_ned: tuple[float, float, float] = (0.0, 0.0, -0.3)
    wind: WindConfig = field(default_factory=WindConfig)
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    #: Telemetry latency (s): what is reported is the state this long ago. 0 by default: PX4
    #: SIH's attitude as stamped (time_boot_ms) lags its ground truth by < 10 ms (measured, the
    #: fidelity flight of tests/px4); its command path adds none measurable either.
    latency_s: float = 0.0
    #: The reported state is an estimate (:mod:`sitl_mock.estimator`); ``EstimatorConfig.off()``
    #: reports the truth.
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    #: The inner loop's gains (None: PX4 v1.16's defaults; ``RateGains.ideal(vehicle)``: stiff).
    rate_gains: RateGains | None = None
    #: Report the true hover thrust as MPC_THR_HOVER (PX4 reports its default 0.5).
    hover_param_exact: bool = False
    truth_log: Path | None = None
    stream_rates_hz: dict[int, float] = field(default_factory=dict)
    #: Lockstep: once a controller streams SET_ATTITUDE_TARGET, simulated time advances only when
    #: it has answered the latest ATTITUDE_QUATERNION (a setpoint stamped with the sample's
    #: ``time_boot_ms``), or after ``lockstep_timeout_s`` of wall time (counted as a miss).
    lockstep: bool = False
    lockstep_timeout_s: float = 1.0
    #: Free-running: how far (wall seconds) the mock may fall behind its schedule and catch up;
    #: beyond that its clock slows down (the real-time factor drops) instead of skipping ahead.
    max_catch_up_s: float = 0.005
    #: MAVLink 2 signing key (32 bytes; None: no signing), as ArduPilot signs (sitl_mock.link)
    signing_key: bytes | None = field(default=None, repr=False)
    #: Talk over this tty instead of UDP ("pty": make a pty pair and offer its slave), through
    #: a radio paced at ``baud / 10`` bytes per simulated second with a FIFO of
    #: ``radio_fifo_bytes`` each way (:class:`sitl_mock.link.SerialLink`); None: UDP.
    serial: str | None = None
    baud: int = 57600
    radio_fifo_bytes: int = DEFAULT_FIFO_BYTES
    #: The health the streams report (:class:`sitl_mock.streams.HealthFaults`): the battery's
    #: start level (%) and the simulated seconds it takes to fall by 100 % (None: never); the
    #: simulated second from which the estimator reports its position invalid (None: never);
    #: GPS_RAW_INT's fix type (GPS_FIX_TYPE; 3: 3D).
    battery_pct: float = 100.0
    battery_drain_s: float | None = None
    ekf_fail_at_s: float | None = None
    gps_fix_type: int = 3

    @property
    def health(self) -> HealthFaults:
        """The health options as the streams take them."""
        return HealthFaults(
            self.battery_pct, self.battery_drain_s, self.ekf_fail_at_s, self.gps_fix_type
        )

    @classmethod
    def ideal(cls, **overrides: Any) -> MockConfig:
        """Every realism option off: the ideal vehicle (:meth:`VehicleParams.ideal`: no drag, no
        damping), the truth reported (no estimator errors, no latency), the stiff unfiltered inner
        loop of :meth:`RateGains.ideal` and the true hover thrust as MPC_THR_HOVER. For tests that
        check the law's exactness over UDP; ``overrides`` are fields on top."""
        vehicle = overrides.get("vehicle") or VehicleParams.ideal()
        base: dict[str, Any] = {
            "vehicle": vehicle,
            "latency_s": 0.0,
            "estimator": EstimatorConfig.off(),
            "rate_gains": RateGains.ideal(vehicle),
            "hover_param_exact": True,
        }
        return cls(**{**base, **overrides})

    def __post_init__(self) -> None:
        if not (self.speedup > 0 and math.isfinite(self.speedup)):
            raise ValueError(f"speedup must be > 0, got {self.speedup}")
        if not (self.physics_hz >= 400 and float(self.physics_hz).is_integer()):
            raise ValueError(f"physics rate must be a whole number ≥ 400 Hz, got {self.physics_hz}")
        if not (self.lockstep_timeout_s > 0 and math.isfinite(self.lockstep_timeout_s)):
            raise ValueError(f"lockstep timeout must be > 0 s, got {self.lockstep_timeout_s}")
        if not (0 <= self.max_catch_up_s <= 1.0):
            raise ValueError(f"max catch-up must be in [0, 1] s, got {self.max_catch_up_s}")
        if self.latency_s < 0:
            raise ValueError("latency must be ≥ 0 s")
        if self.baud <= 0 or self.radio_fifo_bytes < 1:
            raise ValueError(
                f"baud must be > 0 and the radio FIFO ≥ 1 byte, got {self.baud} and "
                f"{self.radio_fifo_bytes}"
            )
        self.health  # noqa: B018 (checks the health options: one ValueError line)
        if self.wind.windy and self.vehicle.linear_drag_n_per_m_s <= 0:
            raise ValueError(
                "wind acts through linear drag: give the vehicle linear_drag_n_per_m_s > 0"
            )


class MockEndpoint:
    """The loop around one :class:`Autopilot`: steps the physics, serves the link between
    steps, sends the streams, answers commands. Runs in its own thread."""

    #: The estimator model behind :meth:`_observed` (made on first use).
    _estimator: Estimator | None = None
    #: simulated time at which the estimator's error processes start (lockstep: the engagement)
    _estimator_origin_s: float = 0.0

    def __init__(self, config: MockConfig) -> None:
        warm_up()  # the compiled kernels ready before anything is served (sitl_mock.warm)
        self.cfg = config
        self.env = Environment(config.wind, config.noise, config.seed)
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
        self._truth_every = max(1, self._hz // 50)
        self._truth_phase = 0
        self._ls = LockstepState()
        self._history: collections.deque[tuple[float, BodyState]] = collections.deque()
        self._rebooting_until: float | None = None
        self._truth_fh: TextIO | None = None
        self._truth_csv: Any = None
        self._statustext_budget: dict[str, float] = {}
        self.wall_start = 0.0
        self._mute_until = -math.inf
        self._mute_all = False
        self._handlers = {
            "COMMAND_LONG": self._on_command_long,
            "SET_ATTITUDE_TARGET": self._on_set_attitude_target,
            "SET_MODE": self._on_set_mode,
            "TIMESYNC": self._on_timesync,
            "PARAM_REQUEST_LIST": self._on_param_request_list,
            "PARAM_REQUEST_READ": self._on_param_request_read,
            "PARAM_SET": self._on_param_set,
        }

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
            self._truth_fh = open(self.cfg.truth_log, "w", newline="", encoding="utf-8")  # noqa: SIM115
            self._truth_csv = csv.writer(self._truth_fh)
            self._truth_csv.writerow(TRUTH_COLUMNS)
        self._thread = threading.Thread(target=self._run, name="sitl_mock", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the thread and close the socket and the truth log."""
        self._stop.set()
        if self._thread:
            self._thread.join(timeout=5.0)
        self.link.close()
        if self._truth_fh:
            self._truth_fh.close()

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
        estimator model as :meth:`_observed`."""
        if self._estimator is None:
            self._estimator = Estimator(self.cfg.estimator, self.cfg.seed)
        return self._estimator.estimate(self.ap.t_s - self._estimator_origin_s, truth)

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
        self._estimator, self._estimator_origin_s = None, t0 / self._hz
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
            self._history.clear()
            self._ls = LockstepState()
            self._estimator, self._estimator_origin_s = None, 0.0
        calm = self.env.calm
        ap.step(dt, calm if calm is not None else self.env.wind(dt))
        ap.t_s = self._ticks / self._hz  # exact, not a running sum of dt
        latency = self._latency_s
        if latency > 0:  # the delayed truth :meth:`_observed` reports
            history = self._history
            history.append((ap.t_s, ap.state))
            while history and history[0][0] < ap.t_s - latency - 0.05:
                history.popleft()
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
            self._truth_csv is not None
            and (self._ticks - self._truth_phase) % self._truth_every == 0
        ):
            s = ap.state
            self._truth_csv.writerow(
                [
                    f"{ap.t_s:.4f}",
                    *s.position_ned,
                    *s.velocity_ned,
                    *s.q_wxyz,
                    *s.rates_frd,
                    int(ap.armed),
                    ap.mode.custom_mode,
                    int(s.on_ground),
                ]
            )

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
        """The estimator's report now, without the extra noise: truth delayed by the latency,
        through the estimator model (:mod:`sitl_mock.estimator`, deterministic in the seed and
        the simulated time)."""
        ap = self.ap
        s = ap.state
        if self.cfg.latency_s > 0 and self._history:
            t_want = ap.t_s - self.cfg.latency_s
            for t, st in self._history:
                if t >= t_want:
                    s = st
                    break
        if self.cfg.estimator.enabled:
            if self._estimator is None:
                self._estimator = Estimator(self.cfg.estimator, self.cfg.seed)
            s = self._estimator.estimate(ap.t_s - self._estimator_origin_s, s)
        return s

    def _observed(self) -> BodyState:
        """What the estimator reports: :meth:`_estimated` plus the optional extra white noise of
        ``MockConfig.noise`` (drawn afresh for every message)."""
        s = self._estimated()
        return self.env.add_noise(s) if self.env.noisy else s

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

    def _for_us(self, target_system: int, target_component: int | None = None) -> bool:
        return commands.for_us(
            self.cfg.system_id, self.cfg.component_id, target_system, target_component
        )

    def _handle(self, msg: Any) -> None:
        if self._rebooting_until is not None:
            return
        handler = self._handlers.get(msg.get_type())
        if handler is not None:
            handler(msg)

    def _on_command_long(self, msg: Any) -> None:
        if self._for_us(msg.target_system, msg.target_component):
            self._command(msg)

    def _on_set_attitude_target(self, msg: Any) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            return
        if self.cfg.lockstep and not self._lockstep_takes(int(msg.time_boot_ms)):
            return
        why = self.ap.attitude_target(
            msg.type_mask,
            tuple(msg.q),
            (msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate),
            msg.thrust,
        )
        if why:
            self.counters["setpoints_rejected"] += 1
            self._say_limited("sp", f"Setpoint rejected: {why}")

    def _on_set_mode(self, msg: Any) -> None:
        if self._for_us(msg.target_system):
            self.ap.set_mode_raw(msg.custom_mode)

    def _on_timesync(self, msg: Any) -> None:
        if msg.tc1 == 0:
            self._send(self._tx.timesync_encode(int(self.ap.t_s * 1e9), msg.ts1))

    def _on_param_request_list(self, msg: Any) -> None:
        if self._for_us(msg.target_system):
            self._param_reply(commands.param_request_list(self.ap))

    def _on_param_request_read(self, msg: Any) -> None:
        if self._for_us(msg.target_system):
            self._param_reply(commands.param_request_read(self.ap, msg))

    def _on_param_set(self, msg: Any) -> None:
        if self._for_us(msg.target_system):
            self._param_reply(commands.param_set(self.ap, msg))

    def _param_reply(self, reply: commands.ParamReply) -> None:
        if reply.complaint:
            self._say_limited("param", reply.complaint)
        for idx in reply.indices:
            self._send(commands.param_value(self._tx, self.ap, idx))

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

    def _say_limited(self, key: str, text: str) -> None:
        """A STATUSTEXT at most once a second per kind, so a flood of bad input cannot flood us."""
        now = self.ap.t_s
        if now >= self._statustext_budget.get(key, -1.0):
            self._statustext_budget[key] = now + 1.0
            self.ap.say(mavlink.MAV_SEVERITY_WARNING, text)

    def _ack(self, command: int, result: int, msg: Any) -> None:
        while self.ap.outbox:  # the reason first, as PX4's commander logs before it acks
            sev, text = self.ap.outbox.pop(0)
            self._send(self._tx.statustext_encode(sev, text.encode()))
        self._send(
            self._tx.command_ack_encode(
                command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
            )
        )

    def _command(self, msg: Any) -> None:
        reply = commands.command_long(self.ap, msg, self.streams.period.keys())
        result = reply.result
        if reply.interval is not None:
            result = self._set_interval(*reply.interval)
        self._ack(msg.command, result, msg)
        if reply.emit is not None:
            self._emit(reply.emit)
        if reply.reboot:
            self.ap.say(mavlink.MAV_SEVERITY_INFO, "Rebooting")
            self._rebooting_until = self.ap.t_s + 1.0

    def _set_interval(self, msg_id_f: float, interval_us: float) -> int:
        result, complaint = self.streams.set_interval(msg_id_f, interval_us, self._ticks)
        if complaint:
            self._say_limited("interval", complaint)
        return result
