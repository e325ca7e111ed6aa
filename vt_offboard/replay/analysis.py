"""Replay: resample a recorded flight to one clock, rebuild the paper's state through
:mod:`vt_offboard.frames` (the bridge's boundary), evaluate the law vectorised, and compute the
metrics a control engineer checks."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from vt_offboard.control import LawInput, LawOutputBatch, VectorThrustController
from vt_offboard.errors import ConfigError, UnknownLogFormat
from vt_offboard.flight import Anchor, FlightConfig, FlightLaw
from vt_offboard.frames import body_rates_command_frd_batch, ned_to_enu, paper_attitude_batch
from vt_offboard.replay.readers import FlightData, Topic
from vt_offboard.trajectory import Trajectory

Array = NDArray[np.float64]
#: resampled samples at most: 5.5 h at the default 50 Hz; each takes about 1 kB of arrays, and
#: ``--rate-hz 1e5`` on a long log once took 2.9 GB
MAX_SAMPLES = 1_000_000


class NotReplayable(UnknownLogFormat):
    """The log was read but holds too little to replay (no attitude or position, no overlap,
    no law rows), or would need too many samples: exit 2 with the reason."""


@dataclass
class Replay:
    """The resampled flight, the paper-frame state, the reference and the law along it."""

    t_s: Array
    p: Array
    v: Array
    n: Array
    omega: Array
    g: Array
    g_dot: Array
    g_ddot: Array
    position_enu: Array
    reference_enu: Array
    law: LawOutputBatch
    R: Array | None
    command: dict[str, Array] = field(default_factory=dict)  # recorded, resampled
    law_command_frd: Array | None = None
    reference_source: str = ""
    notes: list[str] = field(default_factory=list)


def _interp(t: Array, topic: Topic, key: str) -> Array:
    x = topic.cols[key]
    order = np.argsort(topic.t_s, kind="stable")
    ts, xs = topic.t_s[order], x[order]
    keep = np.isfinite(ts)
    if xs.ndim == 1:
        return np.interp(t, ts[keep], xs[keep])
    return np.column_stack([np.interp(t, ts[keep], xs[keep, i]) for i in range(xs.shape[1])])


def _interp_quaternion(t: Array, topic: Topic) -> Array:
    """Normalised linear interpolation with sign continuity (q and −q are the same attitude)."""
    order = np.argsort(topic.t_s, kind="stable")
    ts, q = topic.t_s[order], topic.cols["q_wxyz"][order].copy()
    dots = np.einsum("ij,ij->i", q[1:], q[:-1])
    flips = np.cumsum(np.concatenate([[0], dots < 0])) % 2 == 1
    q[flips] *= -1
    out = np.column_stack([np.interp(t, ts, q[:, i]) for i in range(4)])
    unit: Array = out / np.linalg.norm(out, axis=1, keepdims=True)
    return unit


def own_replay(data: FlightData, ctrl: VectorThrustController) -> Replay:
    """Our own logs: the law's logged inputs, re-evaluated (reproduces the logged outputs)."""
    lg = data.own
    if lg is None:
        raise ValueError(f"{data.path}: a {data.fmt} log, not one of vt-offboard's own flight logs")
    c = lg.columns
    rows = np.isfinite(c["T"]) if "T" in c else np.zeros(len(lg), bool)
    if not rows.any():
        raise NotReplayable(f"{data.path}: no cycle of the law in this log: nothing to replay")
    # the logged law inputs: the columns named by LawInput's fields, in its order
    p, v, n, omega, g, g_dot, g_ddot = (lg.vec(name)[rows] for name in LawInput._fields)
    law = ctrl.evaluate_batch(p, v, n, omega, g, g_dot, g_ddot, invalid="mask")
    rep = Replay(
        c["t_traj_s"][rows],
        p,
        v,
        n,
        omega,
        g,
        g_dot,
        g_ddot,
        position_enu=lg.vec("pos")[rows],
        reference_enu=lg.vec("p_ref")[rows],
        law=law,
        R=None,
        reference_source="logged by the flight",
    )
    if "thrust_norm" in c and np.isfinite(c["thrust_norm"][rows]).any():
        rep.command = {"rates_frd": lg.vec("rate_cmd")[rows], "thrust": c["thrust_norm"][rows]}
    return rep


