"""Every bound of the supervisor, on both sides of its edge (issue 23 item 6: mutation testing).

Each number is chosen so the edge is hit exactly in binary floating point (0.25, 0.5, 5.0, a
quaternion with ``qx² + qy² = 0.5``), so ``>`` against ``>=`` is a behaviour the test sees. The
expected verdicts are the module docstring's rules worked by hand, not the code's output.
"""

from __future__ import annotations

import math
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink

from vt_offboard.errors import ConfigError
from vt_offboard.mavlink.telemetry import Estimate
from vt_offboard.supervisor import Action, SafetyLimits, Supervisor


def _est(t_s: float, pos_ned: tuple[float, float, float] = (0.0, 0.0, 0.0), **kw: Any) -> Estimate:
    """A level estimate, every sample taken at ``t_s`` unless told otherwise."""
    return Estimate(
        t_att_s=kw.get("t_att", t_s),
        q_wxyz=kw.get("q", (1.0, 0.0, 0.0, 0.0)),
        t_rates_s=kw.get("t_rates", t_s),
        t_pos_s=kw.get("t_pos", t_s),
        position_ned=pos_ned,
    )


# -- SafetyLimits: the edges of every accepted range -----------------------------------------------
@pytest.mark.parametrize(
    "kw",
    [
        {"stale_s": 2.0},  # (0, 2]: the upper edge is in
        {"tilt_max_deg": 5.0},  # [5, 90]: both edges are in
        {"tilt_max_deg": 90.0},
        {"fence_xy_m": 0.5},  # > 0: half a metre is a fence
        {"fence_down_m": 0.5},
        {"fence_up_m": 0.5, "ground_margin_m": 0.25},
        {"fallback_s": 30.0},  # [0, 30]: both edges are in
        {"fallback_s": 0.0},
        {"max_error_m": 0.5},  # > 0
        {"ground_margin_m": 9.5},  # (0, fence_up = 10)
    ],
)
def test_limits_on_the_edge_of_their_range_are_accepted(kw: dict[str, float]) -> None:
    lim = SafetyLimits(**kw)
    for name, value in kw.items():
        assert getattr(lim, name) == value


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        # each bound is its declaration's (vt_offboard.settings.limits), named by its option
        ({"stale_s": 0.0}, r"--stale-s must be in \(0, 2\] s, got 0"),
        ({"stale_s": 2.5}, r"--stale-s must be in \(0, 2\] s, got 2.5"),
        ({"tilt_max_deg": 4.5}, r"--tilt-max-deg must be in \[5, 90\] deg, got 4.5"),
        ({"tilt_max_deg": 90.5}, r"--tilt-max-deg must be in \[5, 90\] deg, got 90.5"),
        ({"fence_xy_m": 0.0}, r"--fence-xy must be in \(0, 10000\] m, got 0"),
        ({"fence_down_m": 0.0}, r"--fence-down must be in \(0, 10000\] m, got 0"),
        ({"fence_up_m": 0.0}, r"--fence-up must be in \(0, 10000\] m, got 0"),
        ({"fallback_s": 30.5}, r"--fallback-s must be in \[0, 30\] s, got 30.5"),
        ({"fallback_s": -0.5}, r"--fallback-s must be in \[0, 30\] s, got -0.5"),
        ({"max_error_m": 0.0}, r"--max-error-m must be in \(0, 1000\] m, got 0"),
        ({"ground_margin_m": 0.0}, r"--ground-margin-m must be in \(0, 100\] m, got 0"),
    ],
)
def test_limits_just_outside_their_range_are_refused(kw: dict[str, float], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        SafetyLimits(**kw)


@pytest.mark.parametrize("margin_m", [10.0, 12.0])  # = fence_up, beyond it: no room to fly
def test_a_ground_margin_not_below_the_fence_is_refused_by_the_supervisor(margin_m: float) -> None:
    """Each limit alone is valid (a group is built one field at a time); the supervisor that
    would apply them refuses the pair."""
    lim = SafetyLimits(ground_margin_m=margin_m)
    with pytest.raises(ConfigError, match=r"ground margin \(--ground-margin-m 1[02]\) must be"):
        Supervisor(lim)


# -- check: which sample is stale ------------------------------------------------------------------
@pytest.mark.parametrize(
    ("stale", "name"), [("t_att", "attitude"), ("t_rates", "body rates"), ("t_pos", "position")]
)
def test_the_stale_sample_is_named_far_from_time_zero(stale: str, name: str) -> None:
    """At t = 100 s, one sample 0.5 s old (> 0.25 s), the others fresh: that one is named, with
    its age; with every sample fresh it flies (an age is now − t, never now + t)."""
    sup = Supervisor(SafetyLimits(stale_s=0.25))
    assert sup.check(_est(100.0), 100.0).action is Action.FLY
    v = sup.check(_est(100.0, **{stale: 99.5}), 100.0)
    assert v.action is Action.FALLBACK
    assert v.reason == f"stale {name} (0.500 s old > 0.25 s)"


def test_an_age_exactly_at_the_stale_limit_is_fresh() -> None:
    sup = Supervisor(SafetyLimits(stale_s=0.25))
    assert sup.check(_est(10.25, t_att=10.0, t_rates=10.0, t_pos=10.0), 10.25).action is Action.FLY


def test_no_position_yet_is_said_so() -> None:
    sup = Supervisor(SafetyLimits())
    v = sup.check(_est(0.0, t_pos=-math.inf), 0.0)
    assert v.action is Action.FALLBACK and v.reason == "no position estimate"


# -- check: the tilt cone --------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("q", "axis"),
    [
        ((math.cos(0.4363323), math.sin(0.4363323), 0.0, 0.0), "roll"),  # 50° about north
        ((math.cos(0.4363323), 0.0, math.sin(0.4363323), 0.0), "pitch"),  # 50° about east
    ],
)
def test_a_tilt_beyond_the_cone_lands_about_either_axis(
    q: tuple[float, float, float, float], axis: str
) -> None:
    v = Supervisor(SafetyLimits(tilt_max_deg=45.0)).check(_est(0.0, q=q), 0.0)
    assert v.action is Action.LAND and "tilt 50.0°" in v.reason, axis


