"""Who controls the vehicle (vt_offboard.authority), stop requests (vt_offboard.stop), the
ATTITUDE_TARGET echo (bridge.SetpointEcho) and the bounds of every numeric setting: socket-free
tables, each outcome written down by hand from the rules of issue 19 and 24."""

from __future__ import annotations

import dataclasses
import math
import signal

import pytest

from vt_offboard import config
from vt_offboard.authority import RULES, Control, Event, SetpointEcho, Stream, step
from vt_offboard.cli import EXIT_CONFIG, main
from vt_offboard.pilot import AttitudeTarget
from vt_offboard.stop import FORCE_WINDOW_S, StopRequest, handling_stop_signals

C, E = Control, Event


def test_every_state_and_event_has_one_written_outcome() -> None:
    assert set(RULES) == {(c, e) for c in Control for e in Event}


@pytest.mark.parametrize(
    ("state", "event", "after"),
    [
        # someone else's mode change, disarm or setpoints while we fly: theirs
        (C.OURS, E.OTHER_MODE, C.TAKEN_OVER),
        (C.OURS, E.DISARMED, C.TAKEN_OVER),
        (C.OURS, E.OTHER_CONTROLLER, C.TAKEN_OVER),
        (C.OURS, E.HANDOVER_CONFIRMED, C.TAKEN_OVER),  # a land we never asked for
        # our own end: the hand-over, confirmed by the autopilot
        (C.OURS, E.WE_END, C.HANDING_OVER),
        (C.HANDING_OVER, E.HANDOVER_CONFIRMED, C.HANDED_OVER),
        (C.HANDING_OVER, E.DISARMED, C.HANDED_OVER),
        (C.HANDING_OVER, E.WE_END, C.HANDING_OVER),  # a second Ctrl-C: noted
        # a pilot's mode during our hand-over stands
        (C.HANDING_OVER, E.OTHER_MODE, C.TAKEN_OVER),
        # set-up: a stop is the end, nothing commanded; only our entry makes it ours
        (C.SETUP, E.WE_END, C.HANDED_OVER),
        (C.SETUP, E.OTHER_MODE, C.SETUP),
        (C.SETUP, E.ENTERED, C.OURS),
    ],
)
def test_the_rules_of_issue_19(state: Control, event: Event, after: Control) -> None:
    assert step(state, event).next is after


def test_once_taken_over_nothing_is_ever_sent_or_commanded_again() -> None:
    """From TAKEN_OVER (and HANDED_OVER) no sequence of events reaches a state that streams or
    commands: a walk of every path (the states reachable from them)."""
    for start in (C.TAKEN_OVER, C.HANDED_OVER):
        seen, todo = {start}, [start]
        while todo:
            s = todo.pop()
            for e in Event:
                n = step(s, e).next
                if n not in seen:
                    seen.add(n)
                    todo.append(n)
        assert seen == {start}
        assert start.stream is Stream.NOTHING and not start.may_command


def test_what_each_state_sends() -> None:
    assert C.OURS.stream is Stream.LAW and not C.OURS.may_command
    assert C.HANDING_OVER.stream is Stream.SAFE and C.HANDING_OVER.may_command
    assert C.SETUP.stream is Stream.PRESTREAM and C.SETUP.may_command


def test_three_stop_requests_within_the_window_force_the_exit() -> None:
    s = StopRequest()
    assert not s.requested and s.reason == ""
    s.record("SIGINT", 10.0)
    assert s.requested and not s.forced
    assert s.reason == "stopped by SIGINT (Ctrl-C)"
    s.record("SIGINT", 10.5)
    assert not s.forced
    s.record("SIGTERM", 10.0 + FORCE_WINDOW_S)  # the third, just inside the window
    assert s.forced
    s.cancel_backstop()


def test_three_stop_requests_spread_out_do_not_force() -> None:
    s = StopRequest()
    for t in (0.0, 1.5, 3.0):  # 3 s from first to third
        s.record("SIGINT", t)
    assert s.count == 3 and not s.forced


def test_the_handler_records_and_raises_nothing() -> None:
    s = StopRequest()
    # what was there before (the default, or SIG_IGN in a background job of a shell)
    before = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGHUP)}
    with handling_stop_signals(s):
        signal.raise_signal(signal.SIGHUP)  # the default action would end the process
        signal.raise_signal(signal.SIGINT)  # the default would raise KeyboardInterrupt
    assert s.names == ["SIGHUP", "SIGINT"]
    assert {sig: signal.getsignal(sig) for sig in before} == before  # restored