class FlownReference(NamedTuple):
    """The reference of a ``fly`` log at its cycle times, ENU (z-up), SI: ``p_d``, ``ṗ_d`` and
    the law's ``g, ġ, g̈``; ``source`` says how it was built."""

    position: Array
    velocity: Array
    g: Array
    g_dot: Array
    g_ddot: Array
    source: str


def flown_reference(
    meta: dict[str, Any], ctrl: VectorThrustController, trajectory: Trajectory, t_s: Array
) -> FlownReference:
    """The reference a ``fly`` log flew, rebuilt from its metadata at autopilot times ``t_s``.

    ``meta["anchor"]`` (origin, heading, trajectory start ``t0_s``) and ``meta["flight"]`` (the
    :class:`~vt_offboard.flight.FlightConfig`: the start segment's ``takeoff_s`` and ``ramp_s``,
    and ``drag_per_mass``), both written by the bridge, go through the flight's own
    :meth:`FlightLaw.reference <vt_offboard.flight.FlightLaw.reference>`. The law's ``g, ġ, g̈``
    are as in ``FlightLaw.step``: Section V's ``g e3 + p̈_d, p_d⁽³⁾, p_d⁽⁴⁾`` plus the drag
    feed-forward ``k_d (ṗ_d, p̈_d, p_d⁽³⁾)`` (a deviation from the paper, :mod:`vt_offboard.flight`).
    The disturbance observer's ``ŵ`` depends on the flight's history, not on the reference: it
    is not rebuilt (``source`` says so when it was on).
    """
    try:
        a = meta["anchor"]
        ox, oy, oz = (float(x) for x in a["origin_enu"])
        anchor = Anchor((ox, oy, oz), float(a["yaw_enu"]), float(a["t0_s"]))
        names = set(FlightConfig.__dataclass_fields__)
        fc: dict[str, Any] = {
            k: tuple(v) if isinstance(v, list) else v for k, v in meta["flight"].items()
        }
        cfg = FlightConfig(**{k: v for k, v in fc.items() if k in names})
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(f"the log's anchor or flight settings are unusable: {exc!r}") from exc
    law = FlightLaw(ctrl, trajectory, cfg)
    law.anchor = anchor
    refs = [law.reference(float(t)) for t in t_s]
    pos, vel, acc, jerk, snap = (
        np.array([r[k] for r in refs], dtype=float).reshape(-1, 3) for k in range(5)
    )
    g = acc + np.array([0.0, 0.0, ctrl.g])  # Section V: g = g e3 + p̈_d, ġ = p_d⁽³⁾, g̈ = p_d⁽⁴⁾
    g_dot, g_ddot = jerk, snap
    kd = cfg.drag_per_mass
    if kd > 0:  # deviation from the paper: the drag feed-forward, as FlightLaw.step adds it
        g, g_dot, g_ddot = g + kd * vel, g_dot + kd * acc, g_ddot + kd * jerk
    source = (
        f"the given trajectory, anchored and started as flown (the log's anchor; transfer "
        f"{cfg.takeoff_s:g} s, ramp {cfg.ramp_s:g} s"
        + (f", drag feed-forward k_d = {kd:g}/s" if kd > 0 else "")
        + ")"
    )
    if cfg.drag_max > 0:
        source += (
            f"; the drag was estimated in flight (within [0, {cfg.drag_max:g}]/s, the log's k_d "
            "column): g has its starting value"
        )
    if cfg.disturbance_bw > 0:
        source += (
            "; the disturbance observer was on in flight: its ŵ is not rebuilt (g excludes it) "
            "and v is the autopilot's velocity, not the observer's"
        )
    return FlownReference(pos, vel, g, g_dot, g_ddot, source)


