"""The mock's stream schedule (:class:`sitl_mock.streams.StreamTable`) walked step by step at
400 Hz, without sockets: a stream keeps the average rate asked although it goes on the 5 ms
grain (the hand-worked grain sequences below), a whole-grain period goes exactly every period,
a stream behind does not burst, and lockstep's rephase puts every stream in phase with its
step."""

from __future__ import annotations

import itertools
import math
from fractions import Fraction

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.clock import StepGrid
from sitl_mock.streams import HEARTBEAT, StreamTable

LPOS = mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED  # any stream but the sample (due() returns it)
GRID = StepGrid(400.0)  # 2.5 ms steps; whole milliseconds (the grain) every 2nd: 5 ms


def _walk(table: StreamTable, ticks: range, msg_id: int = LPOS) -> list[int]:
    """The ``time_boot_ms`` of every ``msg_id`` sent over ``ticks``, walked as the endpoint
    does (a step before ``soonest`` is not asked: the quiet step's one comparison)."""
    sent = []
    for tick in ticks:
        before = table.soonest
        due, sample = table.due(tick, muted=False)
        # the fast path is right: a step before `soonest` has nothing due, one at it something
        assert bool(due or sample) == (tick >= before)
        if msg_id in due:
            sent.append(GRID.t_ms(tick))
    return sent


def test_30_hz_keeps_30_hz_on_average_at_30_or_35_ms() -> None:
    table = StreamTable(GRID, {}, {LPOS: 30.0})
    n_s = 20
    sent = _walk(table, range(n_s * 400))
    # by hand: due at k × 33.33 ms (0, 33.3, 66.7, 100, ...), each on the first 5 ms grain at
    # or after it: 0, 35, 70, 100, 135, 170, 200 ms: gaps 35, 35, 30, repeating (mean 33.33 ms)
    assert sent[:7] == [0, 35, 70, 100, 135, 170, 200]
    assert {b - a for a, b in itertools.pairwise(sent)} == {30, 35}
    # 30 per second, one more or less where the window's ends cut (the 35 ms of rounding the old
    # schedule flew gave 28.57 per second: 572 here, not 600 ± 1)
    assert abs(len(sent) - 30 * n_s) <= 1


@pytest.mark.parametrize(("rate_hz", "period_ms"), [(100.0, 10), (50.0, 20), (20.0, 50)])
def test_a_whole_grain_period_goes_exactly_every_period(rate_hz: float, period_ms: int) -> None:
    table = StreamTable(GRID, {}, {LPOS: rate_hz})
    sent = _walk(table, range(10 * 400))
    # every period_ms exactly, from 0 (lockstep answers the 100 Hz sample at exactly every 10 ms)
    assert sent == list(range(0, 10_000, period_ms))


def test_set_message_interval_off_the_grain_keeps_its_rate() -> None:
    table = StreamTable(GRID, {}, {LPOS: 50.0})
    # 80 Hz: 12.5 ms, two and a half grains
    assert table.set_interval(LPOS, 12_500.0, 999) == (mavlink.MAV_RESULT_ACCEPTED, "")
    sent = _walk(table, range(1000, 1000 + 10 * 400))
    # the next grain at once (step 1000: 2500 ms), then due every 12.5 ms: 2512.5 → 2515,
    # 2525, 2537.5 → 2540, 2550: gaps 15, 10 alternating (mean 12.5 ms)
    assert sent[:5] == [2500, 2515, 2525, 2540, 2550]
    assert {b - a for a, b in itertools.pairwise(sent)} == {10, 15}
    assert abs(len(sent) - 80 * 10) <= 1


def test_a_stream_faster_than_two_grains_keeps_its_rate() -> None:
    """160 Hz: 6.25 ms, one and a quarter grains. Due at 0, 6.25, 12.5, 18.75, 25 ms → sent at
    0, 10, 15, 20, 25 ms: the grain delays a message by up to 3.75 ms, over half its period, and
    that is no stream behind (PX4's reset beyond 1.5 intervals would halve the rate here, on a
    grain PX4 does not have): 160 per second on average."""
    table = StreamTable(GRID, {}, {LPOS: 160.0})
    sent = _walk(table, range(10 * 400))
    assert sent[:5] == [0, 10, 15, 20, 25]
    assert abs(len(sent) - 160 * 10) <= 1


def test_a_stream_behind_does_not_burst() -> None:
    table = StreamTable(GRID, {}, {LPOS: 30.0})
    assert _walk(table, range(41)) == [0, 35, 70, 100]  # due next at 133.3 ms (step 53.3)
    # Steps 41..799 not walked: at step 800 (2000 ms) the stream is 56 periods behind. It goes
    # then and starts again from there (PX4's rule beyond 1.5 intervals): due 2000 + 33.3 =
    # 2033.3 → 2035, 2066.7 → 2070, 2100 → 2100 (not once more on the next grain).
    sent = []
    for tick in range(800, 843):
        due, _ = table.due(tick, muted=False)
        if LPOS in due:
            sent.append(GRID.t_ms(tick))
    # what it missed (56 messages) is not sent: 4 in these 105 ms
    assert sent == [2000, 2035, 2070, 2100]


def test_rephase_puts_streams_in_phase_with_the_lockstep_step() -> None:
    sample = mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION
    table = StreamTable(GRID, {}, {LPOS: 30.0, sample: 100.0})
    _walk(table, range(1005))
    # engaged at the sample of step 1002 (2505 ms), now step 1004 (2510 ms); before, both
    # streams were in phase with step 0 (the sample next at 2520 ms, the 30 Hz one at 2535)
    table.rephase(1002, 1004)
    # the 100 Hz sample: due at 2505 + 10 k ms after 2510 ms: 2515, 2525, ...; the 30 Hz
    # stream: due at 2505 + 33.3 k ms: 2538.3 → 2540, 2571.7 → 2575, 2605 → 2605
    lpos, samples = [], []
    for tick in range(1005, 1045):
        due, emit_sample = table.due(tick, muted=False)
        if LPOS in due:
            lpos.append(GRID.t_ms(tick))
        if emit_sample:
            samples.append(GRID.t_ms(tick))
    assert samples == list(range(2515, 2606, 10))
    assert lpos == [2540, 2575, 2605]


def test_heartbeat_a_period_after_a_mode_change_and_reset_sends_all_at_once() -> None:
    table = StreamTable(GRID, {}, {HEARTBEAT: 1.0, LPOS: 30.0})
    _walk(table, range(101))
    table.heartbeat_sent(101)  # a mode change's heartbeat at step 101 (252.5 ms)
    # the next 1 s later, 1252.5 ms, on the grain at or after it: 1255 ms (step 502)
    assert _walk(table, range(102, 900), HEARTBEAT) == [1255]
    table.reset()  # a boot: step 0 again, every stream at once
    assert sorted(table.due(0, muted=False)[0]) == sorted([HEARTBEAT, LPOS])


def test_periods_in_steps_exactly_and_at_least_a_grain() -> None:
    # by hand at 400 Hz: 400 / 30 steps; 1e6 / 26 µs as COMMAND_LONG's float32 carries it,
    # 38461.539, in whole µs (PX4's int): 38461 µs × 400 / 1e6 = 38461 / 2500 steps
    assert GRID.period_of_hz(30.0) == Fraction(40, 3)
    assert GRID.period_of_us(float(np.float32(1e6 / 26))) == Fraction(38_461, 2_500)
    # faster than the grain, or infinitely fast: every grain (2 steps, 5 ms)
    assert GRID.period_of_hz(1000.0) == GRID.period_of_hz(math.inf) == 2
    assert GRID.period_of_us(0.1) == 2
