"""Lockstep's bookkeeping of the mock's turnaround (answer taken -> next sample sent), on a
scripted wall clock: the hand-worked intervals, and nothing for a sample no answer preceded."""

from __future__ import annotations

import collections

import pytest

from sitl_mock import clock
from sitl_mock.clock import LockstepState, Take


def test_turnaround_is_answer_to_next_sample(monkeypatch: pytest.MonkeyPatch) -> None:
    wall = iter([10.0, 10.004, 10.0045, 10.010, 10.0112, 10.020])
    monkeypatch.setattr(clock.time, "monotonic", lambda: next(wall))
    ls, counters = LockstepState(engaged=True), collections.Counter[str]()
    ls.sample_sent(100, offboard=True)  # 10.0: the first sample, no answer before it
    assert not ls.turnaround_s
    assert ls.take(100, 100, counters) == Take.APPLY  # answered at 10.004
    ls.sample_sent(110, offboard=True)  # 10.0045: 0.5 ms after the answer
    assert ls.take(110, 110, counters) == Take.APPLY  # 10.010
    ls.sample_sent(120, offboard=True)  # 10.0112: 1.2 ms
    # differences of the scripted wall times near 10 s: float64 rounding (ulp 1.8e-15 s; 8e-16
    # seen), against intervals of 0.5 ms and more
    assert list(ls.turnaround_s) == pytest.approx([0.0005, 0.0012], abs=1e-9)
    assert list(ls.answer_latency_s) == pytest.approx([0.004, 0.0055], abs=1e-9)
    # the same in ms (7.6e-13 seen): a wrong percentile is 0.7 ms off
    assert ls.turnaround_percentile_ms(0.0) == pytest.approx(0.5, abs=1e-6)
    assert ls.turnaround_percentile_ms(0.99) == pytest.approx(1.2, abs=1e-6)


def test_a_repeat_or_a_miss_adds_no_turnaround(monkeypatch: pytest.MonkeyPatch) -> None:
    wall = iter([1.0, 1.5, 2.0])
    monkeypatch.setattr(clock.time, "monotonic", lambda: next(wall))
    ls, counters = LockstepState(engaged=True), collections.Counter[str]()
    ls.sample_sent(100, offboard=True)  # 1.0
    assert ls.take(90, 100, counters) == Take.IGNORE  # an old stamp: not an answer
    ls.sample_sent(110, offboard=True)  # 1.5 (as after a miss): no answer came
    assert not ls.turnaround_s and counters["lockstep_ignored"] == 1
    assert ls.turnaround_percentile_ms(0.5) != ls.turnaround_percentile_ms(0.5)  # NaN
