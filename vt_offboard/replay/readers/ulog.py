"""PX4 ULog (``.ulg``, magic ``ULog``) through pyulog, the PX4 project's own parser."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vt_offboard.errors import UnknownLogFormat
from vt_offboard.replay.readers.data import Array, FlightData, Topic, _segments_from_values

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
