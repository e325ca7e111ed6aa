"""A stop request is never lost (issue 24): SIGINT, SIGTERM or SIGHUP at each phase of
``vt-offboard fly``, and the documented outcome, read from the mock's own state.

The signal is raised in the main thread at the moment the bridge enters the phase (a wrapper
around the step that begins it), so the phase is certain; the mock runs in lockstep, so the
flight's instants are the same on any machine (but for the three stops' test, which needs the
mock free-running: its failsafe must act while `fly` is forced out). ``main()`` installs the
CLI's own handlers.

- before arming (discovery, parameters, the position wait, the pre-stream, the mode command):
  exit 0, the mock never armed and never left the mode it booted in (or is in OFFBOARD,
  disarmed, when the request came during that command), no traceback;
- armed (arming, the take-off, the route): the hand-over, the mock in AUTO.LAND, exit 0, the
  report's outcome "interrupted";
- a second request during the hand-over: noted, the hand-over completes, exit 0;
- three within 2 s on the route: exit 8, nothing more sent, the mock left in OFFBOARD for its
  own offboard-loss failsafe, which then acts (its mode leaves OFFBOARD within its timeout).
"""

from __future__ import annotations

import signal
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from sitl_mock.mock import SitlMock
from tests.e2e.conftest import mock_config
from vt_offboard import bridge as bridge_mod
from vt_offboard.cli import main
from vt_offboard.flightlog import read_flight_log
from vt_offboard.mavlink import offboard
from vt_offboard.mavlink.session import Session
from vt_offboard.stop import EXIT_FORCED

pytestmark = pytest.mark.e2e


def _raising(sig: signal.Signals, times: int = 1) -> Callable[[], None]:
    def go() -> None:
        for _ in range(times):
            signal.raise_signal(sig)

    return go


def _wrap(monkeypatch: Any, owner: Any, name: str, before: Callable[[], None]) -> None:
    """``owner.name`` runs ``before()`` first, the first time only."""
    real = getattr(owner, name)
    done = {"n": 0}

    def wrapped(*a: Any, **kw: Any) -> Any:
        if not done["n"]:
            done["n"] = 1
            before()
        return real(*a, **kw)

    monkeypatch.setattr(owner, name, wrapped)


def _fly(mock: SitlMock, log_dir: Path) -> int:
    host, port = mock.address
    clock = ["--lockstep"] if mock.config.lockstep else []
    return main(
        [
            *("fly", "--connect", f"udpout:{host}:{port}", "--arm", *clock),
            # the mock's mode is read once fly exits: no plots meanwhile (the mock would land)
            *("--duration", "6", "--log", str(log_dir), "--no-plots"),
        ]
    )


#: (phase, where the request is raised, the signal, what follows): "nothing" (the mock never
#: armed and is in the mode it booted in), "offboard" (it is in OFFBOARD, disarmed: the mode
#: command was already on its way), "land" (armed: the hand-over to AUTO.LAND)
PHASES = [
    ("discovery", (Session, "discover"), signal.SIGINT, "nothing"),
    ("parameters", (Session, "read_param"), signal.SIGTERM, "nothing"),
    ("position wait", (bridge_mod.Bridge, "_wait_position"), signal.SIGHUP, "nothing"),
    ("pre-stream", (bridge_mod.Bridge, "_prestream"), signal.SIGINT, "nothing"),
    ("mode command", (offboard, "set_offboard_mode"), signal.SIGINT, "offboard"),
    ("arming", (offboard, "arm"), signal.SIGINT, "land"),
    ("take-off", (bridge_mod.Bridge, "_start_flight"), signal.SIGTERM, "land"),
]


@pytest.mark.parametrize(("phase", "where", "sig", "then"), PHASES, ids=[p[0] for p in PHASES])
def test_a_stop_at_each_phase_up_to_the_take_off(
    phase: str,
    where: tuple[Any, str],
    sig: signal.Signals,
    then: str,
    tmp_path: Path,
    monkeypatch: Any,
    capsys: pytest.CaptureFixture[str],
) -> None:
    _wrap(monkeypatch, *where, _raising(sig))
    if where[0] is offboard:
        monkeypatch.setattr(bridge_mod.offboard, where[1], getattr(offboard, where[1]))
    with SitlMock(mock_config(4.0)) as mock:
        with mock.lock:
            boot_mode = mock.autopilot.mode.name
        rc = _fly(mock, tmp_path)
        if then != "land":
            # a wall wait for a negative (nothing more arrives, the mock does not arm): the mock
            # reads its socket between physics steps, < 1 ms of wall at 4×; on a stalled
            # machine it could miss a late datagram (a false pass), never fail an honest run
            time.sleep(0.2)
        with mock.lock:
            ap = mock.autopilot
            armed, mode = ap.armed, ap.mode.name
            commands = mock.endpoint.received["COMMAND_LONG"]
    out = capsys.readouterr()
    assert rc == 0, out.err
    assert "Traceback" not in out.err
    if then == "nothing":
        assert not armed and mode == boot_mode, (phase, armed, mode)
        assert "nothing commanded" in out.out
        if phase == "discovery":
            assert commands == 0  # not even a stream rate was asked for
    elif then == "offboard":
        assert not armed  # the arming that would have followed was never sent
        assert mode == "OFFBOARD"  # the command already on its way was not taken back
    else:
        assert mode == "AUTO.LAND", phase
        rep = read_flight_log(tmp_path / "flight.npz").meta["report"]
        assert rep["outcome"] == "interrupted"
        assert rep["authority"] == "handed over"


