"""``vt-offboard shadow``: the law beside an autopilot that flies itself, commanding nothing.

The autopilot is flown by someone else (a pilot in position mode, a mission, another offboard
program). Shadow connects to it (PX4's GCS link, UDP 14550, works beside a ground station),
and at the loop rate runs the flight's own decision step (:meth:`vt_offboard.pilot.Pilot.decide`:
the law, the supervisor and its fallback policy) on the live estimate, and *discards* the
command. Each cycle's row logs what the law would have commanded beside what the autopilot's
controller commanded (its ATTITUDE_TARGET: normalised thrust and FRD body rates) and the law's
certificate (``V``, ``W``, ``ξ``); the supervisor's verdicts (fallback, land) are computed,
logged and counted, never acted on.

What goes out: our HEARTBEAT (:meth:`Session.spin`), SET_MESSAGE_INTERVAL (COMMAND_LONG 511)
for the streams, PARAM_REQUEST_READ for the hover thrust. Nothing else can: the link is a
:class:`ListenOnlyLink`, which refuses (and counts, ``tx_refused_shadow``) every other message
before it is encoded. No setpoint, no mode change, no arming, no parameter write.

The reference (Section V's ``p_d`` and its derivatives):

- by default the autopilot's own position setpoint, POSITION_TARGET_LOCAL_NED
  (:class:`SetpointReference`). PX4 v1.16 fills its velocity and acceleration fields with its
  position and velocity loops' *outputs* (measured on PX4 SIH: a client streaming 1.0 m/s
  east read back 1.39–1.59 m/s east and 0.1–0.3 m/s north and down; its acceleration is the
  velocity PID's output), not the reference's derivatives, so for PX4 (``--setpoint-derivatives
  auto``) they are taken from the setpoint's history: a least-squares quadratic through the
  last ``fit_window_s`` of setpoints, by their own timestamps, evaluated at the cycle's time.
  Why that filter: the setpoints arrive as a 10–50 Hz staircase whose samples alias against
  the stream's clock (repeated and skipped values), so finite differences spike by the whole
  step every few samples; a causal low-pass (a state-variable filter) gives smooth
  derivatives but lags the position by its group delay (4/ω: 0.2 s at ω = 20 rad/s, 0.2 m at
  1 m/s, which the law would read as a tracking error); the fit is exact for any motion of
  constant acceleration, uses the true sample times (jitter and repeats cost nothing), and
  lags by nothing. Its price: ``p_d⁽³⁾ = p_d⁽⁴⁾ = 0`` (a quadratic), so ``ġ`` and ``g̈`` carry
  no reference feed-forward but the drag term. Where an autopilot's fields are the reference's
  (``--setpoint-derivatives message``, the default for ArduPilot), they are used as given,
  field by field as the type_mask allows, the position brought to the cycle's time with them.
- or ``--trajectory``, anchored as ``fly`` anchors it (origin at the vehicle, x along its
  heading, the transfer and the ramp), from where the vehicle is when shadow starts.

The log (``DIR/flight.npz``, :mod:`vt_offboard.flightlog`) has the flight log's columns and
:data:`SHADOW_COLUMNS` after them; ``action`` is the verdict the flight would have acted on (0
the law, 1 fallback, 2 land). The comparison (:func:`vt_offboard.replay.shadow.compare`) is the
same in the printed summary and in ``vt-offboard replay DIR``.
"""

from __future__ import annotations

import collections
import logging
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike
from pymavlink.dialects.v20 import common as mavlink

from vt_offboard.control import VectorThrustController
from vt_offboard.errors import ConfigError, ForcedExit, LinkTimeout, StopRequested
from vt_offboard.flight import Anchor, FlightConfig, FlightLaw, elapsed_s
from vt_offboard.flightlog import read_flight_log
from vt_offboard.frames import ned_to_enu_floats, paper_attitude_floats
from vt_offboard.mavlink.link import Link, open_flight_link
from vt_offboard.mavlink.session import Session
from vt_offboard.mavlink.signing import LinkSecurity
from vt_offboard.pilot import Decision, Pilot
from vt_offboard.recorder import FlightRecorder, FlightReport
from vt_offboard.replay.shadow import compare, comparison_lines
from vt_offboard.stop import StopRequest
from vt_offboard.supervisor import Action, SafetyLimits, Supervisor
from vt_offboard.trajectory import Reference, ReferenceFloats, Trajectory