def flown_replay(data: FlightData, ctrl: VectorThrustController, trajectory: Trajectory) -> Replay:
    """A ``fly`` log against a given trajectory, at the log's own cycles (no resampling).

    The reference is the one flown (:func:`flown_reference`), so with the flight's own
    trajectory it is the logged ``p_ref``. The state: the position the law used (the logged
    ``pos``, the estimate brought to the cycle's time; the estimate itself on rows without a law
    cycle), the estimate's velocity, and ``n, ω`` from the logged attitude through
    :mod:`vt_offboard.frames`. Times on the route's clock (``t_traj_s``, 0 where it begins).
    """
    lg = data.own
    if lg is None:
        raise ValueError(f"{data.path}: a {data.fmt} log, not one of vt-offboard's own flight logs")
    c = lg.columns
    t_all = c["t_s"]
    q_all = np.column_stack([c["qw"], c["qx"], c["qy"], c["qz"]])
    ned = np.column_stack([c["x_ned"], c["y_ned"], c["z_ned"]])
    vned = np.column_stack([c["vx_ned"], c["vy_ned"], c["vz_ned"]])
    rates_all = np.column_stack([c["rollspeed"], c["pitchspeed"], c["yawspeed"]])
    rows = np.isfinite(t_all) & np.all(np.isfinite(np.hstack([q_all, ned, vned, rates_all])), 1)
    if not rows.any():
        raise NotReplayable(f"{data.path}: no row with a whole estimate: nothing to replay")
    t = t_all[rows]
    ref = flown_reference(lg.meta, ctrl, trajectory, t)
    pos = ned_to_enu(ned[rows])
    if "pos_x" in c:
        logged = lg.vec("pos")[rows]
        have = np.all(np.isfinite(logged), axis=1)
        pos[have] = logged[have]
    vel = ned_to_enu(vned[rows])
    n, omega, R = paper_attitude_batch(q_all[rows], rates_all[rows])
    p, v = pos - ref.position, vel - ref.velocity
    law = ctrl.evaluate_batch(p, v, n, omega, ref.g, ref.g_dot, ref.g_ddot, invalid="mask")
    notes = []
    if not law.valid.all():
        notes.append(
            f"{int((~law.valid).sum())} samples outside the law's admissible set or invalid"
        )
    t0 = float(lg.meta["anchor"]["t0_s"]) + float(lg.meta["flight"].get("takeoff_s", 0.0))
    data.modes = [(tm - t0, name) for tm, name in data.modes]
    rep = Replay(
        t - t0,
        p,
        v,
        n,
        omega,
        ref.g,
        ref.g_dot,
        ref.g_ddot,
        pos,
        ref.position,
        law,
        R,
        reference_source=ref.source,
        notes=notes,
    )
    if "thrust_norm" in c and np.isfinite(c["thrust_norm"][rows]).any():
        rep.command = {"rates_frd": lg.vec("rate_cmd")[rows], "thrust": c["thrust_norm"][rows]}
        rep.law_command_frd = body_rates_command_frd_batch(R, law.omega_cl)
    return rep


