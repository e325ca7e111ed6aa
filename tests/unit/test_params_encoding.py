"""Integer parameters on the wire, per autopilot (socket-free).

PX4 packs an int32 bytewise into PARAM_VALUE's float field (MAVLink's PARAM_ENCODE_BYTEWISE);
ArduPilot sends ``(float)value`` (AP_Param::cast_to_float, MAVLink's PARAM_ENCODE_C_CAST) and
reads PARAM_SET's float as the value (AP_Param::set_float). A real ArduCopter with
GUID_OPTIONS = 8 sends 8.0, whose bits read as an int32 are 0x41000000 = 1090519040.

A scripted autopilot behind a fake transport answers the bridge's session; the expected values
are hand-worked bit patterns, decoded on our side with pymavlink's codec alone.
"""

from __future__ import annotations

import struct
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink

from vt_offboard.errors import FlightRefused
from vt_offboard.mavlink import offboard
from vt_offboard.mavlink.link import Link
from vt_offboard.mavlink.session import Session, decode_param, encode_param

INT32, REAL32 = mavlink.MAV_PARAM_TYPE_INT32, mavlink.MAV_PARAM_TYPE_REAL32
EIGHT_BYTEWISE = struct.unpack("<f", bytes([8, 0, 0, 0]))[0]  # the float whose bits are 8
EIGHT_AS_INT_BITS = 0x41000000  # the bits of 8.0f: 1090519040


class ScriptedAutopilot:
    """A fake transport: one autopilot (system 1, component 1) with a parameter table, answering
    PARAM_REQUEST_READ and PARAM_SET the way its firmware does."""

    def __init__(self, autopilot: int, params: dict[str, tuple[float, int]]) -> None:
        self.autopilot = autopilot
        self.params = dict(params)  # name -> (value, MAV_PARAM_TYPE)
        self.tx = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.rx = mavlink.MAVLink(None)
        self.received: list[Any] = []
        self.outbox = [self._heartbeat()]

    @property
    def bytewise(self) -> bool:
        return self.autopilot == mavlink.MAV_AUTOPILOT_PX4

    def _heartbeat(self) -> bytes:
        hb = self.tx.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, self.autopilot, 129, 4, 4)
        return bytes(hb.pack(self.tx))

    def _wire(self, value: float, ptype: int) -> float:
        if ptype == INT32 and self.bytewise:
            return float(struct.unpack("<f", struct.pack("<i", int(value)))[0])
        return float(value)  # ArduPilot: (float)value

    def _from_wire(self, raw: float, ptype: int) -> float:
        if ptype == INT32 and self.bytewise:
            return float(struct.unpack("<i", struct.pack("<f", raw))[0])
        return float(raw)

    def _param_value(self, name: str) -> bytes:
        value, ptype = self.params[name]
        pv = self.tx.param_value_encode(name.encode(), self._wire(value, ptype), ptype, 1, 0)
        return bytes(pv.pack(self.tx))

    # -- Transport ------------------------------------------------------------------------------
    def send(self, data: bytes) -> None:
        for m in self.rx.parse_buffer(data) or []:
            self.received.append(m)
            if m.get_type() == "PARAM_REQUEST_READ" and m.param_id in self.params:
                self.outbox.append(self._param_value(m.param_id))
            elif m.get_type() == "PARAM_SET" and m.param_id in self.params:
                _, ptype = self.params[m.param_id]
                self.params[m.param_id] = (self._from_wire(m.param_value, m.param_type), ptype)
                self.outbox.append(self._param_value(m.param_id))

    def recv(self, timeout_s: float) -> bytes:  # noqa: ARG002 (everything is already here)
        out, self.outbox = b"".join(self.outbox), []
        return out

    def close(self) -> None:
        pass


def _session(ap: ScriptedAutopilot) -> Session:
    s = Session(Link(ap))
    s.discover(1.0)
    return s


ARDUPILOT = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
PX4 = mavlink.MAV_AUTOPILOT_PX4