log = logging.getLogger("vt_offboard.shadow")

Vec3 = tuple[float, float, float]
_NAN3: Vec3 = (math.nan, math.nan, math.nan)
_ZERO3: Vec3 = (0.0, 0.0, 0.0)

#: the columns shadow adds to the flight log (after :data:`~vt_offboard.flightlog.COLUMNS`):
#:
#: - ``ap_t_s``: the autopilot's time (s since boot) of its latest ATTITUDE_TARGET;
#:   ``ap_thrust_norm`` its thrust (0..1), ``ap_rate_x/y/z`` its body rates (FRD, rad/s),
#:   ``ap_type_mask`` its type mask — what the autopilot's controller commanded;
#: - ``sp_t_s``, ``sp_type_mask``: the time and type mask of the latest POSITION_TARGET_LOCAL_NED
#:   taken as the reference (NaN with ``--trajectory``);
#: - ``ref_vel_x/y/z``, ``ref_acc_x/y/z``: the reference's velocity (m/s) and acceleration (m/s²)
#:   the law ran on, ENU (its position is ``p_ref_x/y/z``).
SHADOW_COLUMNS: tuple[str, ...] = (
    "ap_t_s",
    "ap_thrust_norm",
    "ap_rate_x",
    "ap_rate_y",
    "ap_rate_z",
    "ap_type_mask",
    "sp_t_s",
    "sp_type_mask",
    "ref_vel_x",
    "ref_vel_y",
    "ref_vel_z",
    "ref_acc_x",
    "ref_acc_y",
    "ref_acc_z",
)
_NO_EXTRA_REF = (math.nan,) * 6
#: the verdict changes kept in the log's metadata (a flight of flapping verdicts stays bounded)
MAX_VERDICTS = 200

_PT = mavlink
_POS_IGNORE = (
    _PT.POSITION_TARGET_TYPEMASK_X_IGNORE
    | _PT.POSITION_TARGET_TYPEMASK_Y_IGNORE
    | _PT.POSITION_TARGET_TYPEMASK_Z_IGNORE
)
_VEL_IGNORE = (
    _PT.POSITION_TARGET_TYPEMASK_VX_IGNORE
    | _PT.POSITION_TARGET_TYPEMASK_VY_IGNORE
    | _PT.POSITION_TARGET_TYPEMASK_VZ_IGNORE
)
_ACC_IGNORE = (
    _PT.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | _PT.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | _PT.POSITION_TARGET_TYPEMASK_AZ_IGNORE
)
#: AFX/AFY/AFZ are forces, not accelerations
_FORCE = _PT.POSITION_TARGET_TYPEMASK_FORCE_SET


# -- the link that cannot command -------------------------------------------------------------
def shadow_may_send(msg: Any) -> bool:
    """What shadow may send: our HEARTBEAT, SET_MESSAGE_INTERVAL, PARAM_REQUEST_READ."""
    kind = msg.get_type()
    if kind in ("HEARTBEAT", "PARAM_REQUEST_READ"):
        return True
    return bool(kind == "COMMAND_LONG" and msg.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL)


