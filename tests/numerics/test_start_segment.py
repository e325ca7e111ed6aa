"""The flight's start segment (transfer + warped-clock ramp): derivatives and C⁴ joins."""

from __future__ import annotations

import numpy as np
import pytest

from tests.helpers import assert_close, central_diff
from vt_offboard.flight import StartSegment
from vt_offboard.trajectory import circle, paper_trajectory

FIELDS = ("position", "velocity", "acceleration", "jerk", "snap")


@pytest.mark.parametrize("traj", [paper_trajectory(), circle(radius_m=1.5, period_s=7.0)])
def test_start_segment_derivatives_match_numerical(traj) -> None:  # type: ignore[no-untyped-def]
    seg = StartSegment(traj, transfer_s=5.0, ramp_s=4.0)
    for t in (0.3, 2.0, 4.7, 5.4, 7.0, 8.8, 10.0, 14.0):
        ref = seg.sample(t)
        for k in range(1, 5):
            num = central_diff(lambda h, t=t, k=k: getattr(seg.sample(t + h), FIELDS[k - 1]), 1e-4)
            assert_close(getattr(ref, FIELDS[k]), num, 1e-6, 1e-6, f"{FIELDS[k]} at t={t}")


@pytest.mark.parametrize("t_join", [0.0, 5.0, 9.0])
def test_start_segment_is_c4_at_the_joins(t_join: float) -> None:
    seg = StartSegment(paper_trajectory(), transfer_s=5.0, ramp_s=4.0)
    a, b = seg.sample(t_join - 1e-7), seg.sample(t_join + 1e-7)
    for f in FIELDS:
        assert_close(getattr(a, f), getattr(b, f), 0, 1e-4, f"{f} at {t_join}")


def test_start_segment_starts_at_rest_and_joins_the_route() -> None:
    traj = paper_trajectory()
    seg = StartSegment(traj, transfer_s=5.0, ramp_s=4.0)
    start = seg.sample(0.0)
    assert_close(start.position, np.zeros(3), 0, 1e-15, "starts at the anchor")
    for f in FIELDS[1:]:
        assert_close(getattr(start, f), np.zeros(3), 0, 1e-12, f)
    assert_close(seg.sample(5.0).position, traj.sample(0.0).position, 0, 1e-12, "reaches p_d(0)")
    # after the ramp the route runs at rate 1, behind by half the ramp: ∫₀¹ s = 1/2 for the
    # smoothstep s, so σ(ramp) = 4 · 1/2 = 2 s and at t = 20 s the route is at 20 − 5 − 4 + 2 = 13 s
    late = 20.0
    assert seg.route_time(late) == pytest.approx(13.0)
    route = traj.sample(13.0)
    for f in FIELDS:
        assert_close(
            getattr(seg.sample(late), f), getattr(route, f), 0, 1e-12, f"on the route: {f}"
        )
    # halfway through the transfer the smoothstep is at 1/2 (it is symmetric): p = p_d(0)/2
    assert_close(seg.sample(2.5).position, traj.sample(0.0).position / 2, 0, 1e-12, "mid-transfer")
    # halfway through the ramp the clock rate is s(1/2) = 1/2, so the velocity is ṗ_d(σ)/2
    half = seg.sample(5.0 + 2.0)
    assert_close(half.velocity, traj.sample(seg.route_time(7.0)).velocity / 2, 0, 1e-12, "ramp")
