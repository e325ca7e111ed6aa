"""The mock's MAVLink 2 endpoint over UDP: streams, commands, parameters, time.

Network like PX4 SITL's onboard link: it binds a local port (PX4: 14580) and sends to a target
(PX4: 127.0.0.1:14540), and it also answers whoever talks to it. Every message is encoded and
parsed by pymavlink's generated codec. Time: simulated, fixed-step physics; ``speedup`` N runs N×
faster than real time, and every timestamp (``time_boot_ms``, ``time_usec``) is simulated time so
a client that keys its loop to telemetry stays in step.
"""

from __future__ import annotations

import collections
import csv
import logging
import math
import random
import select
import socket
import struct
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.autopilot import (
    ACCEPTED,
    DENIED,
    TEMPORARILY_REJECTED,
    UNSUPPORTED,
    Autopilot,
    Behaviour,
    Flavour,
)
from sitl_mock.dynamics import BodyState, euler_from_q, q_from_euler, rotation_ned_frd
from sitl_mock.estimator import Estimator, EstimatorConfig
from sitl_mock.rate_loop import RateGains
from sitl_mock.vehicle import VehicleParams

log = logging.getLogger("sitl_mock")

#: PX4's onboard-link default rates (Hz) for what the mock streams.
DEFAULT_RATES_HZ: dict[int, float] = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    mavlink.MAVLINK_MSG_ID_ATTITUDE: 100.0,
    mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 50.0,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 30.0,
    mavlink.MAVLINK_MSG_ID_ODOMETRY: 30.0,
    mavlink.MAVLINK_MSG_ID_HIGHRES_IMU: 50.0,
    mavlink.MAVLINK_MSG_ID_ATTITUDE_TARGET: 10.0,
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: 5.0,
    mavlink.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 30.0,
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
}

#: Sensors reported present, enabled and healthy in SYS_STATUS (MAVSDK reads these).
_SENSORS = (
    mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG
    | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mavlink.MAV_SYS_STATUS_SENSOR_GPS
    | mavlink.MAV_SYS_STATUS_AHRS
    | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | mavlink.MAV_SYS_STATUS_SENSOR_RC_RECEIVER
)
_CAPABILITIES = (
    mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
)
HOME_LAT_DEG, HOME_LON_DEG, HOME_ALT_M = 47.397742, 8.545594, 488.0  # PX4 SITL's default home
_EARTH_R = 6_378_137.0


@dataclass(frozen=True, slots=True)
class WindConfig:
    """Mean wind (NED, m/s) plus gusts: a first-order Gauss–Markov process per axis."""

    mean_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gust_std_m_s: float = 0.0
    gust_tau_s: float = 2.0


@dataclass(frozen=True, slots=True)
class NoiseConfig:
    """Gaussian noise on the telemetry (not on the physics); standard deviations in SI."""

    attitude_rad: float = 0.0
    rates_rad_s: float = 0.0
    position_m: float = 0.0
    velocity_m_s: float = 0.0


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
        w = self.wind
        windy = any(abs(c) > 0 for c in w.mean_ned) or w.gust_std_m_s > 0
        if windy and self.vehicle.linear_drag_n_per_m_s <= 0:
            raise ValueError(
                "wind acts through linear drag: give the vehicle linear_drag_n_per_m_s > 0"
            )