class ListenOnlyLink(Link):
    """A :class:`Link` that sends only what :func:`shadow_may_send` allows (anything else is
    refused before it is encoded, counted as ``tx_refused_shadow`` and logged) and hands every
    message received to ``tap`` (the autopilot's ATTITUDE_TARGET and POSITION_TARGET_LOCAL_NED,
    which :class:`~vt_offboard.mavlink.session.Session` does not keep with their timestamps)."""

    def __init__(self, *args: Any, tap: Callable[[Any], None] | None = None, **kw: Any) -> None:
        super().__init__(*args, **kw)
        self.tap = tap
        #: what was sent, by message (COMMAND_LONGs by command id)
        self.sent: collections.Counter[str] = collections.Counter()

    def send(self, msg: Any) -> bool:
        """Send ``msg`` if shadow may (False, counted and logged, otherwise)."""
        if not shadow_may_send(msg):
            self.counters["tx_refused_shadow"] += 1
            log.error("shadow refused to send %s: it commands nothing", msg.get_type())
            return False
        kind = msg.get_type()
        self.sent[f"{kind}({msg.command})" if kind == "COMMAND_LONG" else kind] += 1
        return super().send(msg)

    def recv(self, timeout_s: float) -> list[Any]:
        """:meth:`Link.recv`, each message shown to ``tap`` first."""
        msgs = super().recv(timeout_s)
        tap = self.tap
        if tap is not None:
            for m in msgs:
                tap(m)
        return msgs


# -- the autopilot's own commands and setpoints -----------------------------------------------
@dataclass(frozen=True, slots=True)
class AutopilotCommand:
    """One ATTITUDE_TARGET: the autopilot's time (s), type mask, thrust (0..1), rates (FRD)."""

    t_s: float
    type_mask: int
    thrust_norm: float
    rates_frd: Vec3


@dataclass(frozen=True, slots=True)
class SetpointSample:
    """One POSITION_TARGET_LOCAL_NED taken as reference: time (s), type mask, and ENU position,
    velocity and acceleration (m, m/s, m/s²; velocity/acceleration None when not given)."""

    t_s: float
    type_mask: int
    position_enu: Vec3
    velocity_enu: Vec3 | None
    acceleration_enu: Vec3 | None