def _rates(r: tuple[float, float, float]) -> AttitudeTarget:
    return AttitudeTarget.rates(r, 0.5)


def _f32(x: float) -> float:
    import struct

    return float(struct.unpack("<f", struct.pack("<f", x))[0])


def test_the_echo_matches_our_rates_through_float32_and_trips_on_others() -> None:
    echo = SetpointEcho()
    t = 100.0
    for k in range(5):  # ours, echoed as float32 (PX4: type_mask 0, thrust stale)
        r = (0.1 + k * 0.01, -0.2, 0.3)
        echo.sent(t, _rates(r))
        t += 0.3
        assert not echo.report(t, 0, (_f32(r[0]), _f32(r[1]), _f32(r[2])), 0.001)
    assert echo.matches == 5
    assert not echo.report(t + 0.01, 0, (0.9, 0.9, 0.9), 0.5)  # one stranger: not yet
    assert echo.report(t + 0.02, 0, (0.8, 0.8, 0.8), 0.5)  # two in the window: another


def test_the_echo_is_inert_until_the_autopilot_has_shown_it_echoes() -> None:
    echo = SetpointEcho()
    echo.sent(0.0, _rates((0.1, 0.2, 0.3)))
    for k in range(10):  # an autopilot that reports something else altogether
        assert not echo.report(0.3 + 0.01 * k, 0, (5.0, 5.0, 5.0), 0.0)


def test_the_echo_ignores_reports_while_we_send_attitude_and_just_after() -> None:
    echo = SetpointEcho()
    for k in range(4):
        echo.sent(float(k), _rates((0.1, 0.0, 0.0)))
        echo.report(k + 0.25, 0, (_f32(0.1), 0.0, 0.0), 0.5)
    echo.sent(10.0, AttitudeTarget.level(0.0, 0.5))  # a fallback: PX4 reports its own rates
    assert not echo.report(10.05, 0, (1.0, 1.0, 1.0), 0.5)
    echo.sent(11.0, _rates((0.2, 0.0, 0.0)))  # rates again: the old report may still come
    assert not echo.report(11.05, 0, (1.0, 1.0, 1.0), 0.5)
    assert not echo.report(11.10, 0, (1.0, 1.0, 1.0), 0.5)


def _numeric_settings() -> list[tuple[str, str, config.Meta]]:
    out = []
    for cmd in (config.SimulateCommand, config.FlyCommand, config.DemoCommand):
        for f in dataclasses.fields(cmd):
            grp = f.default_factory()  # type: ignore[misc]
            for g in dataclasses.fields(grp):
                m = g.metadata.get("setting")
                t = str(g.type)
                if m and ("float" in t or "int" in t):
                    out.append((type(grp).__name__, g.name, m))
    return out


def test_every_numeric_setting_is_bounded_on_both_sides() -> None:
    """Huge finite values must be refused where they are declared (exit 2), not overflow
    after the bridge has connected (issue 19, item 5)."""
    unbounded = [
        (grp, name)
        for grp, name, m in _numeric_settings()
        if (m.low is None or m.high is None or math.isinf(m.high)) and name != "eps"
    ]
    assert unbounded == []


@pytest.mark.parametrize(
    "option",
    ["--gravity", "--takeoff-s", "--ramp-s", "--disturbance-bw", "--heartbeat-wait-s"],
)
def test_huge_values_are_exit_2_before_anything_connects(
    option: str, capsys: pytest.CaptureFixture[str]
) -> None:
    # port 9 (discard): were anything to connect, nothing would answer; exit 2 comes first
    rc = main(["fly", "--connect", "udpout:127.0.0.1:9", option, "1e308"])
    assert rc == EXIT_CONFIG
    err = capsys.readouterr().err
    assert option in err and "Traceback" not in err


def test_the_echo_is_not_judged_on_what_came_before_it_was_armed() -> None:
    """ArduCopter on the ground after arming reports its own target (rates ~1e-5) for seconds
    before it follows ours: those reports must not count once the echo is armed."""
    echo = SetpointEcho()
    t = 0.0
    for k in range(25):  # ours go out; the autopilot reports its own
        echo.sent(t, _rates((0.1 + k / 1000, 0.0, 0.0)))
        t += 0.1
        assert not echo.report(t, 0, (1e-5, 0.0, 0.0), 0.0)
    for k in range(10):  # it follows ours from now on
        r = (0.2 + k / 1000, 0.0, 0.0)
        echo.sent(t, _rates(r))
        t += 0.1
        assert not echo.report(t, 0, (_f32(r[0]), 0.0, 0.0), 0.5)
