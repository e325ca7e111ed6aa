"""The pre-stream waits for ``prestream_s`` of the autopilot's time however slowly its clock runs
(a loaded lockstep simulator), and gives up on a clock that stands still or on no sample at all.

On a simulated wall clock: the session's ``spin(dt)`` advances it by ``dt`` and the autopilot's
clock is a function of it, so the cases are hand-worked (no machine's speed in them)."""

from __future__ import annotations

import math
import types
from collections.abc import Callable

import pytest

from vt_offboard import setup_phase
from vt_offboard.errors import LinkTimeout
from vt_offboard.setup_phase import PRESTREAM_STALL_S, PRESTREAM_WALL_MAX_S, SetUpMixin

PRESTREAM_S = 1.0


class _Session:
    """A session on a simulated wall clock; the autopilot's time is ``ap(wall)``; the bridge's
    first answered sample is noted on the first spin when ``samples`` (as ``_on_pass`` does)."""

    def __init__(self, bridge: types.SimpleNamespace, ap: Callable[[float], float], samples: bool):
        self.wall, self.bridge, self.ap, self.samples = 0.0, bridge, ap, samples
        self.clock = types.SimpleNamespace(now=self.ap)
        self.reboots = 0
        #: wall time (s) at which the autopilot reboots (Telemetry counts it), if any
        self.reboot_at = math.inf

    def telemetry(self) -> _Session:
        return self

    def spin(self, dt: float) -> None:
        self.wall += dt
        if self.wall >= self.reboot_at:
            self.reboots, self.reboot_at = self.reboots + 1, math.inf
        if self.samples and self.bridge._prestream_t0 is None:
            self.bridge._prestream_t0 = self.ap(self.wall)


def _prestream(
    monkeypatch: pytest.MonkeyPatch,
    ap: Callable[[float], float],
    samples: bool = True,
    reboot_at: float = math.inf,
) -> _Session:
    bridge = types.SimpleNamespace(cfg=types.SimpleNamespace(prestream_s=PRESTREAM_S))
    bridge._prestream_t0 = None
    s = _Session(bridge, ap, samples)
    s.reboot_at = reboot_at
    monkeypatch.setattr(setup_phase.time, "monotonic", lambda: s.wall)
    try:
        SetUpMixin._prestream(bridge, s)  # type: ignore[arg-type]
    finally:
        monkeypatch.undo()
    return s


def test_a_slow_lockstep_clock_is_waited_for(monkeypatch: pytest.MonkeyPatch) -> None:
    """A twentieth of real time: 1 s of its time takes 20 s of wall time (the old fixed budget,
    5 s + 2 × prestream_s = 7 s, gave up at 0.35 s of it); ends once 1 s has passed on it."""
    s = _prestream(monkeypatch, lambda wall: 100.0 + wall / 20.0)
    assert 20.0 <= s.wall <= 20.0 + 0.02  # 1 s at 1/20, to the spin's 5 ms step (×20 on it)


def test_a_clock_that_stands_still_is_a_stopped_link(monkeypatch: pytest.MonkeyPatch) -> None:
    """Advancing for 0.3 s of wall time (at 1x), then standing: LinkTimeout PRESTREAM_STALL_S
    after its last advance, saying how far it got."""

    def ap(wall: float) -> float:
        return 100.0 + min(wall, 0.3)

    # the first sample answered at the first 5 ms spin: 0.295 s of its time counted
    with pytest.raises(LinkTimeout, match=r"stood still for 5 s.*0\.295 of 1\.0 s") as err:
        _prestream(monkeypatch, ap)
    wall_s = float(str(err.value).rsplit(" in ", 1)[1].split(" s")[0])
    assert wall_s == pytest.approx(0.3 + PRESTREAM_STALL_S, abs=0.01)


def test_no_sample_answered_gives_up_at_the_first_bound(monkeypatch: pytest.MonkeyPatch) -> None:
    """A clock that advances (free-running telemetry) but no attitude sample answered: gives up
    at PRESTREAM_STALL_S + 2 × prestream_s, not at the slow clock's far bound."""
    with pytest.raises(LinkTimeout, match="no attitude sample to answer") as err:
        _prestream(monkeypatch, lambda wall: 100.0 + wall, samples=False)
    wall_s = float(str(err.value).rsplit(" in ", 1)[1].split(" s")[0])
    assert wall_s == pytest.approx(PRESTREAM_STALL_S + 2 * PRESTREAM_S, abs=0.01)


def test_a_clock_too_slow_for_the_wall_bound_gives_up_there(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A two-hundredth of real time: 1 s of its time would take 200 s; gives up at
    PRESTREAM_WALL_MAX_S (120 s), when 0.6 s of it has passed, saying so."""
    assert PRESTREAM_WALL_MAX_S / 200.0 < PRESTREAM_S  # the case is one the bound ends
    with pytest.raises(LinkTimeout, match=r"took 120 s of wall time for 0\.600 of 1\.0 s"):
        _prestream(monkeypatch, lambda wall: 100.0 + wall / 200.0)


def test_a_clock_set_back_is_an_advance_not_a_stall(monkeypatch: pytest.MonkeyPatch) -> None:
    """A slow lockstep clock (a tenth of real time) that steps back 0.6 s at 0.5 s of wall time
    (under Telemetry's 1 s, so no reboot) and runs on: it moves all along, though below its
    earlier maximum for 6 s of wall time (a rule counting only new maxima gave up at 5.5 s).
    It completes when 1 s has passed on it since the first sample: 16.005 s of wall time."""

    def ap(wall: float) -> float:
        return 100.0 + wall / 10.0 - (0.6 if wall >= 0.5 else 0.0)

    s = _prestream(monkeypatch, ap)
    assert 16.005 <= s.wall <= 16.005 + 0.01


def test_a_reboot_while_pre_streaming_is_named(monkeypatch: pytest.MonkeyPatch) -> None:
    """The autopilot reboots (Telemetry counts it) at 0.5 s: a LinkTimeout saying so at once,
    not after 5 s as a clock that "stood still"."""
    with pytest.raises(LinkTimeout, match=r"rebooted.*while pre-streaming") as err:
        _prestream(monkeypatch, lambda wall: 100.0 + wall, reboot_at=0.5)
    assert "stood still" not in str(err.value)
