"""In-flight guards and the pre-flight route check, without sockets.

Hand-worked numbers: a circle of radius r and period P needs a centripetal acceleration
r (2π/P)²; the paper's route sits 1 m above its start; a route given in NED (z = −2) is 2 m
*below* the start in the law's ENU frame.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vt_offboard.config import build_controller
from vt_offboard.control.presets import FLIGHT
from vt_offboard.errors import ConfigError
from vt_offboard.flight import FlightConfig, FlightLaw
from vt_offboard.preflight import RouteRejected, check_route
from vt_offboard.supervisor import Action, SafetyLimits, Supervisor
from vt_offboard.trajectory import Setpoint, WaypointRoute, circle, paper_trajectory

G = 9.80665


def _flight_controller():  # type: ignore[no-untyped-def]
    return build_controller(**{**FLIGHT, "g_box": tuple(FLIGHT["g_box"]), "g": G})


def _anchored(traj, drag: float = 0.0):  # type: ignore[no-untyped-def]
    law = FlightLaw(_flight_controller(), traj, FlightConfig(drag_per_mass=drag))
    law.start(0.0, np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]))
    return law


# -- guards ---------------------------------------------------------------------------------------
def test_tracking_error_beyond_the_limit_lands_and_just_below_flies() -> None:
    sup = Supervisor(SafetyLimits(max_error_m=2.0))
    assert sup.guard(1.99, 1.0, 0.0, 1.0, False, 0.0) is None
    v = sup.guard(2.01, 1.0, 0.0, 1.0, False, 0.1)
    assert v is not None and v.action is Action.LAND and "tracking error 2.01 m" in v.reason


def test_ground_contact_after_lift_off_while_the_route_is_up_lands() -> None:
    sup = Supervisor(SafetyLimits())
    assert sup.guard(0.1, 0.9, 0.0, 1.0, False, 0.0) is None  # airborne
    assert sup.guard(0.5, 0.5, -0.2, 1.0, False, 0.1) is None  # low, but not on the ground
    v = sup.guard(0.9, 0.05, 0.0, 1.0, True, 0.2)
    assert v is not None and v.action is Action.LAND and "ground contact" in v.reason


def test_on_the_ground_before_lift_off_is_normal_until_3_s_after_the_route_rose() -> None:
    sup = Supervisor(SafetyLimits(ground_margin_m=0.3))
    assert sup.guard(0.0, 0.0, 0.0, 0.2, True, -5.0) is None  # route still low
    assert sup.guard(0.7, 0.0, 0.0, 0.7, True, -3.0) is None  # route up: the clock starts
    assert sup.guard(0.8, 0.0, 0.0, 0.8, True, -0.1) is None  # 2.9 s later
    v = sup.guard(0.8, 0.0, 0.0, 0.8, True, 0.1)  # 3.1 s later
    assert v is not None and "no lift-off" in v.reason


def test_descent_into_the_ground_lands_before_contact() -> None:
    sup = Supervisor(SafetyLimits(ground_margin_m=0.3))
    assert sup.guard(0.1, 1.0, 0.0, 1.0, False, 0.0) is None
    assert sup.guard(0.8, 0.2, -0.4, 1.0, False, 0.1) is None  # low but slow
    v = sup.guard(0.8, 0.2, -0.7, 1.0, False, 0.2)
    assert v is not None and "descending into the ground at 0.70 m/s" in v.reason


def test_landing_at_the_end_of_a_low_route_is_not_a_fault() -> None:
    sup = Supervisor(SafetyLimits(ground_margin_m=0.3))
    assert sup.guard(0.1, 1.0, 0.0, 1.0, False, 0.0) is None
    assert sup.guard(0.1, 0.05, -0.8, 0.5, True, 1.0) is None  # route at 0.5 m < 2 × margin


@pytest.mark.parametrize(
    "field",
    [
        "stale_s",
        "tilt_max_deg",
        "fence_xy_m",
        "fence_up_m",
        "fence_down_m",
        "fallback_s",
        "max_error_m",
        "ground_margin_m",
    ],
)
@pytest.mark.parametrize("bad", [math.nan, math.inf, True, "1"])
def test_every_safety_limit_must_be_a_finite_number(field: str, bad: object) -> None:
    with pytest.raises(ConfigError, match=field):
        SafetyLimits(**{field: bad})  # type: ignore[arg-type]


# -- the route ------------------------------------------------------------------------------------
def test_the_paper_route_passes_and_the_summary_matches_a_hand_check() -> None:
    law = _anchored(paper_trajectory(), drag=1.0)
    r = check_route(law, (0.0, 0.0, 0.0), 20.0, 100.0, SafetyLimits())
    assert r.samples == (5 + 20) * 100 + 1
    assert r.min_height_m == pytest.approx(0.0, abs=1e-9)  # the transfer starts at the start
    assert r.max_height_m == pytest.approx(1.0, abs=1e-6)  # the route is 1 m up
    assert 1.5 < r.max_horizontal_m <= 2.0 + 1e-9  # |x| ≤ 2 m (the paper's p_d)
    # independent: max over the same samples of |p̈ + k_d ṗ| in x, y, by finite differences
    t = np.arange(r.samples) / 100.0
    pos = np.array([law.reference(x).position for x in t])
    vel = np.gradient(pos, t, axis=0)
    acc = np.gradient(vel, t, axis=0)
    r_xy = np.abs((acc + 1.0 * vel)[2:-2, :2]).max()
    assert r.r_xy_needed == pytest.approx(r_xy, rel=0.02)


def test_with_the_drag_estimated_the_route_is_checked_for_every_drag_in_its_bounds() -> None:
    """``drag_max`` = 2: the estimate may feed forward any ``k_d`` in [0, 2], so the box the route
    needs is the larger of ``|p̈|`` and ``|p̈ + 2 ṗ|`` per axis (independently, by finite
    differences of the route); with ``drag_max`` = 4 the paper's route needs more than the
    flight preset's ``r_xy`` = 4 m/s² and is refused before anything moves."""
    law = FlightLaw(
        _flight_controller(),
        paper_trajectory(),
        FlightConfig(drag_per_mass=1.0, drag_max=2.0),
    )
    law.start(0.0, np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]))
    r = check_route(law, (0.0, 0.0, 0.0), 20.0, 100.0, SafetyLimits())
    t = np.arange(r.samples) / 100.0
    pos = np.array([law.reference(x).position for x in t])
    vel = np.gradient(pos, t, axis=0)
    acc = np.gradient(vel, t, axis=0)
    need = np.maximum(np.abs(acc), np.abs(acc + 2.0 * vel))[2:-2]
    assert r.r_xy_needed == pytest.approx(need[:, :2].max(), rel=0.02)
    assert r.r_xy_needed > 1.5 * np.abs(acc + 1.0 * vel)[2:-2, :2].max()  # not the prior's
    wide = FlightLaw(
        _flight_controller(), paper_trajectory(), FlightConfig(drag_per_mass=1.0, drag_max=4.0)
    )
    wide.start(0.0, np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]))
    with pytest.raises(RouteRejected, match="horizontal acceleration"):
        check_route(wide, (0.0, 0.0, 0.0), 20.0, 100.0, SafetyLimits())


