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


def _slewing_autopilot(
    commands: list[tuple[float, tuple[float, float, float]]],
    accel_radss: tuple[float, float, float],
    until_s: float,
    report_period_s: float = 0.1003,
    loop_hz: float = 400.0,
    delay_s: float = 0.0,
) -> list[tuple[float, tuple[float, float, float]]]:
    """ArduCopter's input shaping, written from its rule (``AC_AttitudeControl::
    input_shaping_ang_vel``): each ``1/loop_hz`` step, per axis, the target moves towards the
    newest command received by at most ``accel · dt``; reported as float32 every
    ``report_period_s`` (10 Hz, a period no command's shares, so the reports sample every phase
    of a slew). ``commands``: (time sent, rates), in order, received ``delay_s`` later, and each
    report reaches us 2 ms after it is made. Returns (report time, rates)."""
    dt = 1.0 / loop_hz
    target = [0.0, 0.0, 0.0]
    out: list[tuple[float, tuple[float, float, float]]] = []
    k, step, next_report = 0, 0, report_period_s
    while (t := step * dt) < until_s:
        while k + 1 < len(commands) and commands[k + 1][0] + delay_s <= t:
            k += 1
        want = commands[k][1]
        for i in range(3):
            d = accel_radss[i] * dt
            target[i] = _f32(target[i] + max(-d, min(d, want[i] - target[i])))
        if t >= next_report:
            out.append((t + 0.002, (target[0], target[1], target[2])))  # 2 ms to reach us
            next_report += report_period_s
        step += 1
    return out


def _ours(t_s: float, pitch_step: float = 0.0) -> tuple[float, float, float]:
    """A route's rate commands (rad/s) at ``t_s``, pitch ``pitch_step`` off its course; each
    axis crosses zero (so a controller's zeros can lie between two of them)."""
    return (
        _f32(0.05 * math.sin(1.3 * t_s)),
        _f32(0.1 * math.cos(0.9 * t_s) + pitch_step),
        _f32(0.002 * math.sin(0.7 * t_s)),
    )


def _route(outliers: bool) -> list[tuple[float, tuple[float, float, float]]]:
    """50 Hz commands for 20 s, every fourth a step of 0.06 rad/s in pitch; with ``outliers``
    that step comes 5 ms before a command of 0.045 (the bridge's pattern on ArduCopter when a
    sample came late, its tlogs: a cycle on the old sample, then the fresh one)."""
    sent: list[tuple[float, tuple[float, float, float]]] = []
    for k in range(1000):
        t = k * 0.02
        if k % 4 != 3:
            sent.append((t, _ours(t)))
        elif outliers:
            sent += [(t - 0.005, _ours(t - 0.005, 0.06)), (t, _ours(t, 0.045))]
        else:
            sent.append((t, _ours(t, 0.06)))
    return sent


def _feed(
    echo: SetpointEcho,
    sent: list[tuple[float, tuple[float, float, float]]],
    reports: list[tuple[float, tuple[float, float, float]]],
) -> list[float]:
    """Both streams to ``echo`` in time order; the report times it tripped on."""
    events = [(t, 0, r) for t, r in sent] + [(t, 1, r) for t, r in reports]
    tripped = []
    for t, kind, r in sorted(events, key=lambda e: (e[0], e[1])):
        if kind == 0:
            echo.sent(t, _rates(r))
        elif echo.report(t, 0, r, 0.5):
            tripped.append(t)
    return tripped


def _mid_slew(
    reports: list[tuple[float, tuple[float, float, float]]],
    sent: list[tuple[float, tuple[float, float, float]]],
) -> int:
    """Reports equal to no command (the shaper was between commands)."""
    ours = {c for _, c in sent}
    return sum(r not in ours for _, r in reports)


def test_an_autopilot_slewing_its_target_to_our_commands_is_following_ours() -> None:
    """ArduCopter at ATC_ACCEL_R/P_MAX 36000 cdeg/s² (6.28 rad/s², 15.7 mrad/s a step), yaw
    27000: a pitch step of 0.06 rad/s takes 4 of its steps, so some reports sit between two
    commands of ours; our commands reach it 8 ms after we sent them (the newest are still on
    the way when it reports). 20 s of reports: none is another controller's."""
    sent = _route(outliers=False)
    reports = _slewing_autopilot(sent, (6.283, 6.283, 4.712), 20.0, delay_s=0.008)
    assert _mid_slew(reports, sent) >= 10  # the case is exercised
    assert _feed(SetpointEcho(slew=True), sent, reports) == []
    # the exact rule (PX4's, and the bridge's before) takes this for another controller
    assert _feed(SetpointEcho(), sent, reports) != []