class SetpointReference:
    """The autopilot's position setpoint as the law's trajectory (module docstring).

    Fed with :meth:`add`; :meth:`at` gives ``p_d`` and its derivatives (ENU) at an autopilot
    time: ``fit`` (a least-squares quadratic through the setpoints of the last ``window_s``,
    by their timestamps) or ``message`` (the fields the type mask gives; missing ones fitted).
    As a :class:`~vt_offboard.trajectory.Trajectory` for :class:`FlightLaw`, its time is the
    route's clock from ``t0_s`` and its positions are in the anchor's frame (ENU turned by
    ``-yaw_enu``, origin at the ENU origin): :meth:`anchor` sets both."""

    def __init__(self, derivatives: Literal["fit", "message"], window_s: float) -> None:
        if derivatives not in ("fit", "message"):
            raise ConfigError(f"setpoint derivatives must be fit or message, got {derivatives!r}")
        if not (math.isfinite(window_s) and window_s > 0):
            raise ConfigError(f"the setpoint fit window must be > 0 s, got {window_s}")
        self.derivatives = derivatives
        self.window_s = window_s
        self._samples: collections.deque[SetpointSample] = collections.deque(maxlen=256)
        self.t0_s = 0.0
        self._cos_sin = (1.0, 0.0)
        #: setpoints refused: not a whole position (an axis ignored or NaN), out of order
        self.refused: collections.Counter[str] = collections.Counter()

    def anchor(self, t0_s: float, yaw_enu: float) -> Anchor:
        """Route time 0 at autopilot time ``t0_s``; the anchor frame turned by ``yaw_enu``. The
        :class:`Anchor` to give :class:`FlightLaw` with ``takeoff_s`` (its transfer is over
        before the route begins) and no ramp."""
        self.t0_s = t0_s
        self._cos_sin = (math.cos(yaw_enu), math.sin(yaw_enu))
        return Anchor((0.0, 0.0, 0.0), yaw_enu, t0_s)

    @property
    def latest(self) -> SetpointSample | None:
        """The newest setpoint taken (None before the first)."""
        return self._samples[-1] if self._samples else None

    def add(self, t_s: float, type_mask: int, pos_ned: Vec3, vel_ned: Vec3, acc_ned: Vec3) -> bool:
        """One POSITION_TARGET_LOCAL_NED (MAV_FRAME_LOCAL_NED); False when refused."""
        if type_mask & _POS_IGNORE or not all(map(math.isfinite, pos_ned)):
            self.refused["no position"] += 1
            return False
        if self._samples and t_s <= self._samples[-1].t_s:
            self.refused["out of order"] += 1
            return False
        vel = ned_to_enu_floats(vel_ned)
        acc = ned_to_enu_floats(acc_ned)
        has_vel = not type_mask & _VEL_IGNORE and all(map(math.isfinite, vel))
        has_acc = not type_mask & (_ACC_IGNORE | _FORCE) and all(map(math.isfinite, acc))
        self._samples.append(
            SetpointSample(
                t_s,
                type_mask,
                ned_to_enu_floats(pos_ned),
                vel if has_vel else None,
                acc if has_acc else None,
            )
        )
        return True

    def _fit(self, t_s: float) -> tuple[Vec3, Vec3, Vec3]:
        """Position, velocity and acceleration at ``t_s`` of the least-squares quadratic (fewer
        than three setpoints in the window: a line, or the point held)."""
        newest = self._samples[-1]
        since = newest.t_s - self.window_s
        pts = [s for s in self._samples if s.t_s >= since]
        n = len(pts)
        if n == 1:
            return newest.position_enu, _ZERO3, _ZERO3
        tau = np.array([s.t_s - t_s for s in pts])
        P = np.array([s.position_enu for s in pts])
        order = 2 if n >= 3 else 1
        A = np.vander(tau, order + 1, increasing=True)  # columns 1, τ, τ²
        coef, *_ = np.linalg.lstsq(A, P, rcond=None)
        p = coef[0]
        v = coef[1]
        a = 2.0 * coef[2] if order == 2 else np.zeros(3)
        return _f3(p), _f3(v), _f3(a)

    def at(self, t_s: float) -> ReferenceFloats:
        """``p_d, ṗ_d, p̈_d, p_d⁽³⁾, p_d⁽⁴⁾`` (ENU) at autopilot time ``t_s``; zeros before the
        first setpoint (the shadow loop runs the law only once one came)."""
        newest = self.latest
        if newest is None:
            return _ZERO3, _ZERO3, _ZERO3, _ZERO3, _ZERO3
        p, v, a = self._fit(t_s)
        if self.derivatives == "message":
            v_msg, a_msg = newest.velocity_enu, newest.acceleration_enu
            if v_msg is not None:
                a = a_msg if a_msg is not None else a
                dt = t_s - newest.t_s
                p = tuple(
                    newest.position_enu[i] + v_msg[i] * dt + 0.5 * a[i] * dt * dt for i in range(3)
                )  # type: ignore[assignment]
                v = v_msg
            elif a_msg is not None:
                a = a_msg
        return p, v, a, _ZERO3, _ZERO3

    # -- the Trajectory protocol, in the anchor's frame and the route's clock ------------------
    def sample_floats(self, t_s: float) -> ReferenceFloats:
        """:meth:`at` the route time ``t_s``, turned into the anchor's frame."""
        c, s = self._cos_sin
        out = []
        for x, y, z in self.at(self.t0_s + t_s):
            out.append((c * x + s * y, -s * x + c * y, z))
        return out[0], out[1], out[2], out[3], out[4]

    def sample(self, t_s: ArrayLike) -> Reference:
        """:meth:`sample_floats` at one or N route times ((3,) or (N, 3) arrays)."""
        t = np.asarray(t_s, dtype=float)
        rows = [self.sample_floats(float(x)) for x in np.atleast_1d(t)]
        arr = np.array(rows, dtype=float).transpose(1, 0, 2)  # (5, N, 3)
        if t.ndim == 0:
            return Reference(*(arr[k, 0] for k in range(5)))
        return Reference(*(arr[k] for k in range(5)))