# -- the encoding itself ------------------------------------------------------------------------
def test_bytewise_int32_is_the_bit_pattern() -> None:
    assert encode_param(8, INT32, bytewise=True) == EIGHT_BYTEWISE
    assert decode_param(EIGHT_BYTEWISE, INT32, bytewise=True) == 8
    assert decode_param(8.0, INT32, bytewise=True) == EIGHT_AS_INT_BITS  # the defect's number
    neg = struct.unpack("<f", struct.pack("<i", -3))[0]
    assert decode_param(neg, INT32, bytewise=True) == -3


def test_c_cast_int_is_the_value() -> None:
    assert encode_param(8, INT32, bytewise=False) == 8.0
    assert decode_param(8.0, INT32, bytewise=False) == 8
    assert decode_param(65535.0, INT32, bytewise=False) == 65535


@pytest.mark.parametrize(
    ("ptype", "raw_bytes", "value"),
    [
        (mavlink.MAV_PARAM_TYPE_UINT8, bytes([200, 0, 0, 0]), 200),
        (mavlink.MAV_PARAM_TYPE_INT8, bytes([0xFE, 0, 0, 0]), -2),
        (mavlink.MAV_PARAM_TYPE_INT16, bytes([0x18, 0xFC, 0, 0]), -1000),
        (mavlink.MAV_PARAM_TYPE_UINT16, bytes([0xE8, 0x03, 0, 0]), 1000),
    ],
)
def test_bytewise_small_ints_are_the_low_bytes(ptype: int, raw_bytes: bytes, value: int) -> None:
    raw = struct.unpack("<f", raw_bytes)[0]
    assert decode_param(raw, ptype, bytewise=True) == value
    assert struct.pack("<f", encode_param(value, ptype, bytewise=True)) == raw_bytes


def test_real32_is_the_value_either_way() -> None:
    for bytewise in (True, False):
        assert decode_param(0.35, REAL32, bytewise) == pytest.approx(0.35)
        assert encode_param(0.35, REAL32, bytewise) == pytest.approx(0.35)


# -- the session against each autopilot ---------------------------------------------------------
@pytest.mark.parametrize("autopilot", [ARDUPILOT, PX4])
def test_read_int_param_gives_the_autopilots_value(autopilot: int) -> None:
    ap = ScriptedAutopilot(
        autopilot, {"GUID_OPTIONS": (8, INT32), "MOT_THST_HOVER": (0.35, REAL32)}
    )
    s = _session(ap)
    assert s.read_param("GUID_OPTIONS", timeout_s=0.2) == 8
    assert s.read_param("MOT_THST_HOVER", timeout_s=0.2) == pytest.approx(0.35)


@pytest.mark.parametrize(
    ("autopilot", "wire_value"),
    [(ARDUPILOT, 9.0), (PX4, struct.unpack("<f", bytes([9, 0, 0, 0]))[0])],
)
def test_set_int_param_sends_what_the_autopilot_reads(autopilot: int, wire_value: float) -> None:
    ap = ScriptedAutopilot(autopilot, {"GUID_OPTIONS": (1, INT32)})
    s = _session(ap)
    assert s.set_param("GUID_OPTIONS", 9, is_int=True, timeout_s=0.2)
    sets = [m for m in ap.received if m.get_type() == "PARAM_SET"]
    assert len(sets) == 1
    assert sets[0].param_value == wire_value
    assert ap.params["GUID_OPTIONS"][0] == 9  # the autopilot's own table


def test_ardupilot_with_guid_options_8_may_fly_without_the_fix() -> None:
    ap = ScriptedAutopilot(ARDUPILOT, {"GUID_OPTIONS": (8, INT32)})
    s = _session(ap)
    assert offboard.check_ardupilot_thrust(s, fix=False) == 8
    assert not [m for m in ap.received if m.get_type() == "PARAM_SET"]


def test_ardupilot_fix_sets_bit_3_by_value_and_returns_the_confirmed_value() -> None:
    ap = ScriptedAutopilot(ARDUPILOT, {"GUID_OPTIONS": (1, INT32)})
    s = _session(ap)
    with pytest.raises(FlightRefused, match="GUID_OPTIONS = 1: bit 3 is clear"):
        offboard.check_ardupilot_thrust(s, fix=False)
    assert offboard.check_ardupilot_thrust(s, fix=True) == 9
    assert ap.params["GUID_OPTIONS"][0] == 9