def test_a_tilt_exactly_on_the_cone_flies() -> None:
    """q = (½, ½, ½, ½): qx² + qy² = ½ exactly, so e3ᵀn = 0 and the tilt is 90° exactly; a 90°
    cone keeps it (beyond the cone is > 90°)."""
    v = Supervisor(SafetyLimits(tilt_max_deg=90.0)).check(_est(0.0, q=(0.5, 0.5, 0.5, 0.5)), 0.0)
    assert v.action is Action.FLY


def test_a_tilt_a_hair_beyond_the_cone_lands() -> None:
    """45° + 1e-8° about north: e3ᵀn is 1.2e-10 below cos 45°, inside the 1e-9 margin of the
    fast test, which must only ever skip the exact test for tilts surely inside the cone."""
    half = math.radians(45.0 + 1e-8) / 2
    q = (math.cos(half), math.sin(half), 0.0, 0.0)
    v = Supervisor(SafetyLimits(tilt_max_deg=45.0)).check(_est(0.0, q=q), 0.0)
    assert v.action is Action.LAND and v.reason == "tilt 45.0° beyond the 45° cone"


def test_upside_down_with_squares_that_round_above_one_lands() -> None:
    """A unit quaternion (its norm 1.0 in floats) upside down: qx² + qy² rounds to 1 + 2⁻⁵²,
    so 1 − 2(qx² + qy²) = −1 − 4e-16, outside acos's domain; the tilt is 180°."""
    q = (0.0, 0.99900878741479, 0.04451339874724151, 0.0)
    assert math.hypot(*q) == 1.0 and 1.0 - 2.0 * (q[1] ** 2 + q[2] ** 2) < -1.0
    v = Supervisor(SafetyLimits(tilt_max_deg=90.0)).check(_est(0.0, q=q), 0.0)
    assert v.action is Action.LAND and v.reason == "tilt 180.0° beyond the 90° cone"


@pytest.mark.parametrize(
    ("missing", "reason"),
    [
        # rates (ATTITUDE) without a quaternion yet: still no attitude
        ({"t_att": -math.inf}, "no attitude yet"),
        ({"t_rates": -math.inf}, "stale body rates (inf s old > 0.2 s)"),
        ({"t_pos": -math.inf}, "no position estimate"),
    ],
)
def test_a_sample_never_received_falls_back_though_the_others_are_fresh(
    missing: dict[str, float], reason: str
) -> None:
    v = Supervisor(SafetyLimits(stale_s=0.2)).check(_est(100.0, **missing), 100.0)
    assert v.action is Action.FALLBACK and v.reason == reason