def foreign_replay(
    data: FlightData,
    ctrl: VectorThrustController,
    rate_hz: float,
    trajectory: Trajectory | None = None,
) -> Replay:
    """A foreign log: resample, build the paper state, a reference, and evaluate the law.

    A ``fly`` log of ours (its metadata holds the anchor) with a ``trajectory`` goes to
    :func:`flown_replay` instead: the reference rebuilt as flown, at the log's own cycles.
    """
    if trajectory is not None and data.own is not None and "anchor" in data.own.meta:
        return flown_replay(data, ctrl, trajectory)
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"rate_hz must be finite and > 0, got {rate_hz}")
    att, pos_topic = data.attitude, data.position
    if att is None or pos_topic is None or not len(att) or not len(pos_topic):
        missing = [k for k, v in (("attitude", att), ("position", pos_topic)) if not v]
        raise NotReplayable(
            f"{data.path}: no {' and no '.join(missing)} samples in this {data.fmt} log: "
            "nothing to replay"
        )
    t0 = max(np.nanmin(att.t_s), np.nanmin(pos_topic.t_s))
    t1 = min(np.nanmax(att.t_s), np.nanmax(pos_topic.t_s))
    if not t1 > t0:
        raise NotReplayable(f"{data.path}: attitude and position samples do not overlap in time")
    if (t1 - t0) * rate_hz > MAX_SAMPLES:
        raise NotReplayable(
            f"{data.path}: {t1 - t0:.0f} s at --rate-hz {rate_hz:g} would be "
            f"{(t1 - t0) * rate_hz:.3g} samples (at most {MAX_SAMPLES:.0e}): lower --rate-hz"
        )
    t = np.arange(t0, t1, 1.0 / rate_hz)
    notes: list[str] = []
    q = _interp_quaternion(t, att)
    if data.rates is not None:
        rates = _interp(t, data.rates, "rates_frd")
    else:
        rates = np.zeros((len(t), 3))
        notes.append("body rates unknown: the law is evaluated with ω = 0 (τ^cl and V_x affected)")
    pos_ned = _interp(t, pos_topic, "position_ned")
    vel_ned = _interp(t, pos_topic, "velocity_ned")
    n, omega, R = paper_attitude_batch(q, rates)
    pos = ned_to_enu(pos_ned)
    vel = ned_to_enu(vel_ned)
    zeros = np.zeros_like(pos)
    if trajectory is not None:
        yaw0 = math.atan2(R[0, 1, 0], R[0, 0, 0])
        c, s = math.cos(yaw0), math.sin(yaw0)
        Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        ref = trajectory.sample(t - t[0])
        ref_pos = ref.position @ Rz.T + pos[0]
        ref_vel, ref_acc, ref_jerk, ref_snap = (x @ Rz.T for x in ref[1:])
        source = "the given trajectory, anchored at the first sample (position, heading)"
    elif data.setpoint is not None and len(data.setpoint) > 1:
        ref_pos = ned_to_enu(_sample_and_hold(t, data.setpoint, "position_ned"))
        ref_vel = ref_acc = ref_jerk = ref_snap = zeros
        source = "the log's local-position setpoints (held between samples; derivatives zero)"
    else:
        ref_pos = np.repeat(pos[:1], len(t), axis=0)
        ref_vel = ref_acc = ref_jerk = ref_snap = zeros
        source = "the hold point: the first position (no setpoints in the log)"
    bad = ~np.all(np.isfinite(ref_pos), axis=1)
    if bad.any():
        ref_pos[bad] = pos[bad]  # NaN setpoints (a mode without position control): no error there
        notes.append(
            f"{int(bad.sum())} samples without a position setpoint: error taken as zero there"
        )
    g = ref_acc + np.array([0.0, 0.0, ctrl.g])
    p, v = pos - ref_pos, vel - ref_vel
    law = ctrl.evaluate_batch(p, v, n, omega, g, ref_jerk, ref_snap, invalid="mask")
    if not law.valid.all():
        notes.append(
            f"{int((~law.valid).sum())} samples outside the law's admissible set or invalid"
        )
    # report times from the start of the overlap (logs stamp in boot or UNIX time)
    data.modes = [(tm - t0, name) for tm, name in data.modes]
    rep = Replay(
        t - t0,
        p,
        v,
        n,
        omega,
        g,
        ref_jerk,
        ref_snap,
        pos,
        ref_pos,
        law,
        R,
        reference_source=source,
        notes=notes,
    )
    if data.command is not None and len(data.command) > 1:
        rep.command = {
            "rates_frd": _interp(t, data.command, "rates_frd"),
            "thrust": _interp(t, data.command, "thrust"),
        }
        rep.law_command_frd = body_rates_command_frd_batch(R, law.omega_cl)
    return rep


def _sample_and_hold(t: Array, topic: Topic, key: str) -> Array:
    order = np.argsort(topic.t_s, kind="stable")
    ts, x = topic.t_s[order], topic.cols[key][order]
    idx = np.clip(np.searchsorted(ts, t, side="right") - 1, 0, len(ts) - 1)
    return x[idx]


# -- metrics ---------------------------------------------------------------------------------------
def _rate_stats(topic: Topic | None) -> dict[str, Any] | None:
    if topic is None or len(topic) < 2:
        return None
    dt = np.diff(np.sort(topic.t_s))
    dt = dt[dt > 0]
    if not len(dt):
        return None
    med = float(np.median(dt))
    gaps = dt > 3 * med
    return {
        "samples": len(topic),
        "rate_hz": 1.0 / med,
        "max_gap_s": float(dt.max()),
        "gaps_over_3x": int(gaps.sum()),
    }


