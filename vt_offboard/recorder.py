"""What a flight leaves behind: its columnar log and the figures of its report.

:class:`FlightRecorder` owns everything the bridge used to keep on the side of flying: the log
directory (picked and checked before the link opens), the flight log writer (one row a cycle,
on its own thread), the per-cycle statistics (latency, tracking error, fallbacks) and, at the
end, the report's figures and what each log lost. The bridge calls :meth:`record` once a cycle
and :meth:`finish` once; it keeps only the session's sequence and the sending.

Frames and units: rows are in MAVLink's NED / FRD for the telemetry (``x_ned`` … ``yawspeed``,
m, m/s, rad/s) and in the paper's z-up frame for the law (``p`` … ``tau``); times in seconds of
the autopilot's clock (``t_s``) or of the local monotonic clock (``wall_s``, ``latency_s``).
"""

from __future__ import annotations

import array
import contextlib
import logging
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from vt_offboard.flightlog import (
    CHUNK_DIR_NAME,
    COLUMNS,
    FlightLogWriter,
    estimate_log_bytes,
    prepare_log_dir,
)
from vt_offboard.pilot import Decision
from vt_offboard.supervisor import Action

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence

    from vt_offboard.flight import Anchor

log = logging.getLogger("vt_offboard.bridge")
#: supervisor decisions kept for the log (``meta["decisions"]``): the reason of each change
MAX_DECISIONS = 10_000


class LiveSink(Protocol):
    """Where the rows go besides the log while flying (:class:`vt_offboard.viewer.live.LiveView`):
    every method returns at once, never blocking the loop."""

    def start_flight(self, meta: Mapping[str, Any]) -> None: ...
    def note_start(self, fence_center_enu: Sequence[float] | None) -> None: ...
    def offer(self, row: Sequence[float], reason: str = "") -> None: ...