def _f3(a: Any) -> Vec3:
    return float(a[0]), float(a[1]), float(a[2])


class TargetTap:
    """Keeps the autopilot's latest ATTITUDE_TARGET and feeds its POSITION_TARGET_LOCAL_NED to
    the reference; only messages of the autopilot (``ids``, set once discovered)."""

    def __init__(self, setpoints: SetpointReference | None) -> None:
        self.ids: tuple[int, int] | None = None
        self.setpoints = setpoints
        self.command: AutopilotCommand | None = None
        self.counts: collections.Counter[str] = collections.Counter()

    def __call__(self, m: Any) -> None:
        if self.ids is None or (m.get_srcSystem(), m.get_srcComponent()) != self.ids:
            return
        kind = m.get_type()
        if kind == "ATTITUDE_TARGET":
            t = m.time_boot_ms * 1e-3
            rates = (float(m.body_roll_rate), float(m.body_pitch_rate), float(m.body_yaw_rate))
            prev = self.command
            if prev is not None and t < prev.t_s:
                self.counts["attitude_target_out_of_order"] += 1
                return
            self.command = AutopilotCommand(t, int(m.type_mask), float(m.thrust), rates)
            self.counts["attitude_target"] += 1
        elif kind == "POSITION_TARGET_LOCAL_NED":
            self.counts["position_target"] += 1
            if self.setpoints is None:
                return
            if m.coordinate_frame != mavlink.MAV_FRAME_LOCAL_NED:
                self.setpoints.refused[f"frame {m.coordinate_frame}"] += 1
                return
            self.setpoints.add(
                m.time_boot_ms * 1e-3,
                int(m.type_mask),
                (float(m.x), float(m.y), float(m.z)),
                (float(m.vx), float(m.vy), float(m.vz)),
                (float(m.afx), float(m.afy), float(m.afz)),
            )


# -- configuration and report -----------------------------------------------------------------
@dataclass(frozen=True)
class ShadowConfig:
    """Everything ``vt-offboard shadow`` is told (units in the names; see ``--help``)."""

    connect: str = "udpin:0.0.0.0:14550"
    duration_s: float = 20.0
    rate_hz: float = 100.0
    log_dir: Path | None = None
    autopilot: Literal["auto", "px4", "ardupilot"] = "auto"
    hover_thrust: float | None = None
    #: the rate asked for ATTITUDE_TARGET and POSITION_TARGET_LOCAL_NED (Hz)
    target_hz: float = 50.0
    setpoint_derivatives: Literal["auto", "message", "fit"] = "auto"
    fit_window_s: float = 0.3
    system_id: int = 245
    discover_timeout_s: float = 10.0
    position_timeout_s: float = 5.0
    heartbeat_timeout_s: float = 3.0
    flight: FlightConfig = field(default_factory=FlightConfig)
    limits: SafetyLimits = field(default_factory=SafetyLimits)
    security: LinkSecurity = field(default_factory=LinkSecurity)

    def __post_init__(self) -> None:
        if not 0 < self.duration_s < math.inf:
            raise ConfigError(f"--duration must be > 0 s and finite, got {self.duration_s}")
        if not 20.0 <= self.rate_hz <= 500.0:
            raise ConfigError(f"--rate-hz must be in [20, 500], got {self.rate_hz}")
        if not 1.0 <= self.target_hz <= 500.0:
            raise ConfigError(f"--target-hz must be in [1, 500], got {self.target_hz}")
        if self.setpoint_derivatives not in ("auto", "message", "fit"):
            raise ConfigError(
                "--setpoint-derivatives must be auto, message or fit, got "
                f"{self.setpoint_derivatives!r}"
            )
        if self.security.setup_signing:
            raise ConfigError("shadow sends no SETUP_SIGNING: it changes nothing on the vehicle")


