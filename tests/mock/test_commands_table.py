# ruff: noqa: E501 - the table reads best a row a line
"""The mock's MAVLink side of commands and parameters (``sitl_mock/commands.py``), as a table.

Each row: a message, the state of the autopilot, and what MAVLink (and PX4 / ArduPilot, where
they differ) says the answer is: the COMMAND_ACK's MAV_RESULT and what follows it. No sockets:
the functions are pure in the autopilot and the message.
"""

from __future__ import annotations

import math
import struct
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock import commands
from sitl_mock.autopilot import Autopilot
from sitl_mock.modes import Flavour
from sitl_mock.vehicle import VehicleParams

M = mavlink
NAN = math.nan
_TX = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)

ACCEPTED, TEMP, DENIED, UNSUPPORTED = (
    M.MAV_RESULT_ACCEPTED,
    M.MAV_RESULT_TEMPORARILY_REJECTED,
    M.MAV_RESULT_DENIED,
    M.MAV_RESULT_UNSUPPORTED,
)
#: the message ids REQUEST_MESSAGE may ask for in these rows (the streams)
REQUESTABLE = (M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, M.MAVLINK_MSG_ID_HEARTBEAT)


def _cmd(command: int, *params: float) -> Any:
    p = [*params, *([0.0] * (7 - len(params)))]
    return _TX.command_long_encode(1, 1, command, 0, *p)


def _ready(flavour: Flavour = Flavour.PX4, armed: bool = False) -> Autopilot:
    """An autopilot on the ground with its position estimate (EKF) ready; armed on request."""
    ap = Autopilot(VehicleParams(), flavour)
    ap.t_s = ap.params["MOCK_EKF_INIT_S"] + 1.0
    if armed:
        assert ap.arm(True) == ACCEPTED
    return ap


# (id, flavour, armed, message, MAV_RESULT, emit, reboot)
ROWS = [
    ("arm", Flavour.PX4, False, _cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, 1), ACCEPTED, None, False),
    ("arm-nan", Flavour.PX4, False, _cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, NAN), DENIED, None, False),
    ("disarm-idle", Flavour.PX4, False, _cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, 0), ACCEPTED, None, False),
    ("set-mode-no-custom-flag", Flavour.PX4, False, _cmd(M.MAV_CMD_DO_SET_MODE, 0, 4, 3), UNSUPPORTED, None, False),
    ("set-mode-unknown-main", Flavour.PX4, False, _cmd(M.MAV_CMD_DO_SET_MODE, 1, 42, 0), TEMP, None, False),
    ("takeoff-disarmed", Flavour.PX4, False, _cmd(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, 3), TEMP, None, False),
    ("takeoff-ardupilot", Flavour.ARDUPILOT, True, _cmd(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, 3), UNSUPPORTED, None, False),
    ("request-stream", Flavour.PX4, False, _cmd(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION), ACCEPTED, M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, False),
    ("request-version", Flavour.PX4, False, _cmd(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION), ACCEPTED, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, False),
    ("request-unknown", Flavour.PX4, False, _cmd(M.MAV_CMD_REQUEST_MESSAGE, 60000), UNSUPPORTED, None, False),
    ("request-nan", Flavour.PX4, False, _cmd(M.MAV_CMD_REQUEST_MESSAGE, NAN), UNSUPPORTED, None, False),
    ("capabilities", Flavour.ARDUPILOT, False, _cmd(M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1), ACCEPTED, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, False),
    ("home", Flavour.PX4, False, _cmd(M.MAV_CMD_GET_HOME_POSITION), ACCEPTED, M.MAVLINK_MSG_ID_HOME_POSITION, False),
    ("reboot", Flavour.PX4, False, _cmd(M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1), ACCEPTED, None, True),
    ("reboot-armed", Flavour.PX4, True, _cmd(M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1), TEMP, None, False),
    ("shutdown-param0", Flavour.PX4, False, _cmd(M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 0), UNSUPPORTED, None, False),
    ("unknown-command", Flavour.PX4, False, _cmd(31000), UNSUPPORTED, None, False),
]  # fmt: skip


