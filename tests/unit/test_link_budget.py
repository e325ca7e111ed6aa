"""The link budget (issue 20): frame sizes counted on the wire, plans worked by hand.

Frame sizes are checked against the bytes pymavlink's own packer puts on the wire for a message
whose every field is non-zero (so MAVLink 2's trailing-zero truncation cuts nothing). The plans
are checked against the arithmetic written out in each test's comment, from the sizes printed
below (this pymavlink's common dialect):

    HEARTBEAT 21, SET_ATTITUDE_TARGET 51, ATTITUDE_QUATERNION 60, ATTITUDE 40,
    LOCAL_POSITION_NED 40, ODOMETRY 245, HIGHRES_IMU 75, EXTENDED_SYS_STATE 14,
    SYS_STATUS 55, BATTERY_STATUS 66 (bytes; + 13 signed)

The floors of the default streams cost, every second, HEARTBEAT 1 x 21 + EXTENDED_SYS_STATE
2 x 14 + SYS_STATUS 1 x 55 + BATTERY_STATUS 0.5 x 66 = 21 + 28 + 55 + 33 = 137 B.
"""

from __future__ import annotations

import math
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as M  # noqa: N812 (pymavlink's usual alias)

from vt_offboard.errors import ConfigError
from vt_offboard.mavlink.budget import (
    DEFAULT_STREAMS,
    POSITION_STREAMS,
    capacity_bytes_s,
    frame_bytes,
    plan_link,
)

AQ = M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION
LPN = M.MAVLINK_MSG_ID_LOCAL_POSITION_NED
ODO = M.MAVLINK_MSG_ID_ODOMETRY
HB = M.MAVLINK_MSG_ID_HEARTBEAT
ESS = M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE
SYS = M.MAVLINK_MSG_ID_SYS_STATUS
BAT = M.MAVLINK_MSG_ID_BATTERY_STATUS
IMU = M.MAVLINK_MSG_ID_HIGHRES_IMU
ATT = M.MAVLINK_MSG_ID_ATTITUDE
SP = M.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET
PLANNED = (SP, HB, AQ, ATT, LPN, ODO, IMU, ESS, SYS, BAT)


def _full_message(cls: Any) -> Any:
    """An instance of ``cls`` whose every field's last wire byte is non-zero (integers all
    0xFF bytes, floats 1.0: little-endian, the top byte last), so nothing is truncated."""
    args: list[Any] = []
    for k, t in enumerate(cls.fieldtypes):
        n = cls.array_lengths[cls.orders[k]]
        if t == "char":
            args.append(b"x" * max(n, 1))
        elif t in ("float", "double"):
            args.append([1.0] * n if n else 1.0)
        else:
            bits = int(t.rstrip("_t").lstrip("u").lstrip("int"))
            v = -1 if t.startswith("int") else (1 << bits) - 1
            args.append([v] * n if n else v)
    return cls(*args)


@pytest.mark.parametrize("msg_id", PLANNED)
@pytest.mark.parametrize("signed", [False, True])
def test_frame_bytes_equal_the_bytes_on_the_wire(msg_id: int, signed: bool) -> None:
    mav = M.MAVLink(None, srcSystem=1, srcComponent=1)
    if signed:
        mav.signing.secret_key = bytes(range(32))
        mav.signing.sign_outgoing = True
    wire = bytes(_full_message(M.mavlink_map[msg_id]).pack(mav))
    assert frame_bytes(msg_id, signed) == len(wire)


def test_the_sizes_the_hand_worked_cases_use() -> None:
    got = {i: frame_bytes(i) for i in PLANNED}
    assert got == {
        SP: 51, HB: 21, AQ: 60, ATT: 40, LPN: 40, ODO: 245, IMU: 75, ESS: 14, SYS: 55, BAT: 66
    }  # fmt: skip


def test_capacity_from_baud_or_override() -> None:
    assert capacity_bytes_s(baud=57600) == 5760.0  # 8N1: 10 bits a byte
    assert capacity_bytes_s(baud=57600, link_bytes_per_s=1200.0) == 1200.0  # a radio bridge
    assert math.isinf(capacity_bytes_s())
    with pytest.raises(ConfigError, match="must be > 0"):
        capacity_bytes_s(link_bytes_per_s=0.0)