def test_a_step_not_slewed_through_before_the_next_command_is_still_ours() -> None:
    """A softer vehicle (2 rad/s²: 5 mrad/s a step): the outlier's step is 2 steps in when the
    next command comes, so the target climbs on from between the first two towards the third,
    inside the box of three commands but of no two (a rule of pairs trips)."""
    sent = _route(outliers=True)
    reports = _slewing_autopilot(sent, (2.0, 2.0, 2.0), 20.0)
    assert _mid_slew(reports, sent) >= 10
    assert _feed(SetpointEcho(slew=True), sent, reports) == []
    pairs = SetpointEcho(slew=True)
    pairs.SLEW_SPAN = 2
    assert _feed(pairs, sent, reports) != []


def test_another_controller_is_seen_through_the_slew() -> None:
    """From 5 s on a second controller interleaves its rates (a hover: zeros) with ours, 7 ms
    after each: the autopilot slews to whichever came last, so its reports are theirs, ours,
    or on the way between; the rule trips within a second of them starting."""
    sent = _route(outliers=True)[:600]
    theirs = [(5.0 + k * 0.02 + 0.007, (0.0, 0.0, 0.0)) for k in range(250)]
    received = sorted(sent + theirs, key=lambda c: c[0])
    reports = _slewing_autopilot(received, (6.283, 6.283, 4.712), 10.0)
    tripped = _feed(SetpointEcho(slew=True), sent, reports)
    assert tripped and 5.0 < tripped[0] <= 6.0, tripped[:3]


def test_a_slewed_report_is_ours_only_inside_the_box_of_two_consecutive_commands() -> None:
    """The measured case (ArduCopter SITL tlog): commands ... (-0.0078, 0.0782, 0.0016) then
    (-0.0067, 0.1809, 0.0016); reported (-0.0067, 0.1742, 0.0016)."""
    a, b = (-0.00775430, 0.07823097, 0.00155608), (-0.00668509, 0.18090643, 0.00155177)
    assert SetpointEcho._within((-0.00668509, 0.17418569, 0.00155177), [a, b])
    assert not SetpointEcho._within((-0.00668509, 0.1812, 0.00155177), [a, b])  # beyond b
    assert not SetpointEcho._within((-0.00668509, 0.0780, 0.00155177), [a, b])  # before a
    assert not SetpointEcho._within((-0.0090, 0.17418569, 0.00155177), [a, b])  # roll outside
    assert not SetpointEcho._within((-0.00668509, 0.17418569, math.nan), [a, b])


def test_only_our_newest_commands_are_looked_between() -> None:
    """A hover: earlier in the second our commands straddled zero on every axis; the newest
    do not. Another controller's zeros now are not a slew of ours (a slew goes to the newest
    command), so two of them trip the rule; looked between over the whole second they would
    pass as ours."""
    echo = SetpointEcho(slew=True)
    t = 0.0
    for k in range(15):  # armed: the autopilot echoes us (compared from SETTLE_S on)
        r = (_f32(0.002 + k * 1e-4), _f32(0.002), _f32(0.002))
        echo.sent(t, _rates(r))
        assert not echo.report(t + 0.005, 0, r, 0.5)
        t += 0.02
    assert echo.matches >= SetpointEcho.MIN_MATCHES
    for sign in (-1.0, 1.0, -1.0):  # 60 ms straddling zero on all three axes
        echo.sent(t, _rates((sign * 0.001, sign * 0.001, sign * 0.001)))
        t += 0.02
    for k in range(SetpointEcho.SLEW_LOOKBACK):  # then the newest: all above zero
        echo.sent(t, _rates((_f32(0.002 + k * 1e-4), _f32(0.002), _f32(0.002))))
        t += 0.02
    assert not echo.report(t, 0, (0.0, 0.0, 0.0), 0.5)  # one stranger: not yet
    assert echo.report(t + 0.1, 0, (0.0, 0.0, 0.0), 0.5)


def test_a_report_between_our_commands_is_ours_only_where_the_autopilot_slews() -> None:
    """The same report between two commands of ours: ArduPilot's slewed target (``slew``), but
    for an autopilot that echoes bit for bit (PX4, the mock) somebody else's."""
    for slew, tripped in ((True, False), (False, True)):
        echo = SetpointEcho(slew=slew)
        t = 0.0
        for k in range(15):  # armed on exact echoes
            r = (_f32(0.01 * k), 0.0, 0.0)
            echo.sent(t, _rates(r))
            echo.report(t + 0.005, 0, r, 0.5)
            t += 0.02
        between = (_f32(0.01 * 13.5), 0.0, 0.0)
        results = [echo.report(t + 0.01 * i, 0, between, 0.5) for i in range(1, 3)]
        assert results[-1] is tripped, (slew, results)