@dataclass
class FlightReport:
    """What happened: why the flight ended, and the figures."""

    outcome: str = ""
    reason: str = ""
    autopilot: str = ""
    cycles: int = 0
    fallback_cycles: int = 0
    #: cycles that re-sent the law's last command, no new attitude sample (``Decision.held``)
    held_cycles: int = 0
    flight_time_s: float = 0.0
    output_rate_hz: float = 0.0
    latency_p50_ms: float = math.nan
    latency_p99_ms: float = math.nan
    rms_error_m: float = math.nan
    rms_error_last_5s_m: float = math.nan
    hover_thrust: float = math.nan
    #: the drag per unit mass in use at the end (1/s): the setting, or its in-flight estimate
    drag_per_mass: float = math.nan
    #: the largest ``|ŵ_x|, |ŵ_y|, |ŵ_z|`` of the flown cycles (m/s², ENU; zeros with the
    #: observer off): how near it came to its bound ``disturbance_max``
    w_hat_max_m_s2: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    log_path: str = ""
    tlog_path: str = ""
    #: ``flight.mcap`` (Foxglove) beside the log; "" when not written (no log, no foxglove-sdk)
    mcap_path: str = ""
    link_counters: dict[str, int] = field(default_factory=dict)
    rejected_samples: dict[str, int] = field(default_factory=dict)
    #: what the logs lost, one line each (a full disk, a writer behind); empty when whole
    log_problems: list[str] = field(default_factory=list)
    #: who had the vehicle at the end (:class:`vt_offboard.authority.Control`'s value)
    authority: str = ""
    #: when someone else took the vehicle: why, its mode then, armed, the STATUSTEXTs and
    #: COMMAND_ACKs of the 5 s before, another system's setpoints; empty otherwise
    taken_over: dict[str, Any] = field(default_factory=dict)
    #: our own hand-over: how long from its decision to the autopilot's confirmation (s), and
    #: the refusals met on the way
    handover_s: float = math.nan
    handover_refusals: list[str] = field(default_factory=list)
    #: the autopilot's time the hand-over began (s), NaN when there was none
    handover_t_s: float = math.nan
    #: the vehicle's health when the gates passed (battery, GPS, estimator)
    health_start: dict[str, Any] = field(default_factory=dict)
    #: ``--dry-run``: what would be flown (the route's needs, the cone, the rates, the link)
    dry_run: dict[str, Any] = field(default_factory=dict)
    #: loop passes that came later than the stale limit, and the longest (s, autopilot time)
    loop_stalls: int = 0
    max_stall_s: float = 0.0

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly."""
        return asdict(self)


#: the flight log's ``action`` column
ACTION_CODES = {Action.FLY: 0, Action.FALLBACK: 1, Action.LAND: 2, Action.HANDOVER: 3}


#: the law's columns of a row without a law evaluation (fallback, landing): NaN
_NO_LAW = (math.nan,) * (COLUMNS.index("action") - COLUMNS.index("p_x"))


class FlightRecorder:
    """The flight log and the report's per-cycle figures of one flight.

    ``log_dir`` None: no log files (the figures are still kept); ``rate_hz`` and ``flight_s``
    size the space check of the log directory (the whole flight, with set-up and landing)."""

    def __init__(
        self, log_dir: Path | None, rate_hz: float, flight_s: float, live: LiveSink | None = None
    ) -> None:
        self._asked_dir = log_dir
        #: the live view's sink (``--live``), fed the same rows as the log
        self.live = live
        #: ``[wall_s, reason]`` at each change of the supervisor's reason (the MCAP's reasons)
        self.decisions: list[list[Any]] = []
        self.decisions_dropped = 0
        self._last_reason: str | None = None
        self._need_bytes = estimate_log_bytes(rate_hz, flight_s)
        self._dir: Path | None = None
        self.writer: FlightLogWriter | None = None
        # 8 bytes a cycle each, not a float object's 32 (the 30-minute soak: bench_soak.py)
        self.latencies_s = array.array("d")
        self._errors_m = array.array("d")
        self._err_t_s = array.array("d")
        self.cycles = 0
        self.fallback_cycles = 0
        self.held_cycles = 0
        #: the live figures: the last tracking error (m) and the sum of squares on the route
        self.error_now_m = math.nan
        self._sq_sum, self._sq_n = 0.0, 0
        self._w_max = [0.0, 0.0, 0.0]

    def log_dir(self) -> Path | None:
        """The flight's log directory, picked, claimed and checked (writable, room for the whole
        flight) once, before the link opens: ``--log DIR``, or ``DIR-2``, … when DIR already
        holds a flight (:func:`~vt_offboard.flightlog.prepare_log_dir`). LogDirError: exit 2."""
        if self._asked_dir is None:
            return None
        if self._dir is None:
            self._dir = prepare_log_dir(self._asked_dir, self._need_bytes)
        return self._dir

    def open(self, meta: dict[str, Any], extra_columns: tuple[str, ...] = ()) -> str:
        """Start the flight log (``flight.npz`` in :meth:`log_dir`) with ``meta``; its path, or
        ``""`` without a log directory. ``extra_columns`` follow :data:`COLUMNS` in every row
        (:meth:`record`'s ``extra``)."""
        if self.live is not None:
            self.live.start_flight(meta)
        d = self.log_dir()
        if d is None:
            return ""
        # rows go to a writer thread
        self.writer = FlightLogWriter(d / "flight.npz", meta, extra_columns=extra_columns)
        return str(self.writer.path)

    def note_anchor(self, anchor: Anchor, fence_center_enu: Sequence[float] | None = None) -> None:
        """Where the route was anchored: the log's metadata (replay rebuilds it from there); and
        the geofence's centre (ENU, m) when given (the views draw the fence)."""
        fence = None if fence_center_enu is None else [float(x) for x in fence_center_enu]
        if self.writer is not None:
            self.writer.meta["anchor"] = asdict(anchor)
            if fence is not None:
                self.writer.meta["fence_center_enu"] = fence
        if self.live is not None:
            self.live.note_start(fence)

    def record(
        self,
        now: float,
        sent: float,
        recv_wall: float,
        est: Any,
        decision: Decision,
        hb: Any,
        t_traj_s: float,
        extra: tuple[float, ...] = (),
    ) -> None:
        """One cycle: its figures, a warning on fallbacks (the first, then every 50th), a row.

        ``now`` the cycle's autopilot time (s), ``sent``/``recv_wall`` the local monotonic times
        of the setpoint and of the sample it answers, ``est`` the estimate decided on, ``hb`` the
        last HEARTBEAT (or None), ``t_traj_s`` the time on the route; ``extra`` the values of the
        log's extra columns (:meth:`open`)."""
        self.cycles += 1
        if decision.held:
            # the law's last decision sent again: its row is already in the log, at its own
            # time (a second row would pair the old evaluation with this cycle's time), and its
            # error and latency are already counted
            self.held_cycles += 1
            return
        if decision.action is Action.FALLBACK:
            self.fallback_cycles += 1
            if self.fallback_cycles == 1 or self.fallback_cycles % 50 == 0:
                log.warning("fallback (level, hover thrust): %s", decision.reason)
        self.latencies_s.append(sent - recv_wall)
        cyc = decision.cycle
        if cyc is not None:
            p = cyc.p
            sq = p[0] * p[0] + p[1] * p[1] + p[2] * p[2]
            self.error_now_m = err = math.sqrt(sq)
            self._errors_m.append(err)
            self._err_t_s.append(cyc.t_traj_s)
            if cyc.t_traj_s >= 0:
                self._sq_sum += sq
                self._sq_n += 1
            wm, (w0, w1, w2) = self._w_max, cyc.w_hat
            # (conditional expressions, not max(): a builtin call costs more than the comparison)
            w0, w1, w2 = abs(w0), abs(w1), abs(w2)
            wm[0] = w0 if w0 > wm[0] else wm[0]
            wm[1] = w1 if w1 > wm[1] else wm[1]
            wm[2] = w2 if w2 > wm[2] else wm[2]
        reason = decision.reason
        if reason != self._last_reason:  # a change: rare (the reason is a constant while flying)
            self._last_reason = reason
            if len(self.decisions) < MAX_DECISIONS:
                self.decisions.append([sent, reason])
            else:
                self.decisions_dropped += 1
        if self.writer is None and self.live is None:
            return
        # the row in COLUMNS' order, filled positionally (a dict by column name cost 3x as much
        # per cycle; tests/unit/test_recorder.py checks every column against its source)
        row = [now, t_traj_s, sent, sent - recv_wall]
        extend = row.extend  # (not +=: a numpy vector would broadcast into the list)
        extend(est.position_ned)
        extend(est.velocity_ned)
        extend(est.q_wxyz)
        extend(est.rates_frd)
        if cyc is not None:
            o = cyc.law
            extend(cyc.p)
            extend(cyc.v)
            extend(cyc.n)
            extend(cyc.omega)
            extend(cyc.g)
            extend(cyc.g_dot)
            extend(cyc.g_ddot)
            row.append(o.thrust)
            extend(o.omega_cl)
            extend(o.tau)
            extend((o.V, o.W, o.xi))
            extend(cyc.p_ref_enu)
            extend(cyc.position_enu)
            row.append(cyc.thrust_norm)
            extend(cyc.rates_frd)
            extend((cyc.yaw_rate_up, cyc.hover_thrust, cyc.k_d))
            extend(cyc.w_hat)
        else:
            extend(_NO_LAW)
        extend(
            (
                float(ACTION_CODES[decision.action]),
                float(hb.armed) if hb else math.nan,
                float(hb.custom_mode) if hb else math.nan,
            )
        )
        if extra:
            extend(extra)
        if self.writer is not None:
            self.writer.append_row(row)
        if self.live is not None:
            self.live.offer(row, reason)  # the same list: neither side modifies it

    @property
    def rms_so_far_m(self) -> float:
        """Tracking error RMS on the route so far (m; NaN before the route)."""
        return math.sqrt(self._sq_sum / self._sq_n) if self._sq_n else math.nan

    def finish(self, r: FlightReport, tlog_stats: dict[str, Any]) -> None:
        """The report's figures (cycles, latency percentiles, tracking error RMS on the route and
        over its last 5 s), what the logs lost; then the flight log closed (``r`` is stored in its
        metadata first, with the link counters already in ``r``)."""
        r.cycles, r.fallback_cycles = self.cycles, self.fallback_cycles
        r.held_cycles = self.held_cycles
        r.w_hat_max_m_s2 = list(self._w_max)
        if r.flight_time_s > 0:
            r.output_rate_hz = r.cycles / r.flight_time_s
        if self.latencies_s:
            lat = np.asarray(self.latencies_s) * 1000
            r.latency_p50_ms = float(np.percentile(lat, 50))
            r.latency_p99_ms = float(np.percentile(lat, 99))
        if self._errors_m:
            err, t = np.asarray(self._errors_m), np.asarray(self._err_t_s)
            on_route = t >= 0
            r.rms_error_m = (
                float(np.sqrt(np.mean(err[on_route] ** 2))) if on_route.any() else math.nan
            )
            last = t >= t[-1] - 5.0 - 1e-6  # slack: t in floating point
            r.rms_error_last_5s_m = float(np.sqrt(np.mean(err[last] ** 2)))
        tl = tlog_stats
        if tl and (tl["write_errors"] or tl["dropped"]):
            r.log_problems.append(
                f"tlog: {tl['lost']} frames lost to write errors ({tl['last_error']}), "
                f"{tl['dropped']} dropped (writer behind)"
            )
        w = self.writer
        if w is not None:
            w.meta["report"] = {k: v for k, v in r.as_dict().items() if k not in ("link_counters",)}
            w.meta["link_counters"] = dict(r.link_counters)  # signing drops among them
            w.meta["decisions"] = self.decisions
            w.meta["decisions_dropped"] = self.decisions_dropped
            r.log_path = str(w.close())  # joins the writer, exports flight.npz
            if r.log_path == str(w.path):
                r.mcap_path = _write_mcap(w.path, r)
            if w.dropped_rows or w.lost_rows or w.write_errors:
                r.log_problems.append(
                    f"flight log: {w.lost_rows} rows lost to write errors ({w.last_error}), "
                    f"{w.dropped_rows} dropped (writer behind)"
                )
        elif self._dir is not None:  # a failed start: only its .tlog stays, as a record
            with contextlib.suppress(OSError):
                (self._dir / CHUNK_DIR_NAME).rmdir()


def _write_mcap(npz: Path, r: FlightReport) -> str:
    """``flight.mcap`` from the exported log (the loop is over); its path, or "" when it could
    not be written (said, and in ``r.log_problems`` when it failed: the .npz is the record)."""
    from vt_offboard.flightlog import read_flight_log  # noqa: PLC0415
    from vt_offboard.viewer import MissingExtra  # noqa: PLC0415
    from vt_offboard.viewer.mcap_file import MCAP_NAME, write_flight_mcap  # noqa: PLC0415

    try:
        return str(write_flight_mcap(read_flight_log(npz), npz.with_name(MCAP_NAME)))
    except MissingExtra as exc:
        log.warning("%s not written: %s", MCAP_NAME, exc)
    except Exception as exc:  # the flight is over and logged: a view that fails loses nothing
        log.error("%s not written: %r", MCAP_NAME, exc)
        r.log_problems.append(f"{MCAP_NAME}: not written ({exc!r})")
    return ""
