"""COMMAND_LONG, SET_MODE and the PARAM_* protocol: pure functions of the autopilot and the
message that return what to answer; the endpoint sends it.

The autopilot's own rules (arming, modes, take-off, landing) are :class:`Autopilot`'s; here is
only the MAVLink side of them: which parameter means what, which MAV_RESULT goes in the
COMMAND_ACK, and what has to follow the ACK (a requested message, a reboot).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Collection
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.autopilot import Autopilot
from sitl_mock.modes import ACCEPTED, DENIED, TEMPORARILY_REJECTED, UNSUPPORTED, Flavour

M = mavlink


@dataclass(frozen=True, slots=True)
class CommandReply:
    """The answer to a COMMAND_LONG: the ACK's MAV_RESULT, then what follows it."""

    result: int
    #: a message to send right after the ACK (REQUEST_MESSAGE and friends)
    emit: int | None = None
    #: reboot after the ACK (MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN)
    reboot: bool = False
    #: MAV_CMD_SET_MESSAGE_INTERVAL's (message id, interval µs): the stream table decides the
    #: result
    interval: tuple[float, float] | None = None


@dataclass(frozen=True, slots=True)
class ParamReply:
    """The answer to a PARAM_* message: the PARAM_VALUEs to send (by index) and a complaint
    (rate-limited STATUSTEXT, '' for none)."""

    indices: tuple[int, ...] = ()
    complaint: str = ""


def for_us(
    system_id: int,
    component_id: int,
    target_system: int,
    target_component: int | None = None,
) -> bool:
    """A message addressed to us (0: broadcast)."""
    if target_system not in (0, system_id):
        return False
    return target_component is None or target_component in (0, component_id)


def command_long(ap: Autopilot, msg: Any, requestable: Collection[int]) -> CommandReply:
    """COMMAND_LONG: run it on the autopilot, say what to answer. ``requestable``: the message
    ids REQUEST_MESSAGE may ask for (the streams)."""
    c = msg.command
    p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
    if c == M.MAV_CMD_COMPONENT_ARM_DISARM:
        ok = math.isfinite(p[0])
        return CommandReply(ap.arm(p[0] >= 0.5, force=p[1] == 21196) if ok else DENIED)
    if c == M.MAV_CMD_DO_SET_MODE:
        if ap.flavour is Flavour.PX4:
            return CommandReply(ap.set_mode_px4(p[0], p[1], p[2]))
        return CommandReply(ap.set_mode_ardupilot(p[1]))
    if c == M.MAV_CMD_NAV_LAND:
        return CommandReply(ap.land())
    if c == M.MAV_CMD_NAV_TAKEOFF:
        return CommandReply(ap.takeoff(p[6] if math.isfinite(p[6]) else math.nan))
    if c == M.MAV_CMD_SET_MESSAGE_INTERVAL:
        return CommandReply(ACCEPTED, interval=(p[0], p[1]))
    if c == M.MAV_CMD_REQUEST_MESSAGE:
        mid = int(p[0]) if math.isfinite(p[0]) else -1
        if mid in requestable or mid == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return CommandReply(ACCEPTED, emit=mid)
        return CommandReply(UNSUPPORTED)
    if c == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
        return CommandReply(ACCEPTED, emit=M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    if c == M.MAV_CMD_GET_HOME_POSITION:
        return CommandReply(ACCEPTED, emit=M.MAVLINK_MSG_ID_HOME_POSITION)
    if c == M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN:
        if ap.armed:
            ap.say(M.MAV_SEVERITY_CRITICAL, "Reboot denied: armed")
            return CommandReply(TEMPORARILY_REJECTED)
        if p[0] == 1:
            return CommandReply(ACCEPTED, reboot=True)
    return CommandReply(UNSUPPORTED)


def param_name(raw: object) -> str:
    """A PARAM_* message's ``param_id`` as text (NUL padding stripped)."""
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return str(raw).rstrip("\x00")


def param_request_list(ap: Autopilot) -> ParamReply:
    """PARAM_REQUEST_LIST: every parameter."""
    return ParamReply(tuple(range(len(ap.params.names))))


def param_request_read(ap: Autopilot, msg: Any) -> ParamReply:
    """PARAM_REQUEST_READ by index, or by name when the index is negative."""
    idx = msg.param_index
    if idx < 0:
        name = param_name(msg.param_id)
        if name not in ap.params.values:
            return ParamReply(complaint=f"Unknown parameter {name}")
        idx = ap.params.names.index(name)
    if 0 <= idx < len(ap.params.names):
        return ParamReply((idx,))
    return ParamReply()


def param_set(ap: Autopilot, msg: Any) -> ParamReply:
    """PARAM_SET: set it (validated by the store), answer with the value it now has."""
    name = param_name(msg.param_id)
    value = float(msg.param_value)  # ArduPilot: the float is the value (set_float)
    if ap.flavour is Flavour.PX4 and msg.param_type == M.MAV_PARAM_TYPE_INT32:
        # PX4 reads an int32 bytewise from the float field
        value = float(struct.unpack("<i", struct.pack("<f", value))[0])
    why = ap.params.set(name, value)
    complaint = f"Param set rejected: {why}" if why else ""
    if name in ap.params.values:
        return ParamReply((ap.params.names.index(name),), complaint)
    return ParamReply(complaint=complaint)


def param_value(tx: Any, ap: Autopilot, idx: int) -> Any:
    """The PARAM_VALUE of parameter ``idx``."""
    name = ap.params.names[idx]
    spec = ap.params.specs[name]
    ptype = M.MAV_PARAM_TYPE_INT32 if spec.is_int else M.MAV_PARAM_TYPE_REAL32
    value = ap.params.values[name]
    if spec.is_int and ap.flavour is Flavour.PX4:  # PX4: int32 bytewise in the float field
        value = struct.unpack("<f", struct.pack("<i", int(value)))[0]
    # ArduPilot sends every type cast to float (AP_Param::cast_to_float): 8 is 8.0
    return tx.param_value_encode(name.encode(), value, ptype, len(ap.params.names), idx)