class ClockStats:
    """The simulated clock against the wall clock: the pacing schedule of a free-running mock,
    the real-time factor it achieves, and the wall time it gave up when it fell behind."""

    def __init__(self, speedup: float) -> None:
        self.speedup = speedup
        self.wall0 = 0.0
        self.sim_s = 0.0  # simulated seconds run (across reboots)
        self.behind_events = 0
        self.behind_s = 0.0  # wall seconds by which the schedule was moved back
        self._origin = 0.0  # wall time at which sim_s would have been 0 on the schedule
        self._wall_last = 0.0
        self._window: collections.deque[tuple[float, float]] = collections.deque(maxlen=8)

    def start(self, wall_s: float) -> None:
        """The simulation starts now."""
        self.wall0 = self._origin = self._wall_last = wall_s
        self._window.append((wall_s, 0.0))

    def due_wall(self, dt_s: float) -> float:
        """The wall time at which the next step of ``dt_s`` is due."""
        return self._origin + (self.sim_s + dt_s) / self.speedup

    def fall_behind(self, wall_s: float, dt_s: float) -> None:
        """Too late for the schedule: move it (simulated time slows; it never skips ahead)."""
        late = wall_s - self.due_wall(dt_s)
        self.behind_events += 1
        self.behind_s += late
        self._origin += late

    def advance(self, dt_s: float, wall_s: float, paced: bool = True) -> None:
        """One step was simulated at ``wall_s``; unpaced (lockstep) steps move the schedule."""
        self.sim_s += dt_s
        self._wall_last = wall_s
        if not paced:
            self._origin = wall_s - self.sim_s / self.speedup
        if wall_s - self._window[-1][0] >= 0.5:
            self._window.append((wall_s, self.sim_s))

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall second since the start (the asked speed-up, or less)."""
        wall = self._wall_last - self.wall0
        return self.sim_s / wall if wall > 0 else math.nan

    @property
    def recent_factor(self) -> float:
        """The same over the last few seconds."""
        (w0, s0), (w1, s1) = self._window[0], (self._wall_last, self.sim_s)
        return (s1 - s0) / (w1 - w0) if w1 > w0 else math.nan


@dataclass
class _Lockstep:
    """Lockstep state: engaged with a controller, the sample awaiting its answer."""

    engaged: bool = False
    phased: bool = False
    awaiting_ms: int | None = None
    sent_wall: float = 0.0
    offboard_at_send: bool = False
    answer_latency_s: collections.deque[float] = field(
        default_factory=lambda: collections.deque(maxlen=20000)
    )


class MockEndpoint:
    """Sockets, codec and scheduling around one :class:`Autopilot`. Runs in its own thread."""

    #: The estimator model behind :meth:`_observed` (made on first use).
    _estimator: Estimator | None = None
    #: simulated time at which the estimator's error processes start (lockstep: the engagement)
    _estimator_origin_s: float = 0.0

    def __init__(self, config: MockConfig) -> None:
        self.cfg = config
        self._rng = random.Random(config.seed)
        self.ap = self._new_autopilot()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind(config.bind)
        self.sock.setblocking(False)
        self.peers: list[tuple[str, int]] = [config.target] if config.target else []
        self._tx = mavlink.MAVLink(
            None, srcSystem=config.system_id, srcComponent=config.component_id
        )
        self._rx = mavlink.MAVLink(None)
        self._rx.robust_parsing = True
        self.lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.counters: collections.Counter[str] = collections.Counter()
        self.received: collections.Counter[str] = collections.Counter()
        self._hz = int(config.physics_hz)
        self._dt = 1.0 / self._hz
        #: physics steps since (re)boot: simulated time is ``ticks / physics_hz`` exactly, so that
        #: ``time_boot_ms`` is an exact integer function of the step count
        self._ticks = 0
        #: streams are scheduled on steps that fall on a whole millisecond (every 2nd at 400 Hz),
        #: so a sample's ``time_boot_ms`` is its exact time and ``time_usec`` agrees with it
        self._grain = self._hz // math.gcd(self._hz, 1000)
        #: stream periods in physics steps (None: off), and the step each is next due
        self._period: dict[int, int | None] = {
            k: self._ticks_of(1.0 / v) for k, v in DEFAULT_RATES_HZ.items()
        }
        for k, v in config.stream_rates_hz.items():
            self._period[k] = self._ticks_of(1.0 / v) if v > 0 else None
        self._next_tick = dict.fromkeys(self._period, 0)
        self.clock = ClockStats(speedup=config.speedup)
        #: the truth log's rows: every ``_truth_every`` steps (50 Hz), in phase with lockstep
        self._truth_every = max(1, self._hz // 50)
        self._truth_phase = 0
        self._ls = _Lockstep()
        self._wind_gust = [0.0, 0.0, 0.0]
        self._history: collections.deque[tuple[float, BodyState]] = collections.deque()
        self._rebooting_until: float | None = None
        self._truth_fh: TextIO | None = None
        self._truth_csv: Any = None
        self._statustext_budget: dict[str, float] = {}
        self.wall_start = 0.0
        self._mute_until = -math.inf
        self._mute_all = False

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
    def _ticks_of(self, seconds: float) -> int:
        """A period in physics steps: a whole number of whole-millisecond grains (≥ 1 grain)."""
        g = self._grain
        return max(1, round(seconds * self._hz / g)) * g

    def _grain_after(self, tick: int) -> int:
        """The first whole-millisecond step after ``tick``."""
        g = self._grain
        return (tick // g + 1) * g

    @property
    def address(self) -> tuple[str, int]:
        """The (host, port) the mock listens on."""
        host, port = self.sock.getsockname()[:2]
        return str(host), int(port)

    def start(self) -> None:
        """Start the simulation thread."""
        if self.cfg.truth_log:
            self._truth_fh = open(self.cfg.truth_log, "w", newline="", encoding="utf-8")  # noqa: SIM115
            self._truth_csv = csv.writer(self._truth_fh)
            self._truth_csv.writerow(
                [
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
                ]
            )
        self._thread = threading.Thread(target=self._run, name="sitl_mock", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the thread and close the socket and the truth log."""
        self._stop.set()
        if self._thread:
            self._thread.join(timeout=5.0)
        self.sock.close()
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
                            select.select([self.sock], [], [], due - wall)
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
        autopilot leaves offboard control (the controller handed over), or the timeout."""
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
                ready, _, _ = select.select([self.sock], [], [], min(0.05, deadline - wall))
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
        t0 = sample_ms * self._hz // 1000  # exact: samples fall on whole milliseconds
        for mid, period in self._period.items():
            if period is not None:
                k = max(0, -(-(self._ticks + 1 - t0) // period))
                self._next_tick[mid] = t0 + k * period
        self._rng = random.Random(self.cfg.seed)
        self._wind_gust = [0.0, 0.0, 0.0]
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
            self._next_tick = dict.fromkeys(self._period, 0)
            self._history.clear()
            self._ls = _Lockstep()
            self._estimator, self._estimator_origin_s = None, 0.0
        ap.step(dt, self._wind(dt))
        ap.t_s = self._ticks / self._hz  # exact, not a running sum of dt
        self._history.append((ap.t_s, ap.state))
        while self._history and self._history[0][0] < ap.t_s - self.cfg.latency_s - 0.05:
            self._history.popleft()
        if ap.mode_changed:
            ap.mode_changed = False
            self._send_heartbeat()
            hb = mavlink.MAVLINK_MSG_ID_HEARTBEAT
            self._next_tick[hb] = self._grain_after(
                self._ticks + (self._period[hb] or self._hz) - 1
            )
        while ap.outbox:
            sev, text = ap.outbox.pop(0)
            self._send(self._tx.statustext_encode(sev, text.encode()))
        self._streams()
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
        return self._ticks * 1000 // self._hz

    def _wind(self, dt: float) -> tuple[float, float, float]:
        w = self.cfg.wind
        if w.gust_std_m_s > 0:
            a = math.exp(-dt / w.gust_tau_s)
            k = w.gust_std_m_s * math.sqrt(1 - a * a)
            self._wind_gust = [a * g + k * self._rng.gauss(0.0, 1.0) for g in self._wind_gust]
        return (
            w.mean_ned[0] + self._wind_gust[0],
            w.mean_ned[1] + self._wind_gust[1],
            w.mean_ned[2] + self._wind_gust[2],
        )

    # -- sending --------------------------------------------------------------------------------
    def _send(self, msg: Any) -> None:
        if self._mute_all and self.ap.t_s < self._mute_until:
            return
        buf = msg.pack(self._tx)
        for peer in self.peers:
            try:
                self.sock.sendto(buf, peer)
                self.counters["tx"] += 1
            except OSError as exc:  # a peer that went away: count it, keep flying
                self.counters["tx_errors"] += 1
                log.debug("sitl_mock: send to %s failed: %s", peer, exc)

    def _observed(self) -> BodyState:
        """What the estimator reports: truth delayed by the latency, through the estimator model
        (:mod:`sitl_mock.estimator`, deterministic in the seed and the simulated time), plus the
        optional extra white noise of ``MockConfig.noise``."""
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
        n = self.cfg.noise
        if n.attitude_rad == n.rates_rad_s == n.position_m == n.velocity_m_s == 0.0:
            return s
        g = self._rng.gauss
        r, p, y = euler_from_q(s.q_wxyz)
        return BodyState(
            tuple(c + g(0, n.position_m) for c in s.position_ned),  # type: ignore[arg-type]
            tuple(c + g(0, n.velocity_m_s) for c in s.velocity_ned),  # type: ignore[arg-type]
            q_from_euler(
                r + g(0, n.attitude_rad), p + g(0, n.attitude_rad), y + g(0, n.attitude_rad)
            ),
            tuple(c + g(0, n.rates_rad_s) for c in s.rates_frd),  # type: ignore[arg-type]
            s.rotor_speed,
            s.accel_frd,
            s.on_ground,
        )

    def _heartbeat_fields(self) -> tuple[int, int, int, int]:
        ap = self.ap
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if ap.flavour is Flavour.PX4:
            autopilot = mavlink.MAV_AUTOPILOT_PX4
            base |= mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
            base |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED | mavlink.MAV_MODE_FLAG_AUTO_ENABLED
        else:
            autopilot = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
            base |= mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
        if ap.armed:
            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        if ap.in_failsafe:
            status = mavlink.MAV_STATE_CRITICAL
        else:
            status = mavlink.MAV_STATE_ACTIVE if ap.armed else mavlink.MAV_STATE_STANDBY
        return autopilot, base, ap.mode.custom_mode, status

    def _send_heartbeat(self) -> None:
        autopilot, base, custom, status = self._heartbeat_fields()
        self._send(
            self._tx.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, autopilot, base, custom, status)
        )

    def _streams(self) -> None:
        """Emit what is due this step. The attitude quaternion goes last: it is the sample a
        controller answers, so everything of the same instant is already on the wire."""
        tick = self._ticks
        muted = self.ap.t_s < self._mute_until
        sample = mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION
        if muted or self._period[sample] is None:
            self._ls.engaged = False  # no sample to answer: lockstep has nothing to hold on to
        emit_sample = False
        for msg_id, period in self._period.items():
            if period is None or tick < self._next_tick[msg_id]:
                continue
            self._next_tick[msg_id] = max(self._next_tick[msg_id] + period, self._grain_after(tick))
            if muted and msg_id != mavlink.MAVLINK_MSG_ID_HEARTBEAT:
                continue
            if msg_id == sample:
                emit_sample = True
            else:
                self._emit(msg_id)
        if emit_sample:
            self._emit(sample)
            ls = self._ls
            if self.cfg.lockstep and ls.engaged:
                ls.awaiting_ms = self.t_ms
                ls.sent_wall = time.monotonic()
                ls.offboard_at_send = self.ap.mode.behaviour is Behaviour.OFFBOARD

    def _emit(self, msg_id: int) -> None:
        ap = self.ap
        tx = self._tx
        t_ms = self.t_ms
        t_us = self._ticks * 1_000_000 // self._hz
        M = mavlink
        if msg_id == M.MAVLINK_MSG_ID_HEARTBEAT:
            self._send_heartbeat()
            return
        s = self._observed()
        ofs = self.cfg.local_origin_offset_ned
        pos = tuple(a + b for a, b in zip(s.position_ned, ofs, strict=True))
        if msg_id == M.MAVLINK_MSG_ID_ATTITUDE:
            r, p, y = euler_from_q(s.q_wxyz)
            self._send(tx.attitude_encode(t_ms, r, p, y, *s.rates_frd))
        elif msg_id == M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION:
            self._send(tx.attitude_quaternion_encode(t_ms, *s.q_wxyz, *s.rates_frd))
        elif msg_id == M.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            if ap.position_valid:
                self._send(tx.local_position_ned_encode(t_ms, *pos, *s.velocity_ned))
        elif msg_id == M.MAVLINK_MSG_ID_ODOMETRY:
            if ap.position_valid:
                R = rotation_ned_frd(s.q_wxyz)
                v = s.velocity_ned
                v_frd = tuple(R[0][i] * v[0] + R[1][i] * v[1] + R[2][i] * v[2] for i in range(3))
                nan_cov = [math.nan] + [0.0] * 20
                self._send(
                    tx.odometry_encode(
                        t_us,
                        M.MAV_FRAME_LOCAL_NED,
                        M.MAV_FRAME_BODY_FRD,
                        *pos,
                        list(s.q_wxyz),
                        *v_frd,
                        *s.rates_frd,
                        nan_cov,
                        nan_cov,
                        0,
                        M.MAV_ESTIMATOR_TYPE_VIO,
                        100,
                    )
                )
        elif msg_id == M.MAVLINK_MSG_ID_HIGHRES_IMU:
            a = s.accel_frd
            self._send(
                tx.highres_imu_encode(
                    t_us, *a, *s.rates_frd, 0.21, 0.0, 0.42, 954.0, 0.0, -pos[2], 25.0, 0x1FFF
                )
            )
        elif msg_id == M.MAVLINK_MSG_ID_ATTITUDE_TARGET:
            mask = M.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE if self._rate_mode() else 0
            thrust = (
                ap.setpoint.thrust
                if ap.setpoint and ap.mode.behaviour is Behaviour.OFFBOARD
                else 0.0
            )
            self._send(
                tx.attitude_target_encode(t_ms, mask, list(ap.last_q_sp), *ap.last_rates_sp, thrust)
            )
        elif msg_id == M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            landed = M.MAV_LANDED_STATE_ON_GROUND if ap.landed else M.MAV_LANDED_STATE_IN_AIR
            if ap.armed and ap.mode.behaviour is Behaviour.LAND and not ap.landed:
                landed = M.MAV_LANDED_STATE_LANDING
            self._send(tx.extended_sys_state_encode(M.MAV_VTOL_STATE_MC, landed))
        elif msg_id == M.MAVLINK_MSG_ID_SYS_STATUS:
            health = _SENSORS
            if ap.position_valid and ap.params["MOCK_PREARM_FAIL"] < 1:
                health |= M.MAV_SYS_STATUS_PREARM_CHECK
            present = _SENSORS | M.MAV_SYS_STATUS_PREARM_CHECK
            drop = min(10000, self.counters["rx_bad"])
            self._send(
                tx.sys_status_encode(
                    present, present, health, 250, 16200, 500, 90, drop, 0, 0, 0, 0, 0
                )
            )
        elif msg_id == M.MAVLINK_MSG_ID_SYSTEM_TIME:
            epoch_us = 1_765_584_000_000_000  # a fixed simulated epoch: deterministic runs
            self._send(tx.system_time_encode(epoch_us + t_us, t_ms))
        elif msg_id == M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            if ap.position_valid:
                lat = HOME_LAT_DEG + math.degrees(pos[0] / _EARTH_R)
                lon = HOME_LON_DEG + math.degrees(
                    pos[1] / (_EARTH_R * math.cos(math.radians(HOME_LAT_DEG)))
                )
                v = s.velocity_ned
                hdg = int((math.degrees(euler_from_q(s.q_wxyz)[2]) % 360) * 100)
                self._send(
                    tx.global_position_int_encode(
                        t_ms,
                        int(lat * 1e7),
                        int(lon * 1e7),
                        int((HOME_ALT_M - pos[2]) * 1000),
                        int(-pos[2] * 1000),
                        int(v[0] * 100),
                        int(v[1] * 100),
                        int(v[2] * 100),
                        hdg,
                    )
                )
        elif msg_id == M.MAVLINK_MSG_ID_HOME_POSITION:
            if ap.position_valid:
                self._send(
                    tx.home_position_encode(
                        int(HOME_LAT_DEG * 1e7),
                        int(HOME_LON_DEG * 1e7),
                        int(HOME_ALT_M * 1000),
                        ofs[0],
                        ofs[1],
                        ofs[2],
                        [1.0, 0.0, 0.0, 0.0],
                        0.0,
                        0.0,
                        0.0,
                        t_us,
                    )
                )
        elif msg_id == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            self._send(
                tx.autopilot_version_encode(
                    _CAPABILITIES,
                    0x010F0000 if ap.flavour is Flavour.PX4 else 0x04050000,
                    0,
                    0,
                    0,
                    [0] * 8,
                    [0] * 8,
                    [0] * 8,
                    0x26AC,
                    0x11,
                    0x4D4F434B,
                )
            )

    def _rate_mode(self) -> bool:
        sp = self.ap.setpoint
        return bool(sp and sp.type_mask & mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE)

    # -- receiving ------------------------------------------------------------------------------
    def _drain_socket(self, until_answer: bool = False) -> None:
        """Handle every datagram waiting; ``until_answer``: stop right after the one that
        answers the awaited lockstep sample (what follows it belongs to the next sample)."""
        while not (until_answer and self._ls.awaiting_ms is None):
            try:
                data, addr = self.sock.recvfrom(65535)
            except BlockingIOError:
                return
            except OSError as exc:
                self.counters["rx_errors"] += 1
                log.debug("sitl_mock: receive failed: %s", exc)
                return
            self.counters["rx_packets"] += 1
            try:
                msgs = self._rx.parse_buffer(data) or []
            except Exception as exc:  # pymavlink raises on some malformed frames
                self.counters["rx_bad"] += 1
                log.debug("sitl_mock: unparsable packet from %s: %s", addr, exc)
                continue
            good = False
            for msg in msgs:
                kind = msg.get_type()
                if kind == "BAD_DATA" or kind.startswith("UNKNOWN"):
                    self.counters["rx_bad" if kind == "BAD_DATA" else "rx_unknown"] += 1
                    continue
                good = True
                self.received[kind] += 1
                with self.lock:
                    try:
                        self._handle(msg)
                    except (ValueError, TypeError, OverflowError) as exc:
                        self.counters["rx_rejected"] += 1
                        log.debug("sitl_mock: rejected %s: %s", kind, exc)
            if good and addr not in self.peers:
                self.peers.append(addr)

    def _for_us(self, target_system: int, target_component: int | None = None) -> bool:
        if target_system not in (0, self.cfg.system_id):
            return False
        return target_component is None or target_component in (0, self.cfg.component_id)

    def _handle(self, msg: Any) -> None:
        kind = msg.get_type()
        if self._rebooting_until is not None:
            return
        ap = self.ap
        if kind == "COMMAND_LONG":
            if self._for_us(msg.target_system, msg.target_component):
                self._command(msg)
        elif kind == "SET_ATTITUDE_TARGET":
            if self._for_us(msg.target_system, msg.target_component):
                if self.cfg.lockstep and not self._lockstep_takes(int(msg.time_boot_ms)):
                    return
                why = ap.attitude_target(
                    msg.type_mask,
                    tuple(msg.q),
                    (msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate),
                    msg.thrust,
                )
                if why:
                    self.counters["setpoints_rejected"] += 1
                    self._say_limited("sp", f"Setpoint rejected: {why}")
        elif kind == "SET_MODE":
            if self._for_us(msg.target_system):
                ap.set_mode_raw(msg.custom_mode)
        elif kind == "TIMESYNC":
            if msg.tc1 == 0:
                self._send(self._tx.timesync_encode(int(ap.t_s * 1e9), msg.ts1))
        elif kind == "PARAM_REQUEST_LIST":
            if self._for_us(msg.target_system):
                for i in range(len(ap.params.names)):
                    self._send_param(i)
        elif kind == "PARAM_REQUEST_READ":
            if self._for_us(msg.target_system):
                idx = msg.param_index
                if idx < 0:
                    name = _param_name(msg.param_id)
                    if name not in ap.params.values:
                        self._say_limited("param", f"Unknown parameter {name}")
                        return
                    idx = ap.params.names.index(name)
                if 0 <= idx < len(ap.params.names):
                    self._send_param(idx)
        elif kind == "PARAM_SET" and self._for_us(msg.target_system):
            name = _param_name(msg.param_id)
            value = float(msg.param_value)  # ArduPilot: the float is the value (set_float)
            if (
                self.ap.flavour is Flavour.PX4 and msg.param_type == mavlink.MAV_PARAM_TYPE_INT32
            ):  # PX4 reads an int32 bytewise from the float field
                value = float(struct.unpack("<i", struct.pack("<f", value))[0])
            why = ap.params.set(name, value)
            if why:
                self._say_limited("param", f"Param set rejected: {why}")
            if name in ap.params.values:
                self._send_param(ap.params.names.index(name))

    def _lockstep_takes(self, stamp_ms: int) -> bool:
        """Lockstep: whether a setpoint stamped ``stamp_ms`` is applied. Engaged, only the answer
        to the awaited sample is (one setpoint per sample: a repeat would land at a step that
        depends on the machine's speed). Not engaged, a setpoint that answers a recent sample
        engages; one stamped with another clock (a client that does not answer samples) is
        applied and leaves the mock free-running."""
        ls = self._ls
        if ls.awaiting_ms is not None and stamp_ms == ls.awaiting_ms:
            ls.answer_latency_s.append(time.monotonic() - ls.sent_wall)
            ls.awaiting_ms = None
            self.counters["lockstep_answers"] += 1
            return True
        if ls.engaged:
            self.counters["lockstep_ignored"] += 1
            return False
        if 0 <= self.t_ms - stamp_ms <= 1000:
            self._engage(stamp_ms)
        else:
            self.counters["lockstep_unstamped"] += 1
        return True

    def stats(self) -> dict[str, float]:
        """The clock and lockstep figures: achieved real-time factor (overall and recent), wall
        time given up when behind, lockstep answers, misses and answer latency (ms)."""
        c, ls = self.clock, self._ls
        lat = sorted(ls.answer_latency_s)

        def pct(q: float) -> float:
            return lat[min(len(lat) - 1, int(q * len(lat)))] * 1e3 if lat else math.nan

        return {
            "sim_s": c.sim_s,
            "real_time_factor": c.real_time_factor,
            "recent_factor": c.recent_factor,
            "speedup": c.speedup,
            "behind_events": float(c.behind_events),
            "behind_s": c.behind_s,
            "lockstep_answers": float(self.counters["lockstep_answers"]),
            "lockstep_misses": float(self.counters["lockstep_misses"]),
            "lockstep_ignored": float(self.counters["lockstep_ignored"]),
            "answer_latency_p50_ms": pct(0.5),
            "answer_latency_p99_ms": pct(0.99),
        }

    def _say_limited(self, key: str, text: str) -> None:
        """A STATUSTEXT at most once a second per kind, so a flood of bad input cannot flood us."""
        now = self.ap.t_s
        if now >= self._statustext_budget.get(key, -1.0):
            self._statustext_budget[key] = now + 1.0
            self.ap.say(mavlink.MAV_SEVERITY_WARNING, text)

    def _send_param(self, idx: int) -> None:
        ap = self.ap
        name = ap.params.names[idx]
        spec = ap.params.specs[name]
        ptype = mavlink.MAV_PARAM_TYPE_INT32 if spec.is_int else mavlink.MAV_PARAM_TYPE_REAL32
        value = ap.params.values[name]
        if spec.is_int and ap.flavour is Flavour.PX4:  # PX4: int32 bytewise in the float field
            value = struct.unpack("<f", struct.pack("<i", int(value)))[0]
        # ArduPilot sends every type cast to float (AP_Param::cast_to_float): 8 is 8.0
        self._send(
            self._tx.param_value_encode(name.encode(), value, ptype, len(ap.params.names), idx)
        )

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
        ap = self.ap
        M = mavlink
        c = msg.command
        p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        if c == M.MAV_CMD_COMPONENT_ARM_DISARM:
            result = ap.arm(p[0] >= 0.5, force=p[1] == 21196) if math.isfinite(p[0]) else DENIED
        elif c == M.MAV_CMD_DO_SET_MODE:
            if ap.flavour is Flavour.PX4:
                result = ap.set_mode_px4(p[0], p[1], p[2])
            else:
                result = ap.set_mode_ardupilot(p[1])
        elif c == M.MAV_CMD_NAV_LAND:
            result = ap.land()
        elif c == M.MAV_CMD_NAV_TAKEOFF:
            result = ap.takeoff(p[6] if math.isfinite(p[6]) else math.nan)
        elif c == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self._set_interval(p[0], p[1])
        elif c == M.MAV_CMD_REQUEST_MESSAGE:
            mid = int(p[0]) if math.isfinite(p[0]) else -1
            if mid in self._period or mid == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
                self._ack(c, ACCEPTED, msg)
                self._emit(mid)
                return
            result = UNSUPPORTED
        elif c == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self._ack(c, ACCEPTED, msg)
            self._emit(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
            return
        elif c == M.MAV_CMD_GET_HOME_POSITION:
            self._ack(c, ACCEPTED, msg)
            self._emit(M.MAVLINK_MSG_ID_HOME_POSITION)
            return
        elif c == M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN:
            if ap.armed:
                ap.say(M.MAV_SEVERITY_CRITICAL, "Reboot denied: armed")
                result = TEMPORARILY_REJECTED
            elif p[0] == 1:
                self._ack(c, ACCEPTED, msg)
                ap.say(M.MAV_SEVERITY_INFO, "Rebooting")
                self._rebooting_until = ap.t_s + 1.0
                return
            else:
                result = UNSUPPORTED
        else:
            result = UNSUPPORTED
        self._ack(c, result, msg)

    def _set_interval(self, msg_id_f: float, interval_us: float) -> int:
        if not (math.isfinite(msg_id_f) and math.isfinite(interval_us)):
            return DENIED
        mid = int(msg_id_f)
        if mid not in DEFAULT_RATES_HZ:
            self._say_limited("interval", f"Message {mid} cannot be streamed")
            return UNSUPPORTED
        if interval_us == -1:
            self._period[mid] = None
        elif interval_us == 0:
            self._period[mid] = self._ticks_of(1.0 / DEFAULT_RATES_HZ[mid])
        elif interval_us > 0:
            self._period[mid] = self._ticks_of(interval_us * 1e-6)
        else:
            return DENIED
        self._next_tick[mid] = self._grain_after(self._ticks)
        return ACCEPTED


def _param_name(raw: object) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return str(raw).rstrip("\x00")