def _on_route_cycle(monkeypatch: Any, n: int, action: Callable[[], None]) -> None:
    """``action()`` at the ``n``-th law cycle (in lockstep, a fixed instant of the flight: one
    cycle per 100 Hz sample, so cycle 700 is 7 s after the first, 2 s into the route after the
    5 s take-off transfer)."""
    real = bridge_mod.Bridge._cycle
    count = {"n": 0}

    def cycle(self: Any, *a: Any, **kw: Any) -> None:
        count["n"] += 1
        if count["n"] == n:
            action()
        real(self, *a, **kw)

    monkeypatch.setattr(bridge_mod.Bridge, "_cycle", cycle)


def test_a_stop_on_the_route_and_a_second_during_the_hand_over(
    tmp_path: Path, monkeypatch: Any, capsys: pytest.CaptureFixture[str]
) -> None:
    """SIGINT on the route (cycle 700: 2 s past the 5 s take-off), a second SIGINT as the
    hand-over's command goes out: noted, the hand-over completes to AUTO.LAND, exit 0."""
    _on_route_cycle(monkeypatch, 700, _raising(signal.SIGINT))
    _wrap(monkeypatch, offboard, "request_mode", _raising(signal.SIGINT))
    monkeypatch.setattr(bridge_mod.offboard, "request_mode", offboard.request_mode)
    with SitlMock(mock_config(4.0)) as mock:
        rc = _fly(mock, tmp_path)
        with mock.lock:
            mode = mock.autopilot.mode.name
    out = capsys.readouterr()
    assert rc == 0, out.err
    assert mode == "AUTO.LAND"
    assert "again: noted" in out.err and "Traceback" not in out.err
    rep = read_flight_log(tmp_path / "flight.npz").meta["report"]
    assert rep["outcome"] == "interrupted"


def test_three_stops_within_2_s_force_the_exit_and_the_autopilot_fails_safe(
    tmp_path: Path, monkeypatch: Any, capsys: pytest.CaptureFixture[str]
) -> None:
    at_stop: dict[str, int] = {}
    with SitlMock(mock_config(4.0, lockstep=False)) as mock:

        def stop_three_times() -> None:
            _raising(signal.SIGINT, times=3)()
            with mock.lock:  # what the mock had received when the third request came
                at_stop["commands"] = mock.endpoint.received["COMMAND_LONG"]

        _on_route_cycle(monkeypatch, 700, stop_three_times)
        rc = _fly(mock, tmp_path)
        with mock.lock:
            sent = mock.endpoint.received["SET_ATTITUDE_TARGET"]
            commands = mock.endpoint.received["COMMAND_LONG"]
        # the mock's own offboard-loss failsafe (COM_OF_LOSS_T) takes the vehicle. The mode
        # when fly returned is not asked: the mock runs free at 4x, so on a busy machine its
        # failsafe may already have acted while fly wrote its log. "Nothing commanded on the way
        # out" is what the mock received from the third request on: no command at all.
        # a deadline, not a bound: COM_OF_LOSS_T (1 s of the mock's time) is 0.25 s of wall at
        # 4×; 30 s only ends the wait on a machine that has stopped
        end = time.monotonic() + 30.0
        while time.monotonic() < end:
            with mock.lock:
                mode_now = mock.autopilot.mode.name
            if mode_now != "OFFBOARD":
                break
            time.sleep(0.05)
        with mock.lock:
            sent_after = mock.endpoint.received["SET_ATTITUDE_TARGET"]
            commands_after = mock.endpoint.received["COMMAND_LONG"]
    out = capsys.readouterr()
    assert rc == EXIT_FORCED, out.err
    assert "forced" in out.err and "Traceback" not in out.err
    assert commands == at_stop["commands"]  # no mode command, no disarm on the way out
    assert sent_after == sent and commands_after == commands  # nothing more was sent
    assert mode_now != "OFFBOARD"  # the autopilot's failsafe acted
