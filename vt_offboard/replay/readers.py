"""Readers of recorded flights into one columnar form (:class:`FlightData`), NED/FRD, seconds.

Formats, detected from the content (not the suffix): our flight log (``.npz`` with ``__meta__``),
MAVLink telemetry logs (``.tlog``: 8-byte big-endian UNIX µs, then a MAVLink frame), PX4 ULog
(magic ``ULog``) through pyulog, ArduPilot dataflash (``.bin``: ``0xA3 0x95`` headers) through
pymavlink's DFReader, and our own ``flight.mcap`` (magic ``\x89MCAP0\r\n``: the flight log's
columns, read back exactly from its channels; needs the ``mcap`` package). A missing topic
leaves its field None and a note; a corrupt or truncated file gives what could be read, with a
note; anything else raises :class:`UnknownLogFormat`.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import sys
import tempfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vt_offboard.errors import UnknownLogFormat
from vt_offboard.flightlog import FlightLog, is_flight_log, read_flight_log
from vt_offboard.frames import q_wxyz_from_euler_ned, rotation_ned_frd
from vt_offboard.replay.clock import AutopilotClock, boot_stamp

log = logging.getLogger("vt_offboard.replay")
Array = NDArray[np.float64]


@dataclass
class Topic:
    """One signal group: ``t_s`` (N,) and named columns (N,) or (N, k)."""

    t_s: Array
    cols: dict[str, Array]

    def __len__(self) -> int:
        return len(self.t_s)


@dataclass
class FlightData:
    """A recorded flight in one form. Frames: NED (world), FRD (body); times in seconds."""

    fmt: str
    path: Path
    attitude: Topic | None = None  # q_wxyz (N, 4)
    rates: Topic | None = None  # rates_frd (N, 3)
    position: Topic | None = None  # position_ned, velocity_ned (N, 3)
    setpoint: Topic | None = None  # position_ned (N, 3), optional velocity_ned / accel_ned
    command: Topic | None = None  # rates_frd (N, 3), thrust (N,) as sent/recorded
    modes: list[tuple[float, str]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    own: FlightLog | None = None


def detect_format(path: Path) -> str:
    """``own``, ``mcap``, ``tlog``, ``ulog`` or ``bin`` from the first bytes; UnknownLogFormat
    otherwise. A directory (or a ``flight.npz`` that a crash never wrote) is ours when it holds
    our chunks."""
    if path.is_dir() or not path.exists():
        if is_flight_log(path):
            return "own"
        if path.is_dir():
            raise UnknownLogFormat(f"{path}: a directory without a vt-offboard flight log")
    try:
        with open(path, "rb") as fh:
            head = fh.read(64)
    except OSError as exc:
        raise UnknownLogFormat(f"cannot read {path}: {exc}") from exc
    if head.startswith(b"ULog"):
        return "ulog"
    if head.startswith(b"\x89MCAP0\r\n"):  # the MCAP magic (vt_offboard.viewer.mcap_file)
        return "mcap"
    if head.startswith(b"PK\x03\x04"):
        return "own"  # the reader says why when it is not one of ours (or truncated)
    if len(head) >= 3 and head[0] == 0xA3 and head[1] == 0x95:
        return "bin"
    if len(head) >= 9 and head[8] in (0xFD, 0xFE):
        t_us = int.from_bytes(head[:8], "big")
        if 946_684_800_000_000 < t_us < 4_102_444_800_000_000:  # a plausible UNIX time (2000–2100)
            return "tlog"
    raise UnknownLogFormat(
        f"{path}: not a known log format (expected a vt-offboard .npz or .mcap, a MAVLink .tlog, "
        "a PX4 .ulg or an ArduPilot .bin)"
    )


def read_log(path: Path) -> FlightData:
    """Read any supported log."""
    fmt = detect_format(path)
    reader = {
        "own": read_own,
        "mcap": read_mcap,
        "tlog": read_tlog,
        "ulog": read_ulog,
        "bin": read_bin,
    }[fmt]
    data = reader(path)
    for name in ("attitude", "rates", "position"):
        if getattr(data, name) is None:
            data.notes.append(
                f"no {name} samples: the parts of the report that need them are skipped"
            )
    return data


# The rows read from a tlog or a dataflash log, one layout per message kind: the autopilot time
# (s) first, then the message's fields in the order they are read; the slices name the columns of
# the (n, width) array the rows become.
_T = 0
# ATTITUDE_QUATERNION: q (w, x, y, z), the body rates (FRD, rad/s)
_ATT_Q, _ATT_RATES, _ATT_WIDTH = slice(1, 5), slice(5, 8), 8
# ATTITUDE: roll, pitch, yaw (rad), the body rates; dataflash ATT: the angles alone
_EULER, _EULER_RATES, _EULER_WIDTH, _DF_ATT_WIDTH = slice(1, 4), slice(4, 7), 7, 4
# LOCAL_POSITION_NED, POSITION_TARGET_LOCAL_NED, dataflash XKF1/NKF1: position, velocity (NED)
_POS, _VEL, _POS_WIDTH = slice(1, 4), slice(4, 7), 7
# ODOMETRY: _POS and _VEL, then q (w, x, y, z) and 1 where the velocity is in the body frame
_ODO_Q, _ODO_BODY, _ODO_WIDTH = slice(7, 11), 11, 12
# (SET_)ATTITUDE_TARGET: the body-rate command (FRD, rad/s), the thrust
_CMD_RATES, _CMD_THRUST, _CMD_WIDTH = slice(1, 4), 4, 5
# dataflash RATE: the body rates, then the rates the autopilot asked for (FRD, rad/s)
_DF_RATES, _DF_RATES_WANTED, _DF_RATE_WIDTH = slice(1, 4), slice(4, 7), 7


def _arr(rows: list[list[float]], k: int) -> Array:
    return np.array(rows, dtype=float).reshape(-1, k)


# -- our own logs ---------------------------------------------------------------------------------
def read_own(path: Path) -> FlightData:
    """Our flight logs (``fly``, ``demo``, ``simulate``)."""
    return _own_data(path, read_flight_log(path), "own")


def read_mcap(path: Path) -> FlightData:
    """Our ``flight.mcap``: the flight log read back from its channels, then as :func:`read_own`
    (an MCAP we did not write: UnknownLogFormat, saying so)."""
    from vt_offboard.viewer.mcap_file import read_flight_mcap  # noqa: PLC0415 (the live extra)

    return _own_data(path, read_flight_mcap(path), "mcap")


def _own_data(path: Path, lg: FlightLog, fmt: str) -> FlightData:
    c = lg.columns
    d = FlightData(fmt, path, own=lg)
    d.notes.extend(lg.meta.get("log_notes", []))
    if "t_s" not in c:
        raise UnknownLogFormat(f"{path}: a vt-offboard log without its time column t_s")
    t = c["t_s"]
    if "qw" in c and np.isfinite(c["qw"]).any():
        d.attitude = Topic(t, {"q_wxyz": np.column_stack([c["qw"], c["qx"], c["qy"], c["qz"]])})
        d.rates = Topic(
            t, {"rates_frd": np.column_stack([c["rollspeed"], c["pitchspeed"], c["yawspeed"]])}
        )
        d.position = Topic(
            t,
            {
                "position_ned": np.column_stack([c["x_ned"], c["y_ned"], c["z_ned"]]),
                "velocity_ned": np.column_stack([c["vx_ned"], c["vy_ned"], c["vz_ned"]]),
            },
        )
    else:
        d.notes.append("simulated run: the paper-frame state is taken from the log directly")
    if "thrust_norm" in c and np.isfinite(c["thrust_norm"]).any():
        d.command = Topic(t, {"rates_frd": lg.vec("rate_cmd"), "thrust": c["thrust_norm"]})
    if "custom_mode" in c:
        d.modes = _segments_from_values(
            t, c["action"], {0: "law", 1: "fallback", 2: "land", 3: "handover"}
        )
    return d


def _segments_from_values(
    t: Array, values: Array, names: dict[int, str]
) -> list[tuple[float, str]]:
    out: list[tuple[float, str]] = []
    last = None
    for ti, v in zip(t, values, strict=True):
        if not np.isfinite(v):
            continue
        name = names.get(int(v), str(int(v)))
        if name != last:
            out.append((float(ti), name))
            last = name
    return out


# -- MAVLink .tlog ---------------------------------------------------------------------------------
def read_tlog(path: Path) -> FlightData:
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
    for index, m in enumerate(_messages(mlog, d, "stopped reading at a corrupt frame")):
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


# -- PX4 ULog ------------------------------------------------------------------------------
_PX4_NAV_STATES = {
    0: "MANUAL",
    1: "ALTCTL",
    2: "POSCTL",
    3: "AUTO_MISSION",
    4: "AUTO_LOITER",
    5: "AUTO_RTL",
    10: "ACRO",
    12: "DESCEND",
    14: "OFFBOARD",
    15: "STAB",
    17: "AUTO_TAKEOFF",
    18: "AUTO_LAND",
}


def read_ulog(path: Path) -> FlightData:
    """A PX4 ULog through pyulog (the PX4 project's own parser)."""
    try:
        from pyulog import ULog  # type: ignore[import-untyped]  # noqa: PLC0415
    except ImportError as exc:  # pragma: no cover - a dependency
        raise UnknownLogFormat("reading .ulg needs pyulog (pip install pyulog)") from exc
    topics = [
        "vehicle_attitude",
        "vehicle_local_position",
        "vehicle_angular_velocity",
        "vehicle_rates_setpoint",
        "vehicle_thrust_setpoint",
        "vehicle_status",
        "vehicle_local_position_setpoint",
        "trajectory_setpoint",
    ]
    try:
        u = ULog(str(path), topics, disable_str_exceptions=True)
    except Exception as exc:
        raise UnknownLogFormat(f"{path}: pyulog cannot parse it: {exc}") from exc
    d = FlightData("ulog", path)
    if getattr(u, "file_corruption", False):
        d.notes.append("the file is corrupt in places: pyulog skipped what it could not read")

    def ds(name: str) -> dict[str, Array] | None:
        try:
            found = u.get_dataset(name)
        except (KeyError, IndexError, ValueError):
            d.notes.append(f"topic {name} missing")
            return None
        # a corrupt file gives values no float holds (issue 10's replay fuzz): NaN, not a
        # RuntimeWarning (an exception where warnings are errors)
        if "timestamp" not in found.data:  # a corrupt format definition
            d.notes.append(f"topic {name} without timestamps: skipped")
            return None
        with np.errstate(invalid="ignore", over="ignore"):
            return {k: np.asarray(v, dtype=float) for k, v in found.data.items()}

    att = ds("vehicle_attitude")
    if att is not None and len(att["timestamp"]):
        q = np.column_stack([att[f"q[{i}]"] for i in range(4)])
        d.attitude = Topic(att["timestamp"] * 1e-6, {"q_wxyz": q})
    av = ds("vehicle_angular_velocity")
    if av is not None and len(av["timestamp"]):
        d.rates = Topic(
            av["timestamp"] * 1e-6,
            {"rates_frd": np.column_stack([av[f"xyz[{i}]"] for i in range(3)])},
        )
    lp = ds("vehicle_local_position")
    if lp is not None and len(lp["timestamp"]):
        d.position = Topic(
            lp["timestamp"] * 1e-6,
            {
                "position_ned": np.column_stack([lp["x"], lp["y"], lp["z"]]),
                "velocity_ned": np.column_stack([lp["vx"], lp["vy"], lp["vz"]]),
            },
        )
    for name in ("trajectory_setpoint", "vehicle_local_position_setpoint"):
        sp = ds(name)
        if sp is None or not len(sp["timestamp"]):
            continue
        keys = (
            ("position[0]", "position[1]", "position[2]")
            if "position[0]" in sp
            else ("x", "y", "z")
        )
        if all(k in sp for k in keys):
            d.setpoint = Topic(
                sp["timestamp"] * 1e-6, {"position_ned": np.column_stack([sp[k] for k in keys])}
            )
            break
    rs = ds("vehicle_rates_setpoint")
    ts = ds("vehicle_thrust_setpoint")  # the collective actually commanded (body z, up = −z)
    if rs is not None and len(rs["timestamp"]):
        if ts is not None and len(ts["timestamp"]) > 1:
            thrust = np.interp(rs["timestamp"], ts["timestamp"], -ts["xyz[2]"])
        elif "thrust_body[2]" in rs:
            thrust = -rs["thrust_body[2]"]
        else:
            thrust = np.full(len(rs["timestamp"]), np.nan)
        d.command = Topic(
            rs["timestamp"] * 1e-6,
            {"rates_frd": np.column_stack([rs["roll"], rs["pitch"], rs["yaw"]]), "thrust": thrust},
        )
    st = ds("vehicle_status")
    if st is not None and "nav_state" in st:
        d.modes = _segments_from_values(st["timestamp"] * 1e-6, st["nav_state"], _PX4_NAV_STATES)
    return d


# -- ArduPilot dataflash -------------------------------------------------------------------
_FMT_HEAD = b"\xa3\x95\x80"  # a dataflash FMT record: header, message type 128


def _bad_format_records(data: bytes) -> list[int]:
    """Offsets of FMT records that give a message a length below its own 3-byte header.

    pymavlink's DFReader steps through a message of that type by ``length − 3`` bytes, so it never
    gets past it: one corrupt byte in a FMT record hung the reader for good (found by the replay
    fuzz, issue 10)."""
    bad, i = [], data.find(_FMT_HEAD)
    while 0 <= i <= len(data) - 5:
        if data[i + 4] < 3:
            bad.append(i)
        i = data.find(_FMT_HEAD, i + 1)
    return bad


def read_bin(path: Path) -> FlightData:
    """An ArduPilot dataflash log through pymavlink's DFReader (ATT, RATE, XKF1/NKF1, MODE)."""
    from pymavlink.DFReader import DFReader_binary  # noqa: PLC0415

    d = FlightData("bin", path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise UnknownLogFormat(f"{path}: cannot read it: {exc.strerror or exc}") from exc
    bad = _bad_format_records(data)
    if bad:
        # a copy with those records' headers broken: DFReader skips them as bad bytes, and the
        # messages they would have described are not read (said in a note)
        patched = bytearray(data)
        for i in bad:
            patched[i] = 0
        with tempfile.NamedTemporaryFile(suffix=".bin", delete=False) as tmp:
            tmp.write(patched)
        d.notes.append(
            f"{len(bad)} corrupt FMT record(s) (message length below 3 bytes, first at offset "
            f"{bad[0]}) skipped: the messages they describe are not read"
        )
        try:
            return _read_bin_file(Path(tmp.name), d, DFReader_binary)
        finally:
            os.unlink(tmp.name)
    return _read_bin_file(path, d, DFReader_binary)


def _read_bin_file(path: Path, d: FlightData, reader: Any) -> FlightData:
    try:
        mlog = reader(str(path))
    except Exception as exc:
        raise UnknownLogFormat(f"{d.path}: not a readable dataflash log: {exc}") from exc
    att: list[list[float]] = []
    rate: list[list[float]] = []
    kf: list[list[float]] = []
    modes: list[tuple[float, str]] = []
    kinds = ["ATT", "RATE", "XKF1", "NKF1", "MODE"]
    lacking: set[str] = set()
    for m in _messages(mlog, d, "truncated or corrupt after what was read", type=kinds):
        try:
            kind = m.get_type()
            t = getattr(m, "TimeUS", None)
            if t is None:
                continue
            t *= 1e-6
            if kind == "ATT":
                att.append([t, math.radians(m.Roll), math.radians(m.Pitch), math.radians(m.Yaw)])
            elif kind == "RATE":
                rate.append(
                    [
                        t,
                        math.radians(m.R),
                        math.radians(m.P),
                        math.radians(m.Y),
                        math.radians(m.RDes),
                        math.radians(m.PDes),
                        math.radians(m.YDes),
                    ]
                )
            elif kind in ("XKF1", "NKF1") and getattr(m, "C", 0) == 0:
                kf.append([t, m.PN, m.PE, m.PD, m.VN, m.VE, m.VD])
            elif kind == "MODE":
                modes.append((t, str(getattr(m, "Mode", "?"))))
        except (AttributeError, KeyError, TypeError, ValueError):
            # a corrupt FMT definition: the message lacks its fields (issue 10's replay fuzz)
            lacking.add(m.get_type())
    if lacking:
        d.notes.append(f"{', '.join(sorted(lacking))} messages without their fields: skipped")

    if path.stat().st_size % 4096 == 0 and not d.notes:
        d.notes.append("the file ends on a block boundary: it may be truncated")
    if att:
        a = _arr(att, _DF_ATT_WIDTH)
        d.attitude = Topic(
            a[:, _T], {"q_wxyz": np.array([q_wxyz_from_euler_ned(*r) for r in a[:, _EULER]])}
        )
    if rate:
        r = _arr(rate, _DF_RATE_WIDTH)
        d.rates = Topic(r[:, _T], {"rates_frd": r[:, _DF_RATES]})
        wanted = r[:, _DF_RATES_WANTED]
        d.command = Topic(r[:, _T], {"rates_frd": wanted, "thrust": np.full(len(r), np.nan)})
    else:
        d.notes.append("no RATE messages: body rates unknown")
    if kf:
        k = _arr(kf, _POS_WIDTH)
        d.position = Topic(k[:, _T], {"position_ned": k[:, _POS], "velocity_ned": k[:, _VEL]})
    d.modes = modes
    return d


def _progress_bar(path: Path) -> Callable[[float], None] | None:
    """A text progress bar on stderr for logs big enough to make a person wait (> 20 MB)."""
    if path.stat().st_size < 20_000_000:
        return None

    def show(fraction: float) -> None:
        n = int(30 * fraction)
        print(
            f"\rreading {path.name} [{'#' * n}{'.' * (30 - n)}] {fraction * 100:5.1f} %",
            end="" if fraction < 1 else "\n",
            file=sys.stderr,
            flush=True,
        )

    return show


def _messages(mlog: Any, d: FlightData, why: str, **match: Any) -> Iterator[Any]:
    """pymavlink's messages until the end or a corrupt tail (noted); closes the file."""
    show = _progress_bar(d.path)
    size = max(1, d.path.stat().st_size)
    count = 0
    try:
        while True:
            count += 1
            if show is not None and count % 20000 == 0:
                pos = getattr(mlog, "offset", None)
                if pos is None and hasattr(mlog, "f"):
                    pos = mlog.f.tell()
                show(min(1.0, (pos or 0) / size))
            try:
                m = mlog.recv_match(**match)
            except Exception as exc:  # a corrupt tail: keep what was read
                d.notes.append(f"{why}: {exc}")
                return
            if m is None:
                if show is not None:
                    show(1.0)
                return
            yield m
    finally:
        close = getattr(mlog, "close", None)
        if close is not None:
            # DFReader's close() raises BufferError when a message still holds a view of its
            # mmap (a corrupt dataflash log, issue 10's replay fuzz); the file goes with it
            with contextlib.suppress(BufferError):
                close()