def test_a_nan_time_is_not_fresh() -> None:
    """Every age NaN: not fresh (the module's rule), so a fallback, never a FLY."""
    v = Supervisor(SafetyLimits(stale_s=0.2)).check(_est(100.0), math.nan)
    assert v.action is Action.FALLBACK and "stale" in v.reason and "nan s old" in v.reason


@pytest.mark.parametrize(
    ("field", "reason"),
    [
        ("t_att", "no attitude yet"),
        ("t_rates", "stale body rates (nan s old > 0.2 s)"),
        ("t_pos", "no position estimate"),
    ],
)
def test_one_nan_time_among_fresh_ones_falls_back_and_is_named(field: str, reason: str) -> None:
    """One sample's time NaN, the others fresh: a fallback naming that sample (for the body
    rates, max() of the ages dropped a NaN that was not first, and the verdict was FLY)."""
    v = Supervisor(SafetyLimits(stale_s=0.2)).check(_est(100.0, **{field: math.nan}), 100.0)
    assert v.action is Action.FALLBACK and v.reason == reason


# -- check: the geofence around a start far from the origin ----------------------------------------
#: the start, NED (m): 40 north, 30 east, 5 up; ENU (30, 40, 5)
START_NED = (40.0, 30.0, -5.0)
FENCE = SafetyLimits(fence_xy_m=5.0, fence_up_m=8.0, fence_down_m=2.0)


def _fenced() -> Supervisor:
    sup = Supervisor(FENCE)
    sup.arm_fence(START_NED)
    return sup


@pytest.mark.parametrize(
    "offset_ned",
    [
        (0.0, 0.0, 0.0),  # at the start
        (5.0, 0.0, 0.0),  # on each face of the box, exactly
        (-5.0, 0.0, 0.0),
        (0.0, 5.0, 0.0),
        (0.0, -5.0, 0.0),
        (0.0, 0.0, -8.0),  # 8 m up
        (0.0, 0.0, 2.0),  # 2 m down
    ],
)
def test_inside_or_on_the_geofence_flies(offset_ned: tuple[float, float, float]) -> None:
    pos = tuple(s + o for s, o in zip(START_NED, offset_ned, strict=True))
    assert _fenced().check(_est(0.0, pos), 0.0).action is Action.FLY  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("offset_ned", "where"),
    [
        ((5.5, 0.0, 0.0), "+0.0, +5.5, +0.0"),  # north is ENU y
        ((0.0, 5.5, 0.0), "+5.5, +0.0, +0.0"),  # east is ENU x
        ((0.0, -5.5, 0.0), "-5.5, +0.0, +0.0"),
        ((0.0, 0.0, -8.5), "+0.0, +0.0, +8.5"),
        ((0.0, 0.0, 2.5), "+0.0, +0.0, -2.5"),
    ],
)
def test_just_outside_the_geofence_lands(
    offset_ned: tuple[float, float, float], where: str
) -> None:
    pos = tuple(s + o for s, o in zip(START_NED, offset_ned, strict=True))
    v = _fenced().check(_est(0.0, pos), 0.0)  # type: ignore[arg-type]
    assert v.action is Action.LAND
    assert v.reason == f"geofence: {where} m from the start (ENU)"


# -- guard: the edges of the in-flight guards ------------------------------------------------------
MARGIN = SafetyLimits(ground_margin_m=0.25, max_error_m=2.0)  # "well up": above 0.5 m


def test_a_tracking_error_exactly_at_the_limit_flies() -> None:
    assert Supervisor(MARGIN).guard(2.0, 1.0, 0.0, 1.0, False, 0.0) is None


def test_a_route_exactly_at_twice_the_margin_is_not_up() -> None:
    """Airborne, then on the ground: a fault only while the route is above 2 × margin."""
    sup = Supervisor(MARGIN)
    assert sup.guard(0.0, 1.0, 0.0, 1.0, False, 0.0) is None  # airborne
    assert sup.guard(0.0, 0.0, 0.0, 0.5, True, 1.0) is None  # route at 0.5 m = 2 × margin