def test_57600_baud_flies_on_local_position_at_33_hz() -> None:
    # 57600 baud -> 5760 B/s -> 60 % = 3456 B/s each way.
    # Downlink per sample: ODOMETRY 60 + 245 = 305 B -> (3456 - 137) / 305 = 10.9 Hz < 50;
    #   LOCAL_POSITION_NED 60 + 40 = 100 B -> (3456 - 137) / 100 = 33.19 -> 33 Hz (the better).
    # Uplink at 33 Hz: 33 x 51 + 21 = 1704 B/s (room for 67 Hz: not the limit).
    # Downlink at 33 Hz: 137 + 3300 = 3437 B/s; 19 B/s left, shared in order:
    #   EXTENDED_SYS_STATE: (19 + 28) / 14 = 3.4 -> 3 Hz (42 B, 14 more) -> 5 B/s left;
    #   SYS_STATUS (5 + 55) / 55 -> 1 Hz (its floor); BATTERY_STATUS (5 + 33) / 66 < 1 -> 0.5;
    #   HIGHRES_IMU, ATTITUDE, ODOMETRY: 5 B/s holds none -> off. Total 3437 + 14 = 3451 B/s.
    plan = plan_link(capacity_bytes_s(baud=57600), 50.0)
    assert plan.budget_bytes_s == pytest.approx(3456.0)
    assert plan.setpoint_rate_hz == 33.0
    assert plan.position_msg_id == LPN
    assert plan.stream_rates_hz == {
        AQ: 33.0, LPN: 33.0, HB: 1.0, ESS: 3.0, SYS: 1.0, BAT: 0.5, IMU: 0.0, ATT: 0.0, ODO: 0.0
    }  # fmt: skip
    assert plan.uplink_bytes_s == pytest.approx(1704.0)
    assert plan.downlink_bytes_s == pytest.approx(3451.0)


def test_115200_baud_flies_at_the_asked_50_hz_and_shares_the_rest() -> None:
    # 115200 -> 11520 B/s -> 6912 B/s. ODOMETRY: (6912 - 137) / 305 = 22 Hz < 50; LOCAL_POSITION
    # _NED: 67 Hz >= 50 -> flies at 50: 137 + 50 x 100 = 5137 B/s, 1775 left, in order:
    #   EXTENDED_SYS_STATE to 5 Hz (+42) 1733; SYS_STATUS 2 Hz (+55) 1678; BATTERY 1 Hz (+33)
    #   1645; HIGHRES_IMU 50 x 75 = 3750 does not fit: 1645 / 75 = 21.9 -> 21 Hz (1575) 70;
    #   ATTITUDE 70 / 40 -> 1 Hz (40) 30; ODOMETRY 30 / 245 -> off. Downlink 6912 - 30 = 6882.
    plan = plan_link(11520.0, 50.0)
    assert (plan.setpoint_rate_hz, plan.position_msg_id) == (50.0, LPN)
    assert plan.stream_rates_hz == {
        AQ: 50.0, LPN: 50.0, HB: 1.0, ESS: 5.0, SYS: 2.0, BAT: 1.0, IMU: 21.0, ATT: 1.0, ODO: 0.0
    }  # fmt: skip
    assert plan.downlink_bytes_s == pytest.approx(6882.0)
    assert plan.uplink_bytes_s == pytest.approx(50 * 51 + 21)


def test_921600_baud_and_udp_fly_on_odometry_at_the_asked_rate() -> None:
    # 921600 -> 92160 -> 55296 B/s; 100 Hz on ODOMETRY: 137 + 100 x 305 = 30637, then every
    # wish: +3 x 14 + 55 + 33 + 50 x 75 + 10 x 40 + 10 x 40 (LOCAL_POSITION_NED spare) = 35317.
    for cap in (92160.0, None):
        plan = plan_link(cap, 100.0)
        assert (plan.setpoint_rate_hz, plan.position_msg_id) == (100.0, ODO)
        assert plan.stream_rates_hz == {
            AQ: 100.0, ODO: 100.0, HB: 1.0, ESS: 5.0, SYS: 2.0, BAT: 1.0, IMU: 50.0, ATT: 10.0,
            LPN: 10.0,
        }  # fmt: skip
        assert plan.downlink_bytes_s == pytest.approx(35317.0)


def test_9600_baud_is_refused_with_the_minimum_baud() -> None:
    # 9600 -> 960 -> 576 B/s. The law at 20 Hz on LOCAL_POSITION_NED needs 137 + 20 x 100 =
    # 2137 B/s down; 2137 / 0.6 = 3561.7 B/s -> 35617 baud; the next standard rate is 38400.
    with pytest.raises(ConfigError) as info:
        plan_link(capacity_bytes_s(baud=9600), 50.0)
    msg = str(info.value)
    assert "\n" not in msg
    for part in ("960 B/s (9600 baud)", "20 Hz", "downlink needs 2137 B/s", "35617 baud", "38400"):
        assert part in msg