@pytest.mark.parametrize(
    ("flavour", "armed", "msg", "result", "emit", "reboot"),
    [r[1:] for r in ROWS],
    ids=[r[0] for r in ROWS],
)
def test_command_long_answers(
    flavour: Flavour, armed: bool, msg: Any, result: int, emit: int | None, reboot: bool
) -> None:
    ap = _ready(flavour, armed)
    reply = commands.command_long(ap, msg, REQUESTABLE)
    assert (reply.result, reply.emit, reply.reboot) == (result, emit, reboot)
    assert reply.interval is None


def test_arm_is_done_and_a_refused_reboot_says_why() -> None:
    ap = _ready()
    assert commands.command_long(ap, _cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, 1), ()).result == ACCEPTED
    assert ap.armed
    reply = commands.command_long(ap, _cmd(M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1), ())
    assert reply.result == TEMP and not reply.reboot


def test_set_message_interval_hands_the_stream_table_its_arguments() -> None:
    reply = commands.command_long(
        _ready(), _cmd(M.MAV_CMD_SET_MESSAGE_INTERVAL, 31, 20_000), REQUESTABLE
    )
    assert reply == commands.CommandReply(ACCEPTED, interval=(31.0, 20_000.0))


def test_a_message_for_another_system_or_component_is_not_ours() -> None:
    assert commands.for_us(1, 1, 0) and commands.for_us(1, 1, 1, 0) and commands.for_us(1, 1, 1, 1)
    assert not commands.for_us(1, 1, 2)
    assert not commands.for_us(1, 1, 1, 2)


def test_param_read_by_name_by_index_and_unknown() -> None:
    ap = _ready()
    names = ap.params.names
    i = names.index("COM_OF_LOSS_T")
    by_name = _TX.param_request_read_encode(1, 1, b"COM_OF_LOSS_T", -1)
    assert commands.param_request_read(ap, by_name) == commands.ParamReply((i,))
    by_index = _TX.param_request_read_encode(1, 1, b"", i)
    assert commands.param_request_read(ap, by_index) == commands.ParamReply((i,))
    unknown = _TX.param_request_read_encode(1, 1, b"NO_SUCH_PARAM", -1)
    assert commands.param_request_read(ap, unknown).complaint == "Unknown parameter NO_SUCH_PARAM"
    beyond = _TX.param_request_read_encode(1, 1, b"", len(names))
    assert commands.param_request_read(ap, beyond) == commands.ParamReply()
    assert commands.param_request_list(ap).indices == tuple(range(len(names)))


def _bytewise(value: int) -> float:
    """An int32 in a PARAM_* float field, bytewise (PX4's convention)."""
    return struct.unpack("<f", struct.pack("<i", value))[0]


def test_param_set_int_px4_reads_bytewise_ardupilot_by_value() -> None:
    px4 = _ready(Flavour.PX4)
    msg = _TX.param_set_encode(1, 1, b"COM_OBL_RC_ACT", _bytewise(4), M.MAV_PARAM_TYPE_INT32)
    reply = commands.param_set(px4, msg)
    assert px4.params["COM_OBL_RC_ACT"] == 4 and reply.complaint == ""
    # and the PARAM_VALUE it answers with carries 4 bytewise again, typed INT32
    pv = commands.param_value(_TX, px4, reply.indices[0])
    assert pv.param_type == M.MAV_PARAM_TYPE_INT32
    assert struct.unpack("<i", struct.pack("<f", pv.param_value))[0] == 4
    # ArduPilot: the float is the value (AP_Param::set_float), and it answers 8 as 8.0
    ap = _ready(Flavour.ARDUPILOT)
    reply = commands.param_set(
        ap, _TX.param_set_encode(1, 1, b"GUID_OPTIONS", 8.0, M.MAV_PARAM_TYPE_INT32)
    )
    assert ap.params["GUID_OPTIONS"] == 8 and reply.complaint == ""
    assert commands.param_value(_TX, ap, reply.indices[0]).param_value == 8.0


def test_param_set_out_of_range_is_refused_with_the_value_it_keeps() -> None:
    ap = _ready()
    before = ap.params["COM_OF_LOSS_T"]
    msg = _TX.param_set_encode(1, 1, b"COM_OF_LOSS_T", 1e6, M.MAV_PARAM_TYPE_REAL32)
    reply = commands.param_set(ap, msg)
    assert reply.complaint.startswith("Param set rejected")
    assert ap.params["COM_OF_LOSS_T"] == before
    assert reply.indices == (ap.params.names.index("COM_OF_LOSS_T"),)  # answered with the old value