@dataclass
class ShadowReport(FlightReport):
    """A flight report (cycles, latency, the law's tracking error, the hover thrust, link
    counters, log paths) plus what shadow compared."""

    reference: str = ""
    #: :func:`vt_offboard.replay.shadow.compare` of the log's rows
    comparison: dict[str, Any] = field(default_factory=dict)
    #: what we sent, by message (COMMAND_LONG by command id)
    sent: dict[str, int] = field(default_factory=dict)
    #: cycles with no reference yet (no whole position setpoint received)
    no_reference_cycles: int = 0
    #: ATTITUDE_TARGET / POSITION_TARGET_LOCAL_NED received; setpoints refused, by reason
    targets: dict[str, int] = field(default_factory=dict)
    setpoints_refused: dict[str, int] = field(default_factory=dict)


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
            "connect": self.cfg.connect,
            "rate_hz": self.cfg.rate_hz,
            "flight": asdict(self.cfg.flight),
            "limits": asdict(self.cfg.limits),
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
        r, hz = self.cfg.rate_hz, self.cfg.target_hz
        for msg_id, rate in (
            (mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, r),
            (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, r),
            (mavlink.MAVLINK_MSG_ID_ODOMETRY, r),
            (mavlink.MAVLINK_MSG_ID_HIGHRES_IMU, 50.0),
            (mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 5.0),
            (mavlink.MAVLINK_MSG_ID_ATTITUDE_TARGET, hz),
            (mavlink.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED, hz),
        ):
            s.set_interval(msg_id, rate)  # a refusal is logged; shadow goes on with less

    def _hover_thrust(self, s: Session, kind: str) -> float:
        hover = self.cfg.hover_thrust
        if hover is None:
            name = "MPC_THR_HOVER" if kind == "px4" else "MOT_THST_HOVER"
            hover = s.read_param(name)
            if hover is None or not 0.05 < hover < 0.95:
                log.warning("no usable %s (%s): starting the hover estimate at 0.5", name, hover)
                hover = 0.5
        lo, hi = self.cfg.flight.hover_bounds
        return float(min(max(hover, lo), hi))

    def _wait_estimate(self, s: Session) -> None:
        """A position and an attitude within ``position_timeout_s`` of the autopilot's time
        (a wall-clock bound for an autopilot whose clock does not run)."""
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
        raise LinkTimeout(
            f"no position estimate (LOCAL_POSITION_NED or ODOMETRY) and attitude within "
            f"{self.cfg.position_timeout_s:g} s"
        )

    def _start(self, s: Session) -> None:
        """Start the route's clock at the newest attitude sample, anchored: the trajectory as
        ``fly`` anchors it, or the setpoints in the local frame turned to the vehicle's
        heading (the law holds that heading, as ``fly`` does)."""
        assert s.telem is not None
        assert self.law is not None
        e = s.telem.est
        t0 = e.t_att_s
        if self.setpoints is not None:
            yaw = paper_attitude_floats(e.q_wxyz, _ZERO3)[4]
            self.setpoints.anchor(t0, yaw)
            # the transfer lies before the start: route time 0 is shadow's first sample
            self.law.anchor = Anchor((0.0, 0.0, 0.0), yaw, t0 - self.law.cfg.takeoff_s)
        else:
            self.recorder.note_anchor(self.law.start(t0, e.position_ned, e.q_wxyz))
        self.supervisor.arm_fence(e.position_ned)
        self._t_start = t0
        log.info("shadow started at autopilot time %.3f s", t0)

    def _loop(self, s: Session) -> None:
        assert s.telem is not None
        assert self._t_start is not None
        cfg = self.cfg
        reboots = s.telem.reboots
        wall_end = time.monotonic() + 4 * cfg.duration_s + 10.0  # a clock that stops
        while True:
            s.spin(self._wait_s())
            wall = time.monotonic()
            now = s.telem.clock.now(wall)
            why = ""
            if s.telem.reboots != reboots:
                why = "the autopilot rebooted (its clock went back)"
            elif s.telem.link_age_s(wall) > cfg.heartbeat_timeout_s:
                why = f"nothing from the autopilot for {cfg.heartbeat_timeout_s:g} s: link lost"
            elif wall > wall_end:
                why = "the autopilot's clock stopped advancing"
            elif elapsed_s(now, self._t_start) >= cfg.duration_s:
                self.report.outcome = "completed"
                self.report.reason = f"shadowed {cfg.duration_s:g} s, nothing commanded"
                return
            if why:
                self.report.outcome, self.report.reason = "link", why
                raise LinkTimeout(why)

    def _wait_s(self) -> float:
        s = self.session
        if s is None or s.telem is None:
            return 0.005
        now = s.telem.clock.now(time.monotonic())
        due = (self._next_out_ap - now) / max(s.telem.clock.rate, 1e-3)
        return min(max(due, 0.0), 0.02)

    # -- every pass ------------------------------------------------------------------------------
    def _on_pass(self, new_att: bool, recv_wall: float, wall: float) -> None:
        """A cycle on each new attitude sample, or on the timer at ``rate_hz`` when samples
        stop (staleness then shows), as the bridge's loop; the decision is logged, not sent."""
        s = self.session
        t0 = self._t_start
        if s is None or s.telem is None or t0 is None:
            return
        now = s.telem.est.t_att_s if new_att else s.telem.clock.now(wall)
        if not (new_att or now >= self._next_out_ap) or not now >= t0:
            return
        self._next_out_ap = now + (1.2 if new_att else 1.0) / self.cfg.rate_hz
        self._cycle(s, now, recv_wall if new_att else wall)

    def _cycle(self, s: Session, now: float, recv_wall: float) -> None:
        assert s.telem is not None
        assert self.pilot is not None
        assert self.law is not None
        sp = self.setpoints
        if sp is not None and sp.latest is None:
            self.report.no_reference_cycles += 1
            return
        e = s.telem.est
        at = self.tap.command
        if at is not None and now - at.t_s <= self.cfg.limits.stale_s:
            # the thrust models (hover estimate, disturbance observer) see what was flown: the
            # autopilot's thrust; a stale one (PX4's, frozen, in rates-only offboard) is not
            self.law.thrust_flown(at.thrust_norm)
        d = self.pilot.decide(e, now, s.landed_state)  # pure; its command is discarded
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
            _, v, a, _, _ = self.law.reference_floats(now)
            ref = (*v, *a)
        self.recorder.record(
            now, decided, recv_wall, e, d, s.telem.heartbeat, t_traj, (*ap, *spv, *ref)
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

    # -- the report --------------------------------------------------------------------------------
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


def summary_lines(r: ShadowReport) -> list[str]:
    """The printed summary: how it ended, the reference, the comparison, what was sent."""
    lines = [f"shadow {(r.outcome or 'ended').replace('_', ' ')}: {r.reason}"]
    lines.append(f"  autopilot {r.autopilot or '?'}; reference: {r.reference or '-'}")
    if r.cycles:
        lines.append(
            f"  decisions {r.cycles} ({r.output_rate_hz:.0f} Hz), the law's tracking error RMS "
            f"{r.rms_error_m * 100:.2f} cm, hover thrust {r.hover_thrust:.4f}"
        )
    if r.no_reference_cycles:
        lines.append(f"  {r.no_reference_cycles} cycles without a reference (no setpoint yet)")
    if r.comparison:
        lines.extend(comparison_lines(r.comparison))
    sent = ", ".join(f"{k} {v}" for k, v in sorted(r.sent.items())) or "nothing"
    lines.append(f"  sent: {sent} (nothing that commands)")
    refused = r.link_counters.get("tx_refused_shadow", 0)
    if refused:
        lines.append(f"  warning: {refused} messages refused by the listen-only link (a bug)")
    if r.log_path:
        lines.append(f"  log: {r.log_path}  tlog: {r.tlog_path}")
    lines.extend(f"  warning: {problem}" for problem in r.log_problems)
    return lines
