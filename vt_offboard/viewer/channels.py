"""The Foxglove channels of a flight, defined once: the MCAP file and the live view both publish
them, and the MCAP reader reads the flight log's columns back from them.

Frames. Foxglove's 3-D world is z-up, so the scene's fixed frame ``world`` is **ENU** (x east,
y north, z up) at the autopilot's local origin, the paper's frame, in which the law's columns
(``p_ref``, ``pos``, ``n`` …) already are. The vehicle's frame ``base_link`` is **FLU** (x
forward, y left, z up: the thrust axis). The telemetry (NED/FRD, as received) is converted for
``/tf`` and the path by :mod:`vt_offboard.frames`, the frame boundary
(:func:`~vt_offboard.frames.ned_to_enu_floats`, :func:`~vt_offboard.frames.q_enu_flu_xyzw`):

    p_enu = (y, x, −z)_ned
    q_enu_flu = q_C ⊗ q_ned_frd ⊗ q_B = (w + z, x + y, x − y, w − z) / √2   (w, x, y, z order)

the quaternion form of ``R_enu_flu = C R_ned_frd B``.

Channels (times: the autopilot's, ``t_s``, as the message's log time and timestamp, held
where that clock steps back so that they never decrease):

- ``/tf`` (``foxglove.FrameTransform``): ``world`` → ``base_link``, one per row;
- ``/scene`` (``foxglove.SceneUpdate``), every :data:`SCENE_PERIOD_S`: the new piece of the
  flown path and of the reference path (entities ``path/K``, ``reference/K``, kept forever, so
  the paths grow without resending them), and every :data:`STATIC_PERIOD_S` the vehicle (in
  ``base_link``) and the geofence box from the log's limits (resent so a viewer that joins late
  sees them);
- JSON channels, one message per row, the fields of :data:`JSON_TOPICS`: every column of the
  flight log once (so a flight log can be read back from them exactly: JSON carries a float as
  its shortest repr, which reads back bit for bit), plus derived fields (the error's norm, ξ's
  bound ε and W's bound 0, the action's name, the supervisor's reason, the mode's name). NaN is
  ``null``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from vt_offboard.flightlog import COLUMNS
from vt_offboard.frames import ned_to_enu_floats, q_enu_flu_xyzw
from vt_offboard.viewer import require

WORLD_FRAME = "world"  # ENU at the autopilot's local origin
BODY_FRAME = "base_link"  # FLU
TF_TOPIC = "/tf"
SCENE_TOPIC = "/scene"
#: the flown and reference paths are extended this often (s of the autopilot's time)
SCENE_PERIOD_S = 0.2
#: the vehicle and the geofence are resent this often (s): a late viewer gets them
STATIC_PERIOD_S = 1.0
#: the name of the MCAP metadata record holding the flight log's metadata (JSON)
META_RECORD = "vt-offboard"
_S = math.sqrt(0.5)


@dataclass(frozen=True, slots=True)
class Field:
    """A JSON field: its key (unit in the name) and the flight-log columns it carries (one: a
    number; three or four: a list)."""

    key: str
    columns: tuple[str, ...]


@dataclass(frozen=True, slots=True)
class JsonTopic:
    """A JSON channel: topic, schema name, what it holds (frame), its column fields and its
    derived fields (key, JSON type, description; not read back)."""

    topic: str
    schema_name: str
    description: str
    fields: tuple[Field, ...]
    derived: tuple[tuple[str, str, str], ...] = ()


def _v(name: str) -> tuple[str, str, str]:
    return (f"{name}_x", f"{name}_y", f"{name}_z")


JSON_TOPICS: tuple[JsonTopic, ...] = (
    JsonTopic(
        "/vehicle/telemetry",
        "vt_offboard.Telemetry",
        "the estimate the cycle decided on, as received: NED world, FRD body (MAVLink)",
        (
            Field("t_s", ("t_s",)),
            Field("position_ned_m", ("x_ned", "y_ned", "z_ned")),
            Field("velocity_ned_m_s", ("vx_ned", "vy_ned", "vz_ned")),
            Field("q_wxyz_frd_to_ned", ("qw", "qx", "qy", "qz")),
            Field("rates_frd_rad_s", ("rollspeed", "pitchspeed", "yawspeed")),
            Field("armed", ("armed",)),
            Field("custom_mode", ("custom_mode",)),
        ),
    ),
    JsonTopic(
        "/law/reference",
        "vt_offboard.Reference",
        "the reference and the vehicle's position the law used, paper frame (ENU)",
        (
            Field("t_traj_s", ("t_traj_s",)),
            Field("p_ref_enu_m", _v("p_ref")),
            Field("position_enu_m", _v("pos")),
            Field("g_m_s2", _v("g")),
            Field("g_dot_m_s3", _v("g_dot")),
            Field("g_ddot_m_s4", _v("g_ddot")),
        ),
    ),
    JsonTopic(
        "/law/error",
        "vt_offboard.TrackingError",
        "the law's position and velocity errors p, v (position − reference), paper frame (ENU)",
        (Field("p_m", _v("p")), Field("v_m_s", _v("v"))),
        (("norm_m", "number", "|p|, the tracking error (m)"),),
    ),
    JsonTopic(
        "/law/attitude",
        "vt_offboard.ThrustAxis",
        "the thrust axis n and the paper's angular velocity ω, paper frame (ENU)",
        (Field("n", _v("n")), Field("omega_rad_s", _v("omega"))),
    ),
    JsonTopic(
        "/law/command",
        "vt_offboard.Command",
        "the law's outputs T^cl, ω^cl, τ^cl (ENU) and what was sent: thrust (0..1), body rates "
        "(FRD)",
        (
            Field("T_m_s2", ("T",)),
            Field("omega_cl_rad_s", _v("omega_cl")),
            Field("tau_rad_s2", _v("tau")),
            Field("thrust_norm", ("thrust_norm",)),
            Field("rate_cmd_frd_rad_s", _v("rate_cmd")),
            Field("yaw_rate_up_rad_s", ("yaw_rate_up",)),
            Field("hover_thrust", ("hover_thrust",)),
            Field("k_d_per_s", ("k_d",)),
            Field("w_hat_m_s2", _v("w_hat")),
        ),
    ),
    JsonTopic(
        "/law/lyapunov",
        "vt_offboard.Lyapunov",
        "V_x, W_x (32) and ξ (22) with their bounds: W ≥ 0 (V non-increasing), ξ < ε",
        (Field("V", ("V",)), Field("W", ("W",)), Field("xi", ("xi",))),
        (
            ("xi_eps", "number", "ε: ξ must stay below it (null: ε = ∞, or not logged)"),
            ("W_bound", "number", "0: W_x ≥ 0 is dV_x/dt ≤ 0"),
        ),
    ),
    JsonTopic(
        "/supervisor",
        "vt_offboard.Supervisor",
        "the cycle's action and its reason, and the autopilot's mode",
        (Field("action_code", ("action",)),),
        (
            ("action", "string", "fly, fallback, land or handover"),
            ("reason", "string", "why (empty when flying the law)"),
            ("mode", "string", "the autopilot's mode from its last HEARTBEAT"),
        ),
    ),
    JsonTopic(
        "/timing",
        "vt_offboard.Timing",
        "the local monotonic clock: the setpoint's send time and the loop latency (s)",
        (Field("wall_s", ("wall_s",)), Field("latency_s", ("latency_s",))),
    ),
)

_COL = {c: i for i, c in enumerate(COLUMNS)}
_ACTION_NAMES = {0: "fly", 1: "fallback", 2: "land", 3: "handover"}  # recorder.ACTION_CODES


def json_schema(spec: JsonTopic) -> dict[str, Any]:
    """The JSON Schema of a topic's messages (numbers may be null: NaN, not evaluated).

    Each field names one type, not ``["number", "null"]``: Lichtblick's JSON Schema reader (the
    one of Foxglove Studio, which it forked) takes a single type name per field and refuses the
    whole channel on a union ("Unsupported type"): no panel showed it. Null is still sent (a gap).
    """
    props: dict[str, Any] = {}
    for f in spec.fields:
        num = {"type": "number", "description": "null: NaN or not evaluated"}
        props[f.key] = (
            num
            if len(f.columns) == 1
            else {"type": "array", "items": num, "minItems": len(f.columns)}
        )
    for key, kind, text in spec.derived:
        props[key] = {"type": kind, "description": text}
    return {"title": spec.schema_name, "description": spec.description, "type": "object",
            "properties": props}  # fmt: skip


def enu_from_ned(x: float, y: float, z: float) -> tuple[float, float, float]:
    """A world vector NED → ENU (m), by :func:`~vt_offboard.frames.ned_to_enu_floats`."""
    return ned_to_enu_floats((x, y, z))


def _num(v: float) -> float | None:
    return v if math.isfinite(v) else None  # NaN, ±inf → null (JSON has neither)


def xi_eps_of(meta: Mapping[str, Any]) -> float:
    """ε of the flown law, as ``fly`` records it (``meta["xi_eps"]``); NaN in a log without it
    (``shadow``'s, ``simulate``'s, one older than the Foxglove views)."""
    v = meta.get("xi_eps")
    return float(v) if isinstance(v, int | float) else math.nan


def mode_of(kind: str, custom_mode: float) -> str:
    """The autopilot's mode name for a logged ``custom_mode`` ("" when unknown)."""
    if not math.isfinite(custom_mode) or kind not in ("px4", "ardupilot"):
        return ""
    from vt_offboard.mavlink.offboard import mode_name  # noqa: PLC0415

    return mode_name(kind, int(custom_mode))


