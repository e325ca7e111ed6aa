"""MAVLink telemetry logs (``.tlog``: 8-byte big-endian UNIX µs, then a MAVLink frame), as
QGroundControl, MAVProxy and our ``flight.tlog`` write them, read through pymavlink, in the
autopilot's clock (:mod:`vt_offboard.replay.clock`)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from vt_offboard.errors import UnknownLogFormat
from vt_offboard.frames import q_wxyz_from_euler_ned, rotation_ned_frd
from vt_offboard.replay.clock import AutopilotClock, boot_stamp
from vt_offboard.replay.readers.data import Array, FlightData, Topic
from vt_offboard.replay.readers.rows import (
    _ATT_Q,
    _ATT_RATES,
    _ATT_WIDTH,
    _CMD_RATES,
    _CMD_THRUST,
    _CMD_WIDTH,
    _EULER,
    _EULER_RATES,
    _EULER_WIDTH,
    _ODO_BODY,
    _ODO_Q,
    _ODO_WIDTH,
    _POS,
    _POS_WIDTH,
    _T,
    _VEL,
    Reading,
    _arr,
    _messages,
)


def read_tlog(path: Path, show: Reading | None = None) -> FlightData:
    """A MAVLink telemetry log (QGroundControl, MAVProxy, our ``flight.tlog``).

    Times are the autopilot's (:mod:`vt_offboard.replay.clock`): a message's own
    ``time_boot_ms``/``time_usec``, and for HEARTBEAT (the modes), which has none, its tlog
    wall time through the map built from the autopilot's stamped messages."""
    from pymavlink import mavutil  # noqa: PLC0415 (mavutil's import is slow and only needed here)

    d = FlightData("tlog", path)
    try:  # by class, not by mavutil's guess from the file name: the content decided the format
        mlog = mavutil.mavlogfile(str(path), robust_parsing=True)
    except Exception as exc:
        raise UnknownLogFormat(f"{path}: pymavlink cannot open it: {exc}") from exc
    att: list[list[float]] = []
    eul: list[list[float]] = []
    pos: list[list[float]] = []
    odo: list[list[float]] = []
    sp: list[list[float]] = []
    cmd: list[list[float]] = []
    clock = AutopilotClock()
    stamp_fields: dict[type, tuple[str, float, float] | None] = {}
    # rows whose time is known only once the whole file is read: (row, stamp id or -1, index,
    # wall time); row[_T] is set then
    pending: list[tuple[list[float], int, int, float]] = []
    mode_events: list[tuple[int, float, str]] = []  # (index, wall time, mode) of each HEARTBEAT
    target: int | None = None
    target_source: int | None = None
    bad = 0
    for index, m in enumerate(_messages(mlog, d, "stopped reading at a corrupt frame", show)):
        kind = m.get_type()
        if kind == "BAD_DATA":
            bad += 1
            continue
        src = m.get_srcSystem()
        wall_s = float(getattr(m, "_timestamp", 0.0))
        if (
            kind == "HEARTBEAT"
            and m.autopilot != mavutil.mavlink.MAV_AUTOPILOT_INVALID
            and m.type not in (6, 18)
        ):
            if target is None:
                target, target_source = src, src * 256 + m.get_srcComponent()
            if src == target:
                mode_events.append((index, wall_s, mavutil.mode_string_v10(m)))
            continue
        if target is not None and src != target and kind not in ("SET_ATTITUDE_TARGET",):
            continue
        t_boot_s, wrap_s = boot_stamp(m, stamp_fields)
        sid = -1
        if math.isfinite(t_boot_s):
            sid = clock.stamp(index, wall_s, t_boot_s, wrap_s, src * 256 + m.get_srcComponent())
        row: list[float] | None = None
        if kind == "ATTITUDE_QUATERNION":
            row = [math.nan, m.q1, m.q2, m.q3, m.q4, m.rollspeed, m.pitchspeed, m.yawspeed]
            att.append(row)
        elif kind == "ATTITUDE":
            row = [math.nan, m.roll, m.pitch, m.yaw, m.rollspeed, m.pitchspeed, m.yawspeed]
            eul.append(row)
        elif kind == "LOCAL_POSITION_NED":
            row = [math.nan, m.x, m.y, m.z, m.vx, m.vy, m.vz]
            pos.append(row)
        elif kind == "ODOMETRY" and m.frame_id == _LOCAL_NED:
            if m.child_frame_id in (_LOCAL_NED, *_BODY):
                body = float(m.child_frame_id != _LOCAL_NED)
                row = [math.nan, m.x, m.y, m.z, m.vx, m.vy, m.vz, *m.q, body]
                odo.append(row)
        elif kind == "POSITION_TARGET_LOCAL_NED":
            row = [math.nan, m.x, m.y, m.z, m.vx, m.vy, m.vz]
            sp.append(row)
        elif kind in ("SET_ATTITUDE_TARGET", "ATTITUDE_TARGET") and (m.type_mask & 128):
            row = [math.nan, m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate, m.thrust]
            cmd.append(row)
        if row is not None:
            pending.append((row, sid, index, wall_s))
    if bad:
        d.notes.append(f"{bad} corrupt frames skipped")
    clock.build(target_source)
    d.notes.extend(clock.notes)
    for (
        row,
        sid,
        index,
        wall_s,
    ) in pending:  # a row without its own stamp is placed like a HEARTBEAT
        row[_T] = clock.time_of(sid) if sid >= 0 else clock.place(index, wall_s)
    att, eul, pos, odo, sp, cmd = (
        [r for r in rows if math.isfinite(r[_T])] for rows in (att, eul, pos, odo, sp, cmd)
    )
    if att:
        a = _arr(att, _ATT_WIDTH)
        d.attitude = Topic(a[:, _T], {"q_wxyz": a[:, _ATT_Q]})
        d.rates = Topic(a[:, _T], {"rates_frd": a[:, _ATT_RATES]})
    elif eul:
        e = _arr(eul, _EULER_WIDTH)
        q = np.array([q_wxyz_from_euler_ned(*row) for row in e[:, _EULER]])
        d.attitude = Topic(e[:, _T], {"q_wxyz": q})
        d.notes.append("attitude from ATTITUDE (Euler angles): no ATTITUDE_QUATERNION in the log")
    if eul and d.rates is None:
        e = _arr(eul, _EULER_WIDTH)
        d.rates = Topic(e[:, _T], {"rates_frd": e[:, _EULER_RATES]})
    if len(odo) > len(pos):
        d.position = _odometry_topic(_arr(odo, _ODO_WIDTH))
        d.notes.append(
            "position from ODOMETRY: denser than LOCAL_POSITION_NED "
            f"({len(odo)} against {len(pos)} samples)"
        )
    elif pos:
        p = _arr(pos, _POS_WIDTH)
        d.position = Topic(p[:, _T], {"position_ned": p[:, _POS], "velocity_ned": p[:, _VEL]})
    if sp:
        s = _arr(sp, _POS_WIDTH)
        d.setpoint = Topic(s[:, _T], {"position_ned": s[:, _POS]})
    if cmd:
        c = _arr(cmd, _CMD_WIDTH)
        d.command = Topic(c[:, _T], {"rates_frd": c[:, _CMD_RATES], "thrust": c[:, _CMD_THRUST]})
    for index, wall_s, name in mode_events:
        t_s = clock.place(index, wall_s)
        if math.isfinite(t_s) and (not d.modes or d.modes[-1][1] != name):
            d.modes.append((t_s, name))
    if mode_events and not d.modes:
        d.notes.append("no autopilot time stamps: the HEARTBEATs' modes cannot be placed")
    return d


