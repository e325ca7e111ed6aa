"""The link budget (issue 20): frame sizes counted on the wire, plans worked by hand.

Frame sizes are checked against the bytes pymavlink's own packer puts on the wire for a message
whose every field is non-zero (so MAVLink 2's trailing-zero truncation cuts nothing). The plans
are checked against the arithmetic written out in each test's comment, from the sizes printed
below (this pymavlink's common dialect):

    HEARTBEAT 21, SET_ATTITUDE_TARGET 51, ATTITUDE_QUATERNION 60, ATTITUDE 40,
    LOCAL_POSITION_NED 40, ODOMETRY 245, HIGHRES_IMU 75, EXTENDED_SYS_STATE 14,
    SYS_STATUS 55, BATTERY_STATUS 66, ESTIMATOR_STATUS 54, EKF_STATUS_REPORT 38 (ardupilotmega),
    GPS_RAW_INT 64, ATTITUDE_TARGET 49, STATUSTEXT 66 (bytes; + 13 signed)

The floors of PX4's streams cost, every second, HEARTBEAT 1 x 21 + EXTENDED_SYS_STATE 2 x 14 +
SYS_STATUS 1 x 55 + BATTERY_STATUS 0.5 x 66 + ESTIMATOR_STATUS 1 x 54 + STATUSTEXT 1 x 66 =
21 + 28 + 55 + 33 + 54 + 66 = 257 B; ArduPilot's, with EKF_STATUS_REPORT 1 x 38 and no
STATUSTEXT, 175 B. The plan's streams beside the law's, in order: HEARTBEAT,
EXTENDED_SYS_STATE, SYS_STATUS, BATTERY_STATUS, the estimator's status (PX4: then STATUSTEXT),
GPS_RAW_INT, ATTITUDE_TARGET, HIGHRES_IMU, ATTITUDE, then the spare position stream.
"""

from __future__ import annotations

import math
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as APM  # noqa: N812
from pymavlink.dialects.v20 import common as M  # noqa: N812 (pymavlink's usual alias)

