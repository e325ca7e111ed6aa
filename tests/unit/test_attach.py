"""The steps ``fly`` and ``shadow`` share on a live autopilot (:mod:`vt_offboard.attach`), on
hand-worked cases: the hover thrust's sources and fallback, the clamp, the timer's next cycle, the
two ends of a link, the wait for an estimate in the autopilot's time."""

from __future__ import annotations

import logging
from types import SimpleNamespace
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink

from vt_offboard.attach import (
    REBOOTED,
    clamp_hover,
    estimate_streams,
    link_ended,
    next_cycle_due,
    read_hover_thrust,
    wait_estimate,
)

LOG = logging.getLogger("test_attach")


class ParamSession:
    """A session whose only parameter is ``value`` under any name; the names read are kept."""

    def __init__(self, value: float | None) -> None:
        self.value = value
        self.read: list[str] = []

    def read_param(self, name: str) -> float | None:
        self.read.append(name)
        return self.value


def test_the_hover_thrust_given_is_taken_without_reading_a_parameter() -> None:
    s = ParamSession(0.3)
    assert read_hover_thrust(s, "px4", 0.42, LOG) == 0.42  # type: ignore[arg-type]
    assert s.read == []


@pytest.mark.parametrize(
    ("kind", "name"), [("px4", "MPC_THR_HOVER"), ("ardupilot", "MOT_THST_HOVER")]
)
def test_the_hover_thrust_is_each_autopilots_parameter(kind: str, name: str) -> None:
    s = ParamSession(0.31)
    assert read_hover_thrust(s, kind, None, LOG) == 0.31  # type: ignore[arg-type]
    assert s.read == [name]


@pytest.mark.parametrize("value", [None, 0.05, 0.95, 0.99])
def test_an_unusable_hover_parameter_starts_at_one_half_and_says_so(
    value: float | None, caplog: pytest.LogCaptureFixture
) -> None:
    with caplog.at_level(logging.WARNING, logger="test_attach"):
        assert read_hover_thrust(ParamSession(value), "px4", None, LOG) == 0.5  # type: ignore[arg-type]
    assert [r.name for r in caplog.records] == ["test_attach"]
    assert "no usable MPC_THR_HOVER" in caplog.records[0].getMessage()


def test_the_hover_thrust_is_clamped_to_the_bounds() -> None:
    assert clamp_hover(0.9, (0.1, 0.8)) == 0.8
    assert clamp_hover(0.05, (0.1, 0.8)) == 0.1
    assert clamp_hover(0.5, (0.1, 0.8)) == 0.5


def test_the_estimate_streams_run_at_the_loop_rate_but_the_imu_and_landed_state() -> None:
    rates = dict(estimate_streams(80.0))
    assert rates == {
        mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 80.0,
        mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 80.0,
        mavlink.MAVLINK_MSG_ID_ODOMETRY: 80.0,
        mavlink.MAVLINK_MSG_ID_HIGHRES_IMU: 50.0,
        mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0,
    }


def test_the_timer_waits_a_period_after_itself_and_1_2_after_a_sample() -> None:
    assert next_cycle_due(10.0, False, 100.0) == pytest.approx(10.010, abs=1e-12)
    assert next_cycle_due(10.0, True, 100.0) == pytest.approx(10.012, abs=1e-12)


def _telem(reboots: int, age_s: float) -> Any:
    return SimpleNamespace(reboots=reboots, link_age_s=lambda _wall: age_s)


def test_a_link_ends_by_a_reboot_first_then_by_silence() -> None:
    assert link_ended(_telem(1, 0.1), 1, 0.0, 3.0) == ""
    assert link_ended(_telem(1, 3.5), 1, 0.0, 3.0) == (
        "nothing from the autopilot for 3 s: link lost"
    )
    assert link_ended(_telem(2, 3.5), 1, 0.0, 3.0) == REBOOTED
    assert link_ended(_telem(1, 3.0), 1, 0.0, 3.0) == ""  # at the timeout: not yet


class ClockSession:
    """A session whose autopilot clock advances 0.1 s a pass; the estimate is whole from pass
    ``whole_at`` on (never with None)."""

    def __init__(self, whole_at: int | None) -> None:
        self.passes = 0
        self.whole_at = whole_at
        est = SimpleNamespace(has_position=False, has_attitude=False)
        self.telem = SimpleNamespace(est=est, clock=SimpleNamespace(t_last_s=None))

    def spin(self) -> None:
        self.passes += 1
        self.telem.clock.t_last_s = 100.0 + 0.1 * self.passes
        whole = self.whole_at is not None and self.passes >= self.whole_at
        self.telem.est.has_position = self.telem.est.has_attitude = whole


def test_the_estimate_wait_ends_when_whole_or_after_its_time_in_the_autopilots_clock() -> None:
    s = ClockSession(whole_at=7)
    assert wait_estimate(s, 5.0, s.spin)  # type: ignore[arg-type]
    assert s.passes == 7
    never = ClockSession(whole_at=None)
    assert not wait_estimate(never, 1.0, never.spin)  # type: ignore[arg-type]
    # the clock starts at the first pass's 100.1 s; 1 s of it has passed at pass 11 (101.1 s)
    assert never.passes == 11