def metrics(data: FlightData, rep: Replay, ctrl: VectorThrustController) -> dict[str, Any]:
    """The numbers of the report (JSON-friendly)."""
    ok = rep.law.valid
    err = rep.p
    m: dict[str, Any] = {
        "format": data.fmt,
        "file": str(data.path),
        "samples": len(rep.t_s),
        "reference": rep.reference_source,
    }
    if ok.any():
        e = err[ok]
        m["tracking_rms_m"] = dict(zip("xyz", np.sqrt(np.mean(e**2, axis=0)).tolist(), strict=True))
        m["tracking_max_m"] = dict(zip("xyz", np.abs(e).max(axis=0).tolist(), strict=True))
        m["tracking_rms_norm_m"] = float(np.sqrt(np.mean(np.sum(e**2, axis=1))))
    tilt = np.degrees(np.arccos(np.clip(rep.n[:, 2], -1, 1)))
    m["max_tilt_deg"] = float(tilt.max()) if len(tilt) else math.nan
    m["alpha_star_deg"] = math.degrees(ctrl.alpha_star)
    m["tilt_beyond_alpha_star_fraction"] = (
        float(np.mean(tilt > m["alpha_star_deg"])) if len(tilt) else 0.0
    )
    T = rep.law.thrust[ok]
    m["thrust_cl_range_m_s2"] = [float(T.min()), float(T.max())] if len(T) else None
    V = rep.law.V
    dV = np.diff(V)
    tol = 1e-9 * max(1.0, float(np.nanmax(np.abs(V)))) if ok.any() else 0.0
    viol = np.flatnonzero((dV > tol) & ok[1:] & ok[:-1])
    m["V_increases"] = {
        "count": len(viol),
        "fraction": float(len(viol) / max(1, len(dV))),
        "first_times_s": rep.t_s[viol[:10] + 1].tolist(),
    }
    xi = rep.law.xi[ok]
    m["xi_max"] = float(xi.max()) if len(xi) else math.nan
    m["eps"] = ctrl.v_theta.eps
    m["telemetry"] = {k: _rate_stats(getattr(data, k)) for k in ("attitude", "rates", "position")}
    m["setpoint_rate"] = _rate_stats(data.command)
    if data.own is not None:
        c = data.own.columns
        if "latency_s" in c and np.isfinite(c["latency_s"]).any():
            lat = c["latency_s"][np.isfinite(c["latency_s"])] * 1000
            m["latency_ms"] = {
                "p50": float(np.percentile(lat, 50)),
                "p99": float(np.percentile(lat, 99)),
            }
        if "hover_thrust" in c and np.isfinite(c["hover_thrust"]).any():
            h = c["hover_thrust"][np.isfinite(c["hover_thrust"])]
            m["hover_thrust"] = {"first": float(h[0]), "last": float(h[-1])}
    elif rep.command and np.isfinite(rep.command["thrust"]).any():
        level = (rep.n[:, 2] > math.cos(math.radians(5))) & (np.linalg.norm(rep.v, axis=1) < 0.3)
        thr = rep.command["thrust"]
        thr = thr[level & np.isfinite(thr) & (thr > 0.1)]  # > 0.1: not idling on the ground
        if len(thr):
            m["hover_thrust"] = {"median_level_slow_airborne": float(np.median(thr))}
    if rep.law_command_frd is not None:
        rec = rep.command["rates_frd"]
        d = (rep.law_command_frd - rec)[:, :2][ok]
        m["command_vs_law_rms_rad_s"] = {
            "roll": float(np.sqrt(np.mean(d[:, 0] ** 2))),
            "pitch": float(np.sqrt(np.mean(d[:, 1] ** 2))),
        }
    if data.own is not None and data.own.meta.get("source") == "shadow":
        from vt_offboard.replay.shadow import compare  # noqa: PLC0415 (shadow logs only)

        m["shadow"] = compare(data.own.columns, data.own.meta.get("shadow", {}))
    m["phases"] = _phase_metrics(data, rep)
    m["notes"] = data.notes + rep.notes
    return m


def _phase_metrics(data: FlightData, rep: Replay) -> list[dict[str, Any]]:
    out: list[dict[str, Any]] = []
    modes = data.modes
    if data.own is not None:
        return out
    for i, (t0, name) in enumerate(modes):
        t1 = modes[i + 1][0] if i + 1 < len(modes) else math.inf
        sel = (rep.t_s >= t0) & (rep.t_s < t1) & rep.law.valid
        if sel.sum() < 2:
            continue
        e = rep.p[sel]
        out.append(
            {
                "mode": name,
                "t0_s": float(t0),
                "t1_s": float(min(t1, rep.t_s[-1])),
                "rms_m": dict(zip("xyz", np.sqrt(np.mean(e**2, axis=0)).tolist(), strict=True)),
                "max_m": dict(zip("xyz", np.abs(e).max(axis=0).tolist(), strict=True)),
            }
        )
    return out