def test_hovering_low_off_the_ground_is_not_a_lift_off() -> None:
    """Below the margin (or exactly on it) and not on the ground is not "airborne": settling
    back onto the ground then is no ground contact (the no-lift-off clock decides)."""
    for h in (0.1, 0.25):
        sup = Supervisor(MARGIN)
        assert sup.guard(0.0, h, 0.0, 1.0, False, -1.0) is None
        assert sup.guard(0.0, 0.0, 0.0, 1.0, True, -0.5) is None, h


def test_on_the_ground_exactly_at_the_margin_is_not_low() -> None:
    sup = Supervisor(MARGIN)
    assert sup.guard(0.0, 1.0, 0.0, 1.0, False, 0.0) is None  # airborne
    assert sup.guard(0.0, 0.25, -1.0, 1.0, True, 0.1) is None  # at the margin: not low
    v = sup.guard(0.0, 0.125, 0.0, 1.0, True, 0.2)
    assert v is not None and v.action is Action.LAND and "ground contact at +0.12 m" in v.reason


def test_a_descent_exactly_at_half_a_metre_per_second_is_not_a_fault() -> None:
    sup = Supervisor(MARGIN)
    assert sup.guard(0.0, 1.0, 0.0, 1.0, False, 0.0) is None
    assert sup.guard(0.0, 0.125, -0.5, 1.0, False, 0.1) is None
    v = sup.guard(0.0, 0.125, -0.625, 1.0, False, 0.2)
    assert v is not None and v.action is Action.LAND and "descending" in v.reason


def test_no_lift_off_lands_only_after_more_than_3_s() -> None:
    sup = Supervisor(MARGIN)
    assert sup.guard(0.0, 0.0, 0.0, 1.0, True, -3.0) is None  # the route is up: clock starts
    assert sup.guard(0.0, 0.0, 0.0, 1.0, True, 0.0) is None  # exactly 3 s later
    v = sup.guard(0.0, 0.0, 0.0, 1.0, True, 0.125)
    assert v is not None and v.action is Action.LAND and "no lift-off" in v.reason
    assert "3 s after the route rose above 0.5 m" in v.reason  # twice the 0.25 m margin


@pytest.mark.parametrize(
    ("landed_state", "start_ned", "lands"),
    [
        # a take-over aloft: the autopilot says in the air and the start is 5 m above the
        # local origin; so too while it takes off or lands
        (mavlink.MAV_LANDED_STATE_IN_AIR, START_NED, False),
        (mavlink.MAV_LANDED_STATE_TAKEOFF, START_NED, False),
        (mavlink.MAV_LANDED_STATE_LANDING, START_NED, False),
        # IN_AIR on the ground (PX4's land detector once thrust is above idle in OFFBOARD on
        # rates, ArduCopter once GUIDED commands thrust): at the origin's height, the guard stays
        (mavlink.MAV_LANDED_STATE_IN_AIR, (0.0, 0.0, 0.0), True),
        # 0.25 m up is not above the 0.25 m margin
        (mavlink.MAV_LANDED_STATE_IN_AIR, (0.0, 0.0, -0.25), True),
        # high but the autopilot says on the ground (a roof above the EKF origin), or says
        # nothing (0, unknown): the guard stays
        (mavlink.MAV_LANDED_STATE_ON_GROUND, START_NED, True),
        (mavlink.MAV_LANDED_STATE_UNDEFINED, START_NED, True),
    ],
)
def test_a_flight_started_in_the_air_has_lifted_off_already(
    landed_state: int, start_ned: tuple[float, float, float], lands: bool
) -> None:
    """In the air takes both signs: the landed state aloft and the start above the ground
    margin over the local origin. Then the vehicle at the start's height with the route 1 m up
    for more than 3 s is no "no lift-off" (it demanded a climb of the margin above a start that
    is no ground); otherwise it lands as from the ground (the test above)."""
    sup = Supervisor(MARGIN)
    sup.arm_fence(start_ned, landed_state)
    assert sup.guard(0.0, 0.0, 0.0, 1.0, False, -3.0) is None
    v = sup.guard(0.0, 0.0, 0.0, 1.0, False, 0.125)
    if lands:
        assert v is not None and "no lift-off" in v.reason
    else:
        assert v is None