def test_38400_baud_just_carries_the_minimum() -> None:
    # 38400 -> 3840 -> 2304 B/s: (2304 - 137) / 100 = 21.67 -> 21 Hz >= 20.
    assert plan_link(3840.0, 50.0).setpoint_rate_hz == 21.0


def test_a_higher_minimum_rate_refuses_where_20_hz_flies() -> None:
    # 57600 carries 33 Hz (above): a law that needs 40 Hz needs 137 + 4000 = 4137 B/s down,
    # 4137 / 0.6 = 6895 B/s -> 68950 baud -> 115200.
    with pytest.raises(ConfigError, match=r"at least 68950 baud \(the next standard rate: 115200"):
        plan_link(5760.0, 50.0, min_rate_hz=40.0)


def test_signing_costs_13_bytes_a_frame() -> None:
    # 57600 signed: per sample 73 + 53 = 126 B; floors 34 + 2 x 27 + 68 + 0.5 x 79 = 195.5;
    # (3456 - 195.5) / 126 = 25.9 -> 25 Hz.
    assert plan_link(5760.0, 50.0, signed=True).setpoint_rate_hz == 25.0


def test_a_share_of_100_percent_uses_the_whole_link() -> None:
    # 5760 B/s whole: (5760 - 137) / 100 = 56.2 >= 50: the asked rate.
    assert plan_link(5760.0, 50.0, share=1.0).setpoint_rate_hz == 50.0


@pytest.mark.parametrize(
    ("kw", "why"),
    [
        ({"capacity": 0.0, "rate_hz": 50.0}, "capacity must be > 0"),
        ({"capacity": 5760.0, "rate_hz": 50.0, "share": 0.0}, "share must be in"),
        ({"capacity": 5760.0, "rate_hz": 10.0}, "min_rate_hz <= rate_hz"),
    ],
)
def test_bad_input_is_one_clear_error(kw: dict[str, Any], why: str) -> None:
    with pytest.raises(ConfigError, match=why):
        plan_link(**kw)


def test_the_plan_prints_as_a_few_lines() -> None:
    text = str(plan_link(5760.0, 50.0))
    lines = text.splitlines()
    assert len(lines) == 3
    assert lines[0] == "link: 5760 B/s (= 57600 baud), 60% share = 3456 B/s each way"
    assert lines[1].startswith("uplink   1704 of 3456 B/s: SET_ATTITUDE_TARGET 33 Hz x 51 B")
    assert lines[2].startswith("downlink 3451 of 3456 B/s: ATTITUDE_QUATERNION 33 Hz x 60 B")
    assert "HIGHRES_IMU 0 Hz (off)" in lines[2]


@given(
    cap=st.floats(2000.0, 200_000.0),
    rate_hz=st.floats(20.0, 200.0),
    share=st.floats(0.3, 1.0),
    signed=st.booleans(),
)
def test_every_plan_stays_within_its_share_each_way(
    cap: float, rate_hz: float, share: float, signed: bool
) -> None:
    try:
        plan = plan_link(cap, rate_hz, share=share, signed=signed)
    except ConfigError:
        # refused: then even 20 Hz on the cheapest position stream, with the floors, is over
        cheapest = min(frame_bytes(p, signed) for p in POSITION_STREAMS)
        floors = sum(s.floor_hz * frame_bytes(s.msg_id, signed) for s in DEFAULT_STREAMS)
        need = floors + 20.0 * (frame_bytes(AQ, signed) + cheapest)
        up_need = 20.0 * frame_bytes(SP, signed) + frame_bytes(HB, signed)
        assert max(need, up_need) > share * cap
        return
    # recount the bytes from the plan's rates and sizes counted on the wire
    down = sum(hz * frame_bytes(i, signed) for i, hz in plan.stream_rates_hz.items())
    up = plan.setpoint_rate_hz * frame_bytes(SP, signed) + frame_bytes(HB, signed)
    assert down == pytest.approx(plan.downlink_bytes_s)
    assert up == pytest.approx(plan.uplink_bytes_s)
    assert down <= share * cap + 1e-6
    assert up <= share * cap + 1e-6
    assert 20.0 <= plan.setpoint_rate_hz <= rate_hz
    # the law flies on telemetry at the setpoint rate
    assert plan.stream_rates_hz[AQ] == plan.setpoint_rate_hz
    assert plan.stream_rates_hz[plan.position_msg_id] == plan.setpoint_rate_hz
    for s in DEFAULT_STREAMS:
        assert s.floor_hz <= plan.stream_rates_hz[s.msg_id] <= s.wish_hz