def test_a_hover_below_the_start_is_refused() -> None:
    with pytest.raises(RouteRejected, match="below the start"):
        check_route(
            _anchored(Setpoint((0.0, 0.0, -5.0))), (0.0, 0.0, 0.0), 10.0, 100.0, SafetyLimits()
        )


def test_ned_style_waypoints_are_refused() -> None:
    route = WaypointRoute([[0, 0, 1.0], [0, 0, -2.0]], speed_m_s=0.5)
    with pytest.raises(RouteRejected, match="below the start"):
        check_route(_anchored(route), (0.0, 0.0, 0.0), 10.0, 100.0, SafetyLimits())


def test_a_route_below_the_ground_margin_is_refused() -> None:
    with pytest.raises(RouteRejected, match="ground margin"):
        check_route(
            _anchored(Setpoint((0.0, 0.0, 0.2))), (0.0, 0.0, 0.0), 10.0, 100.0, SafetyLimits()
        )


def test_a_circle_too_tight_for_the_laws_bound_on_g_is_refused() -> None:
    # r (2π/P)² = 3 (2π/4)² = 7.40 m/s² > r_xy = 4 m/s² (the flight preset's box)
    with pytest.raises(RouteRejected, match=r"horizontal acceleration"):
        check_route(
            _anchored(circle(radius_m=3.0, period_s=4.0)),
            (0.0, 0.0, 0.0),
            20.0,
            100.0,
            SafetyLimits(),
        )
    # 1 (2π/10)² = 0.39 m/s²: inside
    r = check_route(
        _anchored(circle(radius_m=1.0, period_s=10.0)), (0.0, 0.0, 0.0), 20.0, 100.0, SafetyLimits()
    )
    assert r.r_xy_needed < 4.0


def test_a_route_beyond_the_geofence_is_refused() -> None:
    with pytest.raises(RouteRejected, match="geofence"):
        check_route(
            _anchored(circle(radius_m=20.0, period_s=200.0)),
            (0.0, 0.0, 0.0),
            20.0,
            100.0,
            SafetyLimits(fence_xy_m=15.0),
        )