_LOCAL_NED, _BODY = 1, (8, 12)  # MAV_FRAME_LOCAL_NED; MAV_FRAME_BODY_NED, MAV_FRAME_BODY_FRD


def _odometry_topic(rows: Array) -> Topic:
    """ODOMETRY rows ``[t, x, y, z, vx, vy, vz, qw, qx, qy, qz, body]`` (pose in LOCAL_NED) as
    the position topic, the velocity in NED: a body-frame one (``body`` 1) rotated by the
    message's own quaternion, as :class:`~vt_offboard.mavlink.telemetry.Telemetry` takes it.

    The tlog's position is the denser of ODOMETRY and LOCAL_POSITION_NED: the bridge slows
    LOCAL_POSITION_NED once ODOMETRY flows (it flies on ODOMETRY then); a log with both at
    the same rate keeps LOCAL_POSITION_NED, as it was read before ODOMETRY was."""
    norm = np.linalg.norm(rows[:, _ODO_Q], axis=1)
    body = rows[:, _ODO_BODY] > 0.5
    rows = rows[~body | (np.abs(norm - 1.0) < 1e-2)]  # a body velocity needs a unit quaternion
    body, norm = rows[:, _ODO_BODY] > 0.5, np.linalg.norm(rows[:, _ODO_Q], axis=1)
    vel = rows[:, _VEL].copy()
    if body.any():
        q = rows[body, _ODO_Q] / norm[body, None]
        vel[body] = np.einsum("nij,nj->ni", rotation_ned_frd(q), vel[body])
    return Topic(rows[:, _T], {"position_ned": rows[:, _POS], "velocity_ned": vel})
