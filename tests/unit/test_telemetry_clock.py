"""The autopilot's clock as the bridge sees it: heartbeat age and lockstep time, by hand.

Messages go through pymavlink's codec; wall times are handed in, so every case is exact.
"""

from __future__ import annotations

import math
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink

from vt_offboard.mavlink.telemetry import Telemetry

_TX = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)


def _rx(msg: Any) -> Any:
    out = mavlink.MAVLink(None).parse_buffer(msg.pack(_TX))
    assert out is not None and len(out) == 1
    return out[0]


def _att(t_ms: int) -> Any:
    return _rx(_TX.attitude_quaternion_encode(t_ms, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))


def _pos(t_ms: int) -> Any:
    return _rx(_TX.local_position_ned_encode(t_ms, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0))


def _hb() -> Any:
    return _rx(_TX.heartbeat_encode(2, 12, 0, 0, 4))


def test_a_burst_of_late_packets_does_not_fake_a_lost_heartbeat() -> None:
    tel = Telemetry(1, 1)
    # 2 s of telemetry at 2x real time: 100 ms of autopilot time every 50 ms of wall time
    for k in range(41):
        tel.update(_att(1000 + 100 * k), 10.0 + 0.05 * k)
    assert 1.5 < tel.clock.rate <= 2.0  # the estimate converges on 2 from its start at 1
    # 10 s of autopilot time flushed in 0.1 s of wall time (a stall upstream), then one more
    for k in range(1, 101):
        tel.update(_att(5000 + 100 * k), 12.0 + 0.001 * k)
    tel.update(_att(15100), 12.26)
    tel.update(_hb(), 12.26)  # the HEARTBEAT arrives at autopilot time 15.1 s
    assert tel.clock.rate > 5.0  # the speed estimate is now far off (2 is true)
    # telemetry flows on at 2x for 0.6 s of wall time: 1.2 s of the autopilot's time
    for k in range(1, 13):
        tel.update(_att(15100 + 100 * k), 12.26 + 0.05 * k)
    age = tel.heartbeat_age_s(12.86)
    assert age == pytest.approx(1.2, abs=1e-9)  # 16.3 − 15.1, from the stamps
    # wall age × the inflated speed: what the old rule read as over 3 s, a lost link
    assert (12.86 - 12.26) * tel.clock.rate > 3.0


def test_lockstep_time_is_the_latest_attitude_sample_never_the_wall_clock() -> None:
    tel = Telemetry(1, 1, lockstep=True)
    tel.update(_att(2000), 100.0)
    tel.update(_pos(2010), 100.001)  # the next instant's position arrived before its sample
    assert tel.clock.now(100.5) == 2.0  # not 2.01, not 2.0 + 0.5 × rate
    tel.update(_att(2010), 100.6)
    assert tel.clock.now(100.6) == pytest.approx(2.01, abs=1e-12)
    # silent for longer than the guard (1 s of wall time): the clock extrapolates again
    assert tel.clock.now(101.7) > 2.01


def test_lockstep_heartbeat_age_counts_wall_silence_when_the_clock_stands_still() -> None:
    tel = Telemetry(1, 1, lockstep=True)
    tel.update(_att(2000), 100.0)
    tel.update(_hb(), 100.0)
    assert tel.heartbeat_age_s(100.5) == pytest.approx(0.0, abs=1e-12)  # waiting for us: fine
    assert tel.heartbeat_age_s(104.0) >= 4.0 - 1e-9  # nothing at all for 4 s of wall time
    assert math.isinf(Telemetry(1, 1).heartbeat_age_s(0.0))


def test_one_sample_from_the_past_is_refused_and_forgets_nothing() -> None:
    """A stray (or forged) datagram from the autopilot's address with an old clock, amid its
    real stream, is no reboot: the estimate and the clock stay."""
    tel = Telemetry(1, 1)
    for k in range(50):  # 5 s at 10 Hz (autopilot time 10.0 .. 14.9 s)
        tel.update(_att(10_000 + 100 * k), 1.0 + 0.1 * k)
        tel.update(_pos(10_000 + 100 * k), 1.0 + 0.1 * k)
    assert tel.update(_att(2_000), 6.0) is None  # 13 s in the past
    assert tel.update(_att(15_000), 6.01) == "ATTITUDE_QUATERNION"  # the real stream goes on
    assert tel.reboots == 0
    assert tel.est.t_att_s == pytest.approx(15.0) and tel.est.t_pos_s == pytest.approx(14.9)
    # a burst of them, shorter than REBOOT_CONFIRM_S, between two real samples: still none
    for i in range(20):
        tel.update(_att(2_000 + i), 6.02 + 0.001 * i)
    assert tel.update(_att(15_100), 6.05) == "ATTITUDE_QUATERNION"
    assert tel.reboots == 0


def test_a_reboot_is_believed_once_the_clock_stays_back() -> None:
    from vt_offboard.mavlink.telemetry import REBOOT_CONFIRM_S

    tel = Telemetry(1, 1)
    for k in range(50):
        tel.update(_att(10_000 + 100 * k), 1.0 + 0.1 * k)
    # the autopilot reboots: silence, then only its new clock, from 0.5 s
    kinds = [tel.update(_att(500 + 10 * i), 10.0 + 0.01 * i) for i in range(20)]
    first = next(i for i, k in enumerate(kinds) if k is not None)
    assert tel.reboots == 1
    assert 0.01 * first == pytest.approx(REBOOT_CONFIRM_S, abs=0.011)  # believed after the wait
    assert all(k == "ATTITUDE_QUATERNION" for k in kinds[first:])
    assert tel.est.t_att_s == pytest.approx(0.5 + 0.01 * 19)
    assert not tel.est.has_position  # everything of the old boot was forgotten