from vt_offboard.errors import ConfigError
from vt_offboard.mavlink.budget import (
    POSITION_STREAMS,
    autopilot_downlink_share,
    capacity_bytes_s,
    frame_bytes,
    plan_link,
    streams_for,
    unasked_streams,
    worst_case_autopilot,
)
from vt_offboard.mavlink.delay import (
    AUTOPILOT_EXTRA_DELAY_S,
    DELAY_MARGIN_S,
    RATE_FLOOR_HZ,
    min_rate_for_delay,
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
EST = M.MAVLINK_MSG_ID_ESTIMATOR_STATUS
EKF = APM.MAVLINK_MSG_ID_EKF_STATUS_REPORT
GPS = M.MAVLINK_MSG_ID_GPS_RAW_INT
AT = M.MAVLINK_MSG_ID_ATTITUDE_TARGET
TXT = M.MAVLINK_MSG_ID_STATUSTEXT
PLANNED = (SP, HB, AQ, ATT, LPN, ODO, IMU, ESS, SYS, BAT, EST, EKF, GPS, AT, TXT)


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
    mav = APM.MAVLink(None, srcSystem=1, srcComponent=1)  # common and ArduPilot's own
    if signed:
        mav.signing.secret_key = bytes(range(32))
        mav.signing.sign_outgoing = True
    wire = bytes(_full_message(APM.mavlink_map[msg_id]).pack(mav))
    assert frame_bytes(msg_id, signed) == len(wire)


def test_the_sizes_the_hand_worked_cases_use() -> None:
    got = {i: frame_bytes(i) for i in PLANNED}
    assert got == {
        SP: 51, HB: 21, AQ: 60, ATT: 40, LPN: 40, ODO: 245, IMU: 75, ESS: 14, SYS: 55, BAT: 66,
        EST: 54, EKF: 38, GPS: 64, AT: 49, TXT: 66,
    }  # fmt: skip


def test_a_message_of_no_dialect_is_one_clear_error() -> None:
    with pytest.raises(ConfigError, match="message id 60000 is in neither"):
        frame_bytes(60000)


def test_capacity_from_baud_or_override() -> None:
    assert capacity_bytes_s(baud=57600) == 5760.0  # 8N1: 10 bits a byte
    assert capacity_bytes_s(baud=57600, link_bytes_per_s=1200.0) == 1200.0  # a radio bridge
    assert math.isinf(capacity_bytes_s())
    with pytest.raises(ConfigError, match="must be > 0"):
        capacity_bytes_s(link_bytes_per_s=0.0)


def test_57600_baud_to_px4_flies_on_local_position_at_26_hz() -> None:
    # 57600 baud -> 5760 B/s; uplink 60 % = 3456 B/s, downlink PX4's serial data rate, 50 % =
    # 2880 B/s (fly plans PX4 so: autopilot_downlink_share); PX4's floors 257 B/s.
    # Downlink per sample: ODOMETRY 60 + 245 = 305 B -> (2880 - 257) / 305 = 8.6 Hz < 50;
    #   LOCAL_POSITION_NED 60 + 40 = 100 B -> (2880 - 257) / 100 = 26.23 -> 26 Hz (the better).
    # Uplink at 26 Hz: 26 x 51 + 21 = 1347 B/s (room for 67 Hz: not the limit).
    # Downlink at 26 Hz: 257 + 2600 = 2857 B/s; 23 B/s left, shared in order:
    #   EXTENDED_SYS_STATE: (23 + 28) / 14 = 3.6 -> 3 Hz (+14) -> 9 B/s left;
    #   SYS_STATUS (9 + 55) / 55 -> 1 Hz (its floor); BATTERY_STATUS (9 + 33) / 66 < 1 -> 0.5;
    #   ESTIMATOR_STATUS (9 + 54) / 54 -> 1 Hz, STATUSTEXT 1 Hz (their floors); GPS_RAW_INT,
    #   ATTITUDE_TARGET, HIGHRES_IMU, ATTITUDE, ODOMETRY: 9 B/s holds none -> off. 2871 B/s.
    assert autopilot_downlink_share("px4") == 0.5
    assert autopilot_downlink_share("ardupilot") is None
    plan = plan_link(capacity_bytes_s(baud=57600), 50.0, downlink_share=0.5)
    assert plan.budget_bytes_s == pytest.approx(3456.0)
    assert plan.downlink_budget_bytes_s == pytest.approx(2880.0)
    assert plan.setpoint_rate_hz == 26.0
    assert plan.position_msg_id == LPN
    assert plan.stream_rates_hz == {
        AQ: 26.0, LPN: 26.0, HB: 1.0, ESS: 3.0, SYS: 1.0, BAT: 0.5, EST: 1.0, TXT: 1.0, GPS: 0.0,
        AT: 0.0, IMU: 0.0, ATT: 0.0, ODO: 0.0,
    }  # fmt: skip
    assert plan.uplink_bytes_s == pytest.approx(1347.0)
    assert plan.downlink_bytes_s == pytest.approx(2871.0)
    # PX4's defaults the bridge does not read are stopped; none of them is one the plan asks for
    assert M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT in plan.streams_off
    assert not set(plan.streams_off) & set(plan.stream_rates_hz)


def test_57600_baud_at_60_percent_both_ways() -> None:
    # the share alone, both ways: (3456 - 257) / 100 = 31.99 -> 31 Hz; up 31 x 51 + 21 = 1602;
    # down 257 + 3100 = 3357, 99 left: EXTENDED_SYS_STATE 5 Hz (+42) 57; SYS_STATUS
    # 110 <= 57 + 55 -> 2 Hz (+55) 2; BATTERY_STATUS 0.5, ESTIMATOR_STATUS 1, STATUSTEXT 1 (their
    # floors); the rest off. 3357 + 97 = 3454 B/s.
    plan = plan_link(capacity_bytes_s(baud=57600), 50.0)
    assert plan.setpoint_rate_hz == 31.0
    assert plan.stream_rates_hz == {
        AQ: 31.0, LPN: 31.0, HB: 1.0, ESS: 5.0, SYS: 2.0, BAT: 0.5, EST: 1.0, TXT: 1.0, GPS: 0.0,
        AT: 0.0, IMU: 0.0, ATT: 0.0, ODO: 0.0,
    }  # fmt: skip
    assert plan.uplink_bytes_s == pytest.approx(1602.0)
    assert plan.downlink_bytes_s == pytest.approx(3454.0)


def test_57600_baud_to_ardupilot_asks_for_its_ekf_status_report() -> None:
    # ArduPilot's floors 175 B/s: (3456 - 175) / 100 = 32.8 -> 32 Hz; 175 + 3200 = 3375, 81 left:
    #   EXTENDED_SYS_STATE 5 Hz (+42) 39 left; SYS_STATUS (39 + 55) / 55 -> 1; BATTERY_STATUS
    #   66 <= 39 + 33 -> 1 Hz (+33) 6 left; EKF_STATUS_REPORT (6 + 38) / 38 -> 1 Hz (its floor);
    #   the rest off. Total 3375 + 42 + 33 = 3450 B/s. No ESTIMATOR_STATUS: ArduPilot has none.
    plan = plan_link(capacity_bytes_s(baud=57600), 50.0, autopilot="ardupilot")
    assert (plan.setpoint_rate_hz, plan.position_msg_id, plan.autopilot) == (32.0, LPN, "ardupilot")
    assert plan.streams_off == ()  # ArduPilot streams nothing unasked that the plan would stop
    assert plan.stream_rates_hz == {
        AQ: 32.0, LPN: 32.0, HB: 1.0, ESS: 5.0, SYS: 1.0, BAT: 1.0, EKF: 1.0, GPS: 0.0, AT: 0.0,
        IMU: 0.0, ATT: 0.0, ODO: 0.0,
    }  # fmt: skip
    assert plan.downlink_bytes_s == pytest.approx(3450.0)
    assert "EKF_STATUS_REPORT 1 Hz x 38 B" in str(plan)


def test_an_unknown_autopilot_is_planned_for_the_costlier_streams() -> None:
    # floors: PX4 257 B/s (ESTIMATOR_STATUS 54 B, STATUSTEXT 66 B), ArduPilot 175 B/s
    # (EKF_STATUS_REPORT 38 B)
    assert worst_case_autopilot() == "px4"
    assert [w.msg_id for w in streams_for("ardupilot")][4] == EKF
    with pytest.raises(ConfigError, match="no link plan for autopilot 'other'"):
        streams_for("other")


def test_the_streams_the_plan_did_not_ask_for_are_the_ones_to_stop() -> None:
    # what PX4 v1.16's onboard link sent a client that asked for nothing (its defaults), with
    # the answers and announcements beside them: GLOBAL_POSITION_INT 33, ALTITUDE 141, VFR_HUD 74,
    # TIMESYNC 111, PING 4, HOME_POSITION 242 are streams the 57600 plan does not carry;
    # ATTITUDE_QUATERNION 31 and LOCAL_POSITION_NED 32 it flies on, ESTIMATOR_STATUS 230 it asks
    # for, ODOMETRY 331 and HIGHRES_IMU 105 it turned off itself (rate 0 in the plan);
    # HEARTBEAT 0, COMMAND_ACK 77, PARAM_VALUE 22, STATUSTEXT 253, EVENT 410 are no streams.
    plan = plan_link(capacity_bytes_s(baud=57600), 50.0)
    seen = [33, 141, 74, 111, 4, 242, 31, 32, 230, 331, 105, 0, 77, 22, 253, 410, 33]
    assert unasked_streams(seen, plan) == [4, 33, 74, 111, 141, 242]


def test_115200_baud_flies_at_the_asked_50_hz_and_shares_the_rest() -> None:
    # 115200 -> 11520 B/s -> 6912 B/s. ODOMETRY: (6912 - 257) / 305 = 21.8 Hz < 50; LOCAL_POSITION
    # _NED: 66.5 Hz >= 50 -> flies at 50: 257 + 50 x 100 = 5257 B/s, 1655 left, in order:
    #   EXTENDED_SYS_STATE to 5 Hz (+42) 1613; SYS_STATUS 2 Hz (+55) 1558; BATTERY 1 Hz (+33)
    #   1525; ESTIMATOR_STATUS 5 Hz (+4 x 54) 1309; STATUSTEXT 1 Hz (its floor); GPS_RAW_INT
    #   2 Hz (+128) 1181; ATTITUDE_TARGET 10 Hz (+490) 691; HIGHRES_IMU 50 x 75 does not fit:
    #   691 / 75 -> 9 Hz (+675) 16; ATTITUDE 16 / 40 -> off; ODOMETRY off. 6912 - 16 = 6896.
    plan = plan_link(11520.0, 50.0)
    assert (plan.setpoint_rate_hz, plan.position_msg_id) == (50.0, LPN)
    assert plan.stream_rates_hz == {
        AQ: 50.0, LPN: 50.0, HB: 1.0, ESS: 5.0, SYS: 2.0, BAT: 1.0, EST: 5.0, TXT: 1.0, GPS: 2.0,
        AT: 10.0, IMU: 9.0, ATT: 0.0, ODO: 0.0,
    }  # fmt: skip
    assert plan.downlink_bytes_s == pytest.approx(6896.0)
    assert plan.uplink_bytes_s == pytest.approx(50 * 51 + 21)


def test_921600_baud_and_udp_fly_on_odometry_at_the_asked_rate() -> None:
    # 921600 -> 92160 -> 55296 B/s; 100 Hz on ODOMETRY: 257 + 100 x 305 = 30757, then every
    # wish: +3 x 14 + 55 + 33 + 4 x 54 + 0 + 2 x 64 + 10 x 49 + 50 x 75 + 10 x 40 + 10 x 40
    # (LOCAL_POSITION_NED spare) = 30757 + 5514 = 36271.
    for cap in (92160.0, None):
        plan = plan_link(cap, 100.0)
        assert (plan.setpoint_rate_hz, plan.position_msg_id) == (100.0, ODO)
        assert plan.stream_rates_hz == {
            AQ: 100.0, ODO: 100.0, HB: 1.0, ESS: 5.0, SYS: 2.0, BAT: 1.0, EST: 5.0, TXT: 1.0,
            GPS: 2.0, AT: 10.0, IMU: 50.0, ATT: 10.0, LPN: 10.0,
        }  # fmt: skip
        assert plan.downlink_bytes_s == pytest.approx(36271.0)


def test_9600_baud_is_refused_for_its_delay_with_the_minimum_baud() -> None:
    # 9600 -> 960 B/s: one sample's frames down (ATTITUDE_QUATERNION 60 + LOCAL_POSITION_NED 40)
    # and a setpoint up (51) take 151 / 960 = 157 ms, more than the 80 ms margin less the
    # autopilot's 20: no rate will do. The least baud (see the 38400 case): 40950 -> 57600.
    with pytest.raises(ConfigError) as info:
        plan_link(capacity_bytes_s(baud=9600), 50.0)
    msg = str(info.value)
    assert "\n" not in msg
    for part in (
        "960 B/s (9600 baud)",
        "delay margin of 80 ms",
        "20 ms of the autopilot's rate loop",
        "157 ms of this link's frames",
        "no rate will do",
        "at least 40950 baud (the next standard rate: 57600)",
    ):
        assert part in msg, part


def test_38400_baud_carries_20_hz_where_its_delay_needs_25() -> None:
    # 38400 -> 3840 B/s: the frames take 151 / 3840 = 39.3 ms; 80 - 20 - 39.3 = 20.7 ms left for
    # half a period: 1 / (2 x 0.0207) = 24.2 -> 25 Hz; the bytes carry (2304 - 257) / 100 = 20.5
    # -> 20 Hz: refused. The least baud b: 60 - 1510 / b ms left, the rate it needs against
    # (0.06 b - 257) / 100: at 40950, 36.9 ms of frames, 23.1 left -> 21.6 -> 22 Hz, and
    # (2457 - 257) / 100 = 22.0 -> 22 Hz: it fits; at 40949 the bytes carry 21.9994 -> 21.
    assert min_rate_for_delay(3840.0, 100, 51) == 25.0
    with pytest.raises(ConfigError) as info:
        plan_link(3840.0, 50.0)
    msg = str(info.value)
    for part in (
        "39 ms of this link's frames",
        "leaves 21 ms for half a period of the setpoint: at least 25 Hz",
        "the link's bytes carry 20 Hz",
        "at least 40950 baud (the next standard rate: 57600)",
    ):
        assert part in msg, part
    # PX4's downlink (50 %): at 45140 baud, 33.5 ms of frames, 26.6 ms left -> 18.8 -> the 20 Hz
    # floor; (2257 - 257) / 100 = 20.0 -> 20 Hz fits; at 45139, 19.9995 -> 19 does not
    with pytest.raises(ConfigError, match=r"at least 45140 baud"):
        plan_link(3840.0, 50.0, downlink_share=0.5)


def test_the_delay_margin_sets_the_least_rate() -> None:
    # UDP: no link delay, 80 - 20 = 60 ms -> 1 / 0.12 = 8.3 Hz -> the 20 Hz floor; 57600: 151 /
    # 5760 = 26.2 ms, 33.8 ms left -> 14.8 -> 20; a link whose frames take 60 ms or more: none
    assert min_rate_for_delay(math.inf, 100, 51) == 20.0
    assert min_rate_for_delay(5760.0, 100, 51) == 20.0
    assert math.isinf(min_rate_for_delay(151 / 0.061, 100, 51))  # 61 ms of frames
    assert (DELAY_MARGIN_S, AUTOPILOT_EXTRA_DELAY_S, RATE_FLOOR_HZ) == (0.080, 0.020, 20.0)


def test_a_higher_minimum_rate_refuses_where_20_hz_flies() -> None:
    # 57600 carries 31 Hz (above): a law that needs 40 Hz needs 257 + 4000 = 4257 B/s down,
    # 4257 / 0.6 = 7095 B/s -> 70950 baud -> 115200.
    with pytest.raises(ConfigError, match=r"at least 70950 baud \(the next standard rate: 115200"):
        plan_link(5760.0, 50.0, min_rate_hz=40.0)


def test_signing_costs_13_bytes_a_frame() -> None:
    # 57600 signed: per sample 73 + 53 = 126 B; floors 34 + 2 x 27 + 68 + 0.5 x 79 + 67 + 79 =
    # 341.5; (3456 - 341.5) / 126 = 24.7 -> 24 Hz.
    assert plan_link(5760.0, 50.0, signed=True).setpoint_rate_hz == 24.0


def test_a_share_of_100_percent_uses_the_whole_link() -> None:
    # 5760 B/s whole: (5760 - 257) / 100 = 55.0 >= 50: the asked rate.
    assert plan_link(5760.0, 50.0, share=1.0).setpoint_rate_hz == 50.0


@pytest.mark.parametrize(
    ("kw", "why"),
    [
        ({"capacity": 0.0, "rate_hz": 50.0}, "capacity must be > 0"),
        ({"capacity": 5760.0, "rate_hz": 50.0, "share": 0.0}, "share must be in"),
        ({"capacity": 5760.0, "rate_hz": 10.0}, r"need rate_hz >= 20 Hz"),
        ({"capacity": 5760.0, "rate_hz": 10.0, "min_rate_hz": 20.0}, "min_rate_hz <= rate_hz"),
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
    assert lines[1].startswith("uplink   1602 of 3456 B/s: SET_ATTITUDE_TARGET 31 Hz x 51 B")
    assert lines[2].startswith("downlink 3454 of 3456 B/s: ATTITUDE_QUATERNION 31 Hz x 60 B")
    assert "HIGHRES_IMU 0 Hz (off)" in lines[2]
    assert lines[2].endswith("; 43 of px4's default streams off")
    px4 = str(plan_link(5760.0, 50.0, downlink_share=0.5)).splitlines()
    assert px4[0].endswith("(downlink 50% = 2880 B/s: px4's serial data rate)")
    assert px4[2].startswith("downlink 2871 of 2880 B/s")


@given(
    cap=st.floats(2000.0, 200_000.0),
    rate_hz=st.floats(20.0, 200.0),
    share=st.floats(0.3, 1.0),
    signed=st.booleans(),
    autopilot=st.sampled_from(["px4", "ardupilot"]),
    down=st.sampled_from([None, 0.3, 0.5]),
)
def test_every_plan_stays_within_its_share_each_way(
    cap: float, rate_hz: float, share: float, signed: bool, autopilot: str, down: float | None
) -> None:
    streams = streams_for(autopilot)
    down_share = share if down is None else down
    try:
        plan = plan_link(
            cap, rate_hz, share=share, signed=signed, autopilot=autopilot, downlink_share=down
        )
    except ConfigError:
        # refused: then on every position stream the rate its delay needs (the hand-worked
        # min_rate_for_delay), with the floors, is over one of the directions' shares
        floors = sum(s.floor_hz * frame_bytes(s.msg_id, signed) for s in streams)
        sp_b = frame_bytes(SP, signed)
        for p in POSITION_STREAMS:
            sample_b = frame_bytes(AQ, signed) + frame_bytes(p, signed)
            least = min_rate_for_delay(cap, sample_b, sp_b)
            need = floors + least * sample_b
            up_need = least * sp_b + frame_bytes(HB, signed)
            assert least > rate_hz or need > down_share * cap or up_need > share * cap
        return
    # recount the bytes from the plan's rates and sizes counted on the wire
    down = sum(hz * frame_bytes(i, signed) for i, hz in plan.stream_rates_hz.items())
    up = plan.setpoint_rate_hz * frame_bytes(SP, signed) + frame_bytes(HB, signed)
    assert down == pytest.approx(plan.downlink_bytes_s)
    assert up == pytest.approx(plan.uplink_bytes_s)
    assert down <= down_share * cap + 1e-6
    assert up <= share * cap + 1e-6
    assert 20.0 <= plan.setpoint_rate_hz <= rate_hz
    flown = frame_bytes(AQ, signed) + frame_bytes(plan.position_msg_id, signed)
    assert plan.setpoint_rate_hz >= min_rate_for_delay(cap, flown, frame_bytes(SP, signed))
    # the law flies on telemetry at the setpoint rate
    assert plan.stream_rates_hz[AQ] == plan.setpoint_rate_hz
    assert plan.stream_rates_hz[plan.position_msg_id] == plan.setpoint_rate_hz
    for s in streams:
        assert s.floor_hz <= plan.stream_rates_hz[s.msg_id] <= s.wish_hz