class FlightChannels:
    """The channels on a Foxglove context, and :meth:`publish` of one flight-log row to all of
    them. Not thread-safe: one thread publishes (the MCAP export's, or the live publisher's).

    ``only_subscribed``: skip encoding a channel nobody listens to (the live view)."""

    def __init__(
        self, context: Any, meta: Mapping[str, Any], *, only_subscribed: bool = False
    ) -> None:
        fg = require("foxglove", "the Foxglove view")
        ch = require("foxglove.channels", "the Foxglove view")
        self._m = require("foxglove.messages", "the Foxglove view")
        self._only_subscribed = only_subscribed
        self._json: list[tuple[JsonTopic, list[tuple[str, tuple[int, ...]]], Any]] = []
        for spec in JSON_TOPICS:
            schema = fg.Schema(
                name=spec.schema_name,
                encoding="jsonschema",
                data=json.dumps(json_schema(spec)).encode(),
            )
            channel = fg.Channel(
                spec.topic, schema=schema, message_encoding="json", context=context
            )
            idx = [(f.key, tuple(_COL[c] for c in f.columns)) for f in spec.fields]
            self._json.append((spec, idx, channel))
        self._tf = ch.FrameTransformChannel(TF_TOPIC, context=context)
        self._scene = ch.SceneUpdateChannel(SCENE_TOPIC, context=context)
        self.rows = 0
        self._path: list[tuple[float, float, float]] = []
        self._ref: list[tuple[float, float, float]] = []
        self._segment = 0
        self._next_scene_s = -math.inf
        self._next_static_s = -math.inf
        self._last_ns = 0  # the latest log time given: the next is never earlier
        self._last_t_s: float | None = None
        self.fence_center_enu: tuple[float, float, float] | None = None
        self.set_meta(meta)

    def set_meta(self, meta: Mapping[str, Any]) -> None:
        """The flight's metadata: the autopilot (mode names), the limits (the geofence), ε."""
        self._kind = str(meta.get("autopilot", ""))
        lim = meta.get("limits")
        self._limits = dict(lim) if isinstance(lim, dict) else {}
        self._xi_eps = xi_eps_of(meta)
        c = meta.get("fence_center_enu")
        if isinstance(c, list | tuple) and len(c) == 3:
            self.fence_center_enu = (float(c[0]), float(c[1]), float(c[2]))

    @property
    def log_time_ns(self) -> int:
        """The latest log time given to a message (ns, the autopilot's clock, never decreasing)."""
        return self._last_ns

    # -- one row ---------------------------------------------------------------------------------
    def publish(self, row: Sequence[float], reason: str = "") -> None:
        """One flight-log row (values in :data:`~vt_offboard.flightlog.COLUMNS`' order) and the
        supervisor's reason for it, on every channel."""
        self.rows += 1
        t_s = row[_COL["t_s"]]
        if not math.isfinite(t_s):
            return
        self._last_t_s = t_s
        ns, stamp = self._stamp(t_s)
        only = self._only_subscribed
        for spec, idx, channel in self._json:
            if only and not channel.has_sinks():
                continue
            msg: dict[str, Any] = {}
            for key, cols in idx:
                if len(cols) == 1:
                    msg[key] = _num(row[cols[0]])
                else:
                    msg[key] = [_num(row[i]) for i in cols]
            self._derive(spec.topic, msg, row, reason)
            channel.log(json.dumps(msg, allow_nan=False).encode(), log_time=ns)
        p = (row[_COL["x_ned"]], row[_COL["y_ned"]], row[_COL["z_ned"]])
        q = (row[_COL["qw"]], row[_COL["qx"]], row[_COL["qy"]], row[_COL["qz"]])
        have_pose = all(math.isfinite(v) for v in (*p, *q))
        m = self._m
        if have_pose:
            pos_enu = enu_from_ned(*p)
            if not only or self._tf.has_sinks():
                qx, qy, qz, qw = q_enu_flu_xyzw(*q)
                self._tf.log(
                    m.FrameTransform(
                        timestamp=stamp,
                        parent_frame_id=WORLD_FRAME,
                        child_frame_id=BODY_FRAME,
                        translation=m.Vector3(x=pos_enu[0], y=pos_enu[1], z=pos_enu[2]),
                        rotation=m.Quaternion(x=qx, y=qy, z=qz, w=qw),
                    ),
                    log_time=ns,
                )
            self._path.append(pos_enu)
            if self.fence_center_enu is None:
                self.fence_center_enu = pos_enu  # an old log: the first position is the start
        ref = (row[_COL["p_ref_x"]], row[_COL["p_ref_y"]], row[_COL["p_ref_z"]])
        if all(math.isfinite(v) for v in ref):
            self._ref.append(ref)
        if t_s >= self._next_scene_s:
            self._next_scene_s = t_s + SCENE_PERIOD_S
            self._publish_scene(t_s, ns, stamp)

    def flush(self) -> None:
        """The paths' last pieces (the end of a log: no next row brings them)."""
        if self._last_t_s is not None:
            self._next_static_s = math.inf  # the static entities went out with the last piece
            self._publish_scene(self._last_t_s, *self._stamp(self._last_t_s))

    def _stamp(self, t_s: float) -> tuple[int, Any]:
        # Never back in time: the autopilot's clock of a free-running flight steps back a few ms
        # now and then (rows stamped from different messages), and a live viewer takes a message
        # older than the last as a seek back: Lichtblick's 3-D panel then dropped the path drawn
        # so far and its state transitions restarted. The messages' own t_s keep the raw value.
        ns = self._last_ns = max(0, round(t_s * 1e9), self._last_ns)
        return ns, self._m.Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)

    def _derive(self, topic: str, msg: dict[str, Any], row: Sequence[float], reason: str) -> None:
        if topic == "/law/error":
            p = msg["p_m"]
            msg["norm_m"] = math.sqrt(sum(x * x for x in p)) if None not in p else None
        elif topic == "/law/lyapunov":
            msg["xi_eps"], msg["W_bound"] = _num(self._xi_eps), 0.0  # ε = ∞: null (no bound)
        elif topic == "/supervisor":
            a = row[_COL["action"]]
            msg["action"] = _ACTION_NAMES.get(int(a), str(a)) if math.isfinite(a) else None
            msg["reason"] = reason
            msg["mode"] = mode_of(self._kind, row[_COL["custom_mode"]])

    # -- the 3-D scene ---------------------------------------------------------------------------
    def _publish_scene(self, t_s: float, ns: int, stamp: Any) -> None:
        if self._only_subscribed and not self._scene.has_sinks():
            self._path, self._ref = self._path[-1:], self._ref[-1:]
            return
        m = self._m
        entities = []
        for name, pts, rgba in (
            ("path", self._path, (0.1, 0.6, 1.0, 1.0)),
            ("reference", self._ref, (1.0, 0.55, 0.0, 1.0)),
        ):
            if len(pts) >= 2:
                entities.append(self._line(f"{name}/{self._segment:06d}", pts, rgba, stamp))
                pts[:] = pts[-1:]  # the next piece starts where this one ends
        self._segment += 1
        if t_s >= self._next_static_s:
            self._next_static_s = t_s + STATIC_PERIOD_S
            entities.append(self._vehicle(stamp))
            fence = self._fence(stamp)
            if fence is not None:
                entities.append(fence)
        if entities:
            self._scene.log(m.SceneUpdate(entities=entities), log_time=ns)

    def _line(
        self,
        entity_id: str,
        pts: list[tuple[float, float, float]],
        rgba: tuple[float, float, float, float],
        stamp: Any,
        line_type: Any = None,
    ) -> Any:
        m = self._m
        return m.SceneEntity(
            timestamp=stamp,
            frame_id=WORLD_FRAME,
            id=entity_id,
            lines=[
                m.LinePrimitive(
                    type=line_type or m.LinePrimitiveLineType.LineStrip,
                    thickness=0.03,
                    points=[m.Point3(x=x, y=y, z=z) for x, y, z in pts],
                    color=m.Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3]),
                )
            ],
        )

    def _vehicle(self, stamp: Any) -> Any:
        """A flat body and two arrows, in ``base_link``: forward (x, red), thrust axis (z)."""
        m = self._m
        up = m.Quaternion(x=0.0, y=-_S, z=0.0, w=_S)  # an arrow points along its x: turn x to z
        return m.SceneEntity(
            timestamp=stamp,
            frame_id=BODY_FRAME,
            id="vehicle",
            frame_locked=True,
            cubes=[
                m.CubePrimitive(
                    size=m.Vector3(x=0.35, y=0.35, z=0.06),
                    color=m.Color(r=0.3, g=0.3, b=0.35, a=1.0),
                )
            ],
            arrows=[
                m.ArrowPrimitive(
                    shaft_length=0.35, shaft_diameter=0.03, head_length=0.1, head_diameter=0.07,
                    color=m.Color(r=0.9, g=0.1, b=0.1, a=1.0),
                ),
                m.ArrowPrimitive(
                    pose=m.Pose(position=m.Vector3(), orientation=up),
                    shaft_length=0.45, shaft_diameter=0.03, head_length=0.1, head_diameter=0.07,
                    color=m.Color(r=0.1, g=0.8, b=0.2, a=1.0),
                ),
            ],
        )  # fmt: skip

    def _fence(self, stamp: Any) -> Any | None:
        """The geofence box (ENU): ± fence_xy_m around the start, fence_down_m below,
        fence_up_m above; None without the limits or a start."""
        c, lim = self.fence_center_enu, self._limits
        try:
            xy, up, down = (float(lim[k]) for k in ("fence_xy_m", "fence_up_m", "fence_down_m"))
        except (KeyError, TypeError, ValueError):
            return None
        if c is None:
            return None
        xs, ys, zs = (c[0] - xy, c[0] + xy), (c[1] - xy, c[1] + xy), (c[2] - down, c[2] + up)
        corners = [(x, y, z) for x in xs for y in ys for z in zs]
        edges = [
            (a, b)
            for a in range(8)
            for b in range(a + 1, 8)
            if sum(u != v for u, v in zip(corners[a], corners[b], strict=True)) == 1
        ]
        pts = [corners[i] for e in edges for i in e]
        return self._line(
            "geofence", pts, (1.0, 0.2, 0.2, 0.8), stamp, self._m.LinePrimitiveLineType.LineList
        )
