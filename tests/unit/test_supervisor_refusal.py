"""The law's refusals count toward ``fallback_s`` like any other reason to fall back (socket-free).

Every case drives :class:`Supervisor` directly with a fresh, level estimate at hand-picked
autopilot times: the verdicts are checked against the hand-worked timeline, not the code.
"""

from __future__ import annotations

import numpy as np
import pytest

from vt_offboard.mavlink.telemetry import Estimate
from vt_offboard.supervisor import Action, SafetyLimits, Supervisor

DT = 0.01  # s between cycles (100 Hz)


def _fresh(t_s: float) -> Estimate:
    """A level vehicle at the start, every sample taken at ``t_s``."""
    return Estimate(
        t_att_s=t_s,
        q_wxyz=np.array([1.0, 0.0, 0.0, 0.0]),
        t_rates_s=t_s,
        t_pos_s=t_s,
        position_ned=np.zeros(3),
        velocity_ned=np.zeros(3),
    )


def _refused_cycle(sup: Supervisor, t_s: float) -> Action:
    """One cycle in which the data pass and the law refuses the state."""
    assert sup.check(_fresh(t_s), t_s).action is Action.FLY  # the data themselves are fine
    return sup.refuse("ξ = 1.2 ≥ ε = 1", t_s).action


def test_law_refusals_fall_back_then_land_after_fallback_s() -> None:
    sup = Supervisor(SafetyLimits(fallback_s=1.0))
    times = [k * DT for k in range(121)]  # 0 … 1.2 s
    actions = [_refused_cycle(sup, t) for t in times]
    first_land = next(t for t, a in zip(times, actions, strict=True) if a is Action.LAND)
    # refusals from t = 0: fallback while t < 1.0 s, land from the cycle at t = 1.0 s
    assert first_land == pytest.approx(1.0)
    assert all(a is Action.FALLBACK for t, a in zip(times, actions, strict=True) if t < 1.0 - 1e-9)


def test_land_verdict_says_the_law_refused_and_for_how_long() -> None:
    sup = Supervisor(SafetyLimits(fallback_s=0.5))
    for k in range(50):
        _refused_cycle(sup, k * DT)
    sup.check(_fresh(0.5), 0.5)
    v = sup.refuse("ξ = 1.2 ≥ ε = 1", 0.5)
    assert v.action is Action.LAND
    assert "law refused the state" in v.reason
    assert "ξ = 1.2" in v.reason
    assert "0.50 s" in v.reason


def test_fallback_s_zero_lands_on_the_first_refusal() -> None:
    sup = Supervisor(SafetyLimits(fallback_s=0.0))
    assert _refused_cycle(sup, 3.0) is Action.LAND


def test_a_flown_cycle_restarts_the_fallback_timer() -> None:
    sup = Supervisor(SafetyLimits(fallback_s=1.0))
    for k in range(80):  # refused 0 … 0.79 s
        assert _refused_cycle(sup, k * DT) is Action.FALLBACK
    t_ok = 0.80
    assert sup.check(_fresh(t_ok), t_ok).action is Action.FLY  # the law flies this one
    # refusals again from 0.81 s: a new fallback, which may last until 1.81 s
    actions = {round(t, 2): _refused_cycle(sup, t) for t in (0.81 + k * DT for k in range(102))}
    assert actions[1.5] is Action.FALLBACK  # 1.5 − 0 > 1 s: the old timer would have landed
    assert actions[1.8] is Action.FALLBACK
    assert actions[1.82] is Action.LAND  # 1.01 s after 0.81 s (1.81 s itself is a rounding tie)


def test_stale_data_and_law_refusals_share_one_timer() -> None:
    lim = SafetyLimits(fallback_s=1.0, stale_s=0.2)
    sup = Supervisor(lim)
    # 0 … 0.49 s: stale data (the samples stop at t = −1 s)
    stale = _fresh(-1.0)
    for k in range(50):
        v = sup.check(stale, k * DT)
        assert v.action is Action.FALLBACK
        assert "stale" in v.reason
    # 0.50 s on: fresh data, but the law refuses every state; the fallback began at 0 s
    assert _refused_cycle(sup, 0.90) is Action.FALLBACK
    assert _refused_cycle(sup, 0.99) is Action.FALLBACK
    assert _refused_cycle(sup, 1.00) is Action.LAND


def test_refusals_then_stale_data_share_one_timer() -> None:
    sup = Supervisor(SafetyLimits(fallback_s=1.0, stale_s=0.2))
    for k in range(60):  # refused 0 … 0.59 s
        _refused_cycle(sup, k * DT)
    stale = _fresh(0.59 - 0.5)
    assert sup.check(stale, 0.99).action is Action.FALLBACK
    v = sup.check(stale, 1.0)
    assert v.action is Action.LAND
    assert "stale" in v.reason


def test_tilt_cone_still_lands_at_once_after_refusals() -> None:
    sup = Supervisor(SafetyLimits(fallback_s=1.0, tilt_max_deg=45.0))
    _refused_cycle(sup, 0.0)
    tilted = _fresh(0.01)
    half = np.radians(60.0) / 2  # 60° roll
    tilted.q_wxyz = np.array([np.cos(half), np.sin(half), 0.0, 0.0])
    v = sup.check(tilted, 0.01)
    assert v.action is Action.LAND
    assert "tilt" in v.reason
