"""In-flight guards and the pre-flight route check, without sockets.

Hand-worked numbers: a circle of radius r and period P needs a centripetal acceleration
r (2π/P)²; the paper's route sits 1 m above its start; a route given in NED (z = −2) is 2 m
*below* the start in the law's ENU frame.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from vt_offboard.config import build_controller
from vt_offboard.control.presets import FLIGHT
from vt_offboard.errors import ConfigError
from vt_offboard.flight import FlightConfig, FlightLaw
from vt_offboard.preflight import RouteRejected, RouteSummary, check_route
from vt_offboard.supervisor import Action, SafetyLimits, Supervisor
from vt_offboard.trajectory import Reference, Setpoint, WaypointRoute, circle, paper_trajectory

G = 9.80665


def _flight_controller():  # type: ignore[no-untyped-def]
    return build_controller(**{**FLIGHT, "g_box": tuple(FLIGHT["g_box"]), "g": G})


def _by_differences(law: FlightLaw, t: np.ndarray, order: int) -> list[np.ndarray]:
    """The route's position at times ``t`` and its derivatives up to ``order``, by finite
    differences (``np.gradient``): the independent side of the summary's checks."""
    out = [np.array([law.reference(x).position for x in t])]
    for _ in range(order):
        out.append(np.gradient(out[-1], t, axis=0))
    return out


def _anchored(traj, drag: float = 0.0):  # type: ignore[no-untyped-def]
    law = FlightLaw(_flight_controller(), traj, FlightConfig(drag_per_mass=drag))
    law.start(0.0, np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]))
    return law


def _check(
    law: FlightLaw, duration_s: float = 20.0, limits: SafetyLimits | None = None
) -> RouteSummary:
    """:func:`check_route` of ``law`` from the origin at 100 Hz (the default limits unless
    told)."""
    return check_route(law, (0.0, 0.0, 0.0), duration_s, 100.0, limits or SafetyLimits())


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
    ("field", "option"),
    [
        ("stale_s", "--stale-s"),
        ("tilt_max_deg", "--tilt-max-deg"),
        ("fence_xy_m", "--fence-xy"),
        ("fence_up_m", "--fence-up"),
        ("fence_down_m", "--fence-down"),
        ("fallback_s", "--fallback-s"),
        ("max_error_m", "--max-error-m"),
        ("ground_margin_m", "--ground-margin-m"),
    ],
)
@pytest.mark.parametrize("bad", [math.nan, math.inf, True, "1"])
def test_every_safety_limit_must_be_a_finite_number(field: str, option: str, bad: object) -> None:
    """Refused, naming the option that sets it (the limits are the ``[limits]`` settings)."""
    with pytest.raises(ConfigError, match=f"^{option} must be "):
        SafetyLimits(**{field: bad})  # type: ignore[arg-type]


# -- the route ------------------------------------------------------------------------------------
def test_the_paper_route_passes_and_the_summary_matches_a_hand_check() -> None:
    law = _anchored(paper_trajectory(), drag=1.0)
    r = _check(law)
    assert r.samples == (5 + 20) * 100 + 1
    assert r.min_height_m == pytest.approx(0.0, abs=1e-9)  # the transfer starts at the start
    assert r.max_height_m == pytest.approx(1.0, abs=1e-6)  # the route is 1 m up
    assert 1.5 < r.max_horizontal_m <= 2.0 + 1e-9  # |x| ≤ 2 m (the paper's p_d)
    # independent: max over the same samples of |p̈ + k_d ṗ| in x, y, by finite differences
    t = np.arange(r.samples) / 100.0
    _, vel, acc = _by_differences(law, t, 2)
    r_xy = np.abs((acc + 1.0 * vel)[2:-2, :2]).max()
    assert r.r_xy_needed == pytest.approx(r_xy, rel=0.02)


def test_with_the_drag_estimated_the_route_is_checked_for_every_drag_in_its_bounds() -> None:
    """``drag_max`` = 2: the estimate may feed forward any ``k_d`` in [0, 2], so the box the route
    needs is the larger of ``|p̈|`` and ``|p̈ + 2 ṗ|`` per axis (independently, by finite
    differences of the route); with ``drag_max`` = 8 the paper's route needs more than the
    flight preset's ``r_xy`` = 7 m/s² and is refused before anything moves."""
    law = FlightLaw(
        _flight_controller(),
        paper_trajectory(),
        FlightConfig(drag_per_mass=1.0, drag_max=2.0),
    )
    law.start(0.0, np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]))
    r = _check(law)
    t = np.arange(r.samples) / 100.0
    _, vel, acc = _by_differences(law, t, 2)
    need = np.maximum(np.abs(acc), np.abs(acc + 2.0 * vel))[2:-2]
    assert r.r_xy_needed == pytest.approx(need[:, :2].max(), rel=0.02)
    assert r.r_xy_needed > 1.5 * np.abs(acc + 1.0 * vel)[2:-2, :2].max()  # not the prior's
    wide = FlightLaw(
        _flight_controller(), paper_trajectory(), FlightConfig(drag_per_mass=1.0, drag_max=8.0)
    )
    wide.start(0.0, np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]))
    with pytest.raises(RouteRejected, match="horizontal acceleration"):
        _check(wide)


def test_a_hover_below_the_start_is_refused() -> None:
    with pytest.raises(RouteRejected, match="below the start"):
        _check(_anchored(Setpoint((0.0, 0.0, -5.0))), 10.0)


def test_ned_style_waypoints_are_refused() -> None:
    route = WaypointRoute([[0, 0, 1.0], [0, 0, -2.0]], speed_m_s=0.5)
    with pytest.raises(RouteRejected, match="below the start"):
        _check(_anchored(route), 10.0)


def test_a_route_below_the_ground_margin_is_refused() -> None:
    with pytest.raises(RouteRejected, match="ground margin"):
        _check(_anchored(Setpoint((0.0, 0.0, 0.2))), 10.0)


def test_a_circle_too_tight_for_the_laws_bound_on_g_is_refused() -> None:
    # r (2π/P)² = 3 (2π/4)² = 7.40 m/s² > r_xy = 7 m/s² (the flight preset's box)
    with pytest.raises(RouteRejected, match=r"horizontal acceleration"):
        _check(_anchored(circle(radius_m=3.0, period_s=4.0)))
    # 1 (2π/10)² = 0.39 m/s²: inside
    r = _check(_anchored(circle(radius_m=1.0, period_s=10.0)))
    assert r.r_xy_needed < 4.0


def test_a_route_beyond_the_geofence_is_refused() -> None:
    with pytest.raises(RouteRejected, match="geofence"):
        _check(
            _anchored(circle(radius_m=20.0, period_s=200.0)), 20.0, SafetyLimits(fence_xy_m=15.0)
        )


# -- issue 23 item 6: the edges mutation testing showed untested ---------------------------------
class _BlowsUp:
    """Holds 1 m up, then from route time 2 s on its acceleration is NaN (a broken route)."""

    def sample_floats(self, t_s: float) -> Any:
        z = (0.0, 0.0, 0.0)
        acc = (math.nan, 0.0, 0.0) if t_s >= 2.0 else z
        return ((0.0, 0.0, 1.0), z, acc, z, z)

    def sample(self, t_s: float) -> Reference:
        return Reference(*(np.array(x) for x in self.sample_floats(float(t_s))))


@pytest.mark.parametrize(
    ("duration_s", "rate_hz"),
    [(0.0, 100.0), (-1.0, 100.0), (math.inf, 100.0), (math.nan, 100.0), (10.0, 0.0), (10.0, -1.0)],
)
def test_a_route_duration_or_rate_that_is_not_positive_and_finite_is_refused(
    duration_s: float, rate_hz: float
) -> None:
    with pytest.raises(RouteRejected, match="route duration must be finite and > 0 s"):
        check_route(
            _anchored(paper_trajectory()), (0.0, 0.0, 0.0), duration_s, rate_hz, SafetyLimits()
        )


def test_half_a_second_at_half_a_hertz_is_a_route() -> None:
    """(5 s transfer + 0.5 s) × 0.5 Hz: ⌈2.75⌉ + 1 = 4 samples."""
    r = check_route(_anchored(Setpoint((0.0, 0.0, 1.0))), (0.0, 0.0, 0.0), 0.5, 0.5, SafetyLimits())
    assert r.samples == 4


def test_a_route_flown_from_a_start_50_m_up_is_measured_from_the_start() -> None:
    """The vehicle 50 m up its NED frame: the route's extents are relative to it."""
    law = FlightLaw(_flight_controller(), paper_trajectory(), FlightConfig(drag_per_mass=1.0))
    law.start(0.0, np.array([0.0, 0.0, -50.0]), np.array([1.0, 0.0, 0.0, 0.0]))
    r = check_route(law, (0.0, 0.0, 50.0), 20.0, 100.0, SafetyLimits())
    assert r.min_height_m == pytest.approx(0.0, abs=1e-9)
    assert r.max_height_m == pytest.approx(1.0, abs=1e-6)


def test_a_route_that_is_not_finite_is_refused_with_the_time() -> None:
    """Broken from its own time 2 s: the start segment's ramp runs it on σ(t), σ(4 s) =
    4 s × ∫₀¹ smoothstep = 2 s, so the route clock reads 4.00 s when it breaks."""
    with pytest.raises(RouteRejected, match=r"^the route is not finite at t = 4\.00 s$"):
        _check(_anchored(_BlowsUp()), 10.0)


def test_half_a_metre_below_the_start_is_below_the_start() -> None:
    # the lowest point is where the 5 s transfer ends: route time 0
    with pytest.raises(RouteRejected, match=r"goes 0\.50 m below the start at t = 0\.00 s "):
        _check(_anchored(Setpoint((0.0, 0.0, -0.5))), 10.0)


@pytest.mark.parametrize("height_m", [0.3, 0.301])
def test_a_route_on_the_ground_margin_passes_whatever_the_transfer_did(height_m: float) -> None:
    """Exactly at the 0.3 m margin is not below it; and the transfer's samples (below the
    margin until its very end: 0.304 m × 0.301 / 0.31 at 4 s) are not held to it."""
    r = _check(_anchored(Setpoint((0.0, 0.0, height_m))), 10.0)
    assert r.min_height_m == pytest.approx(0.0, abs=1e-9)  # the transfer starts at the start


def test_the_geofence_edges_are_inside_and_height_is_not_horizontal() -> None:
    """15 m east with a 15 m fence, 10 m up with a 10 m ceiling: on the fence, inside; 12 m up
    under a 15 m ceiling is not 12 m horizontally (the 10 m fence is horizontal only)."""

    def slow(sp: tuple[float, float, float]) -> FlightLaw:  # a 30 s transfer: a gentle one
        law = FlightLaw(_flight_controller(), Setpoint(sp), FlightConfig(takeoff_s=30.0))
        law.start(0.0, np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]))
        return law

    lim = SafetyLimits(fence_xy_m=15.0, fence_up_m=10.0)
    for sp in ((15.0, 0.0, 1.0), (0.0, -15.0, 1.0), (0.0, 0.0, 10.0)):
        r = _check(slow(sp), 10.0, lim)
        assert max(r.max_horizontal_m, r.max_height_m) == pytest.approx(max(map(abs, sp)))
    lim = SafetyLimits(fence_xy_m=10.0, fence_up_m=15.0)
    r = _check(slow((0.0, 0.0, 12.0)), 10.0, lim)
    assert r.max_horizontal_m == pytest.approx(0.0, abs=1e-12)


def test_leaving_the_geofence_names_where_and_when() -> None:
    """A hold 16 m ahead of a vehicle facing north (the route's x is the start heading: north,
    ENU y): |y| first reaches 16 m where the transfer ends (route time 0)."""
    with pytest.raises(RouteRejected, match=r"at t = 0\.00 s: \+0\.0, \+16\.0, \+1\.0 m"):
        _check(_anchored(Setpoint((16.0, 0.0, 1.0))), 10.0)


def _climb(speed_m_s: float):  # type: ignore[no-untyped-def]
    """A climb from 1 m to 6 m at ``speed_m_s``, with drag 1 /s (so g_z needs k_d ż too)."""
    return _anchored(WaypointRoute([[0, 0, 1.0], [0, 0, 6.0]], speed_m_s=speed_m_s), drag=1.0)


def test_the_vertical_need_matches_finite_differences_and_sets_the_cone() -> None:
    """r_z = max |z̈ + k_d ż| by finite differences of the route itself; past the declared
    r_z = 3.5 it widens Proposition 2's cone: α⋆ = arccos(a / √(a² + 2 b²)) with
    a = g − r_z − u∞_z, b = r_xy + u∞_xy (the flight preset: u∞_z = 2.25, u∞_xy = 4.5,
    r_xy = 7)."""
    law = _climb(1.3)
    r = _check(law)
    t = np.arange(r.samples) / 100.0
    z = np.array([law.reference(x).position[2] for x in t])
    vz = np.gradient(z, t)
    az = np.gradient(vz, t)
    assert r.r_z_needed == pytest.approx(np.abs(az + vz)[2:-2].max(), rel=0.02)
    assert r.r_z_needed > 3.5  # beyond the declared box: the cone is the route's
    a = G - r.r_z_needed - 2.25
    b = 7.0 + 4.5
    assert r.alpha_star_deg == pytest.approx(math.degrees(math.acos(a / math.hypot(a, b, b))))


def test_the_paper_route_keeps_the_flight_presets_cone() -> None:
    """Inside the declared box the cone is the preset's: α⋆ = arccos(4.06 / √(4.06² + 2 · 11.5²))
    = 76.0° (vt_offboard/control/presets.py, worked by hand)."""
    r = _check(_anchored(paper_trajectory(), drag=1.0))
    assert r.alpha_star_deg == pytest.approx(76.0, abs=0.05)


def test_a_climb_beyond_assumption_9_is_refused() -> None:
    """Assumption (9) with the 0.9 margin: |g_z − g| ≤ 0.9 (g − u∞_z) = 0.9 (9.80665 − 2.25)
    = 6.80 m/s²; a 1.7 m/s climb with drag needs 8.0 (a 1.5 m/s one 6.6: it passes)."""
    with pytest.raises(RouteRejected, match=r"vertical acceleration .* allows 6\.80 m/s²"):
        _check(_climb(1.7))
    r = _check(_climb(1.5))
    assert 6.0 < r.r_z_needed < 6.8


def test_an_unanchored_law_is_a_programming_error() -> None:
    law = FlightLaw(_flight_controller(), paper_trajectory(), FlightConfig())
    with pytest.raises(RuntimeError, match=r"needs an anchored law \(FlightLaw\.start\)"):
        _check(law, 10.0)


def test_a_dip_below_the_ground_margin_reports_its_lowest_point() -> None:
    """1 m, down to 0.1 m, back to 1 m: the lowest point (0.10 m) is the one named."""
    route = WaypointRoute([[0, 0, 1.0], [0, 0, 0.1], [0, 0, 1.0]], speed_m_s=0.3)
    law = _anchored(route)
    with pytest.raises(RouteRejected, match=r"the route is 0\.10 m above the start at t = ") as e:
        _check(law)
    # the time named is the route's (after the 5 s transfer) at the lowest sample
    t = np.arange(5.0, 25.0, 0.01)
    z = np.array([law.reference(x).position[2] for x in t])
    said = float(str(e.value).split("at t = ")[1].split(" s,")[0])
    assert said == pytest.approx(t[np.argmin(z)] - 5.0, abs=0.011)


def test_a_circle_needing_between_7_and_8_m_s2_is_refused() -> None:
    """r (2π/P)² = 1 × (2π/2.3)² = 7.46 m/s² > r_xy = 7 (the bound, not a metre more)."""
    with pytest.raises(RouteRejected, match=r"needs 7\.4[0-9] m/s² of horizontal"):
        _check(_anchored(circle(radius_m=1.0, period_s=2.3)))


def test_the_vertical_refusal_names_when_the_need_peaks() -> None:
    """The time in the message is where |z̈ + k_d ż| peaks, by finite differences."""
    law = _climb(1.7)
    with pytest.raises(RouteRejected, match="vertical acceleration") as err:
        _check(law)
    t = np.arange(2501) / 100.0
    z = np.array([law.reference(x).position[2] for x in t])
    vz = np.gradient(z, t)
    need = np.abs(np.gradient(vz, t) + vz)
    t_peak = t[2:-2][np.argmax(need[2:-2])] - 5.0  # route clock: after the 5 s transfer
    said = float(str(err.value).split("(at t = ")[1].split(" s)")[0])
    assert said == pytest.approx(t_peak, abs=0.03)


def test_the_observers_bound_is_part_of_the_box_and_of_the_cone() -> None:
    """With the disturbance observer on, ``g`` carries ``−ŵ``, ``|ŵ_i| ≤ b_i`` (b = (3, 2),
    the flight preset's): a circle of 1 m at P = 3.2 s needs 1 × (2π/3.2)² = 3.86 m/s², inside
    r_xy = 7 alone, but 3.86 + 3 = 6.86 with ŵ (still in), and one at P = 2.9 s needs
    4.69 + 3 = 7.69 > 7: refused, naming the observer. Vertically, a hover needs the
    transfer's |z̈| (1 m in 5 s, no drag here) plus b_z = 2 (in r_z = 3.5: the preset's cone)."""

    def law(period_s: float, bw: float) -> FlightLaw:
        cfg = FlightConfig(disturbance_bw=bw)
        f = FlightLaw(_flight_controller(), circle(radius_m=1.0, period_s=period_s), cfg)
        f.start(0.0, np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]))
        return f

    off = _check(law(3.2, 0.0))
    on = _check(law(3.2, 4.5))
    assert off.r_xy_needed == pytest.approx((2 * math.pi / 3.2) ** 2, rel=1e-3)
    assert on.r_xy_needed == pytest.approx(off.r_xy_needed + 3.0, rel=1e-9)
    assert on.r_z_needed == pytest.approx(off.r_z_needed + 2.0, rel=1e-9)
    assert on.w_bound_m_s2 == (3.0, 2.0) and off.w_bound_m_s2 == (0.0, 0.0)
    assert on.r_z_needed < 3.5 and on.alpha_star_deg == pytest.approx(76.0, abs=0.05)
    # ŵ̇, ŵ̈'s bounds 2b/τ, 4b/τ² (τ = 0.2 s: 30, 20 and 300, 200) on top of the route's ġ, g̈
    assert on.g_dot_max == pytest.approx(off.g_dot_max + 30.0, rel=1e-9)
    assert on.g_ddot_max == pytest.approx(off.g_ddot_max + 300.0, rel=1e-9)
    _check(law(2.9, 0.0))  # alone: in
    with pytest.raises(RouteRejected, match=r"needs 7\.6[0-9] m/s² .*observer's bound 3 "):
        _check(law(2.9, 4.5))


@pytest.mark.parametrize(("drag_max", "tau_s"), [(0.8, 0.25), (2.0, 10.0), (0.0, 0.25)])
def test_the_drag_estimates_rates_bound_g_dot_and_g_ddot(drag_max: float, tau_s: float) -> None:
    """With the drag estimated in [0, k_max] (τ_d its stages), the summary's bounds are the
    module docstring's: max |ġ_i| ≤ max over k ∈ {0, k_max} of |p⃛ + k p̈| + (k_max/τ_d) |ṗ|,
    max |g̈_i| ≤ max |p⁗ + k p⃛| + 2 (k_max/τ_d) |p̈| + (2 k_max/τ_d²) |ṗ|, here with p's
    derivatives by finite differences of the route's positions (a 1 m circle, P = 6 s, after
    its 5 s transfer). τ_d = 0.25 s: the estimate's rates dominate; 10 s: the route's terms.
    k_max = 0: the drag is the setting (0.5 /s), no estimate, no rates: the route's alone."""
    cfg = FlightConfig(drag_per_mass=0.5, drag_max=drag_max, drag_tau_s=tau_s)
    ends = (0.0, drag_max) if drag_max > 0 else (0.5, 0.5)
    law = FlightLaw(_flight_controller(), circle(radius_m=1.0, period_s=6.0), cfg)
    law.start(0.0, np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]))
    r = _check(law)
    t = np.arange(r.samples) / 100.0
    _, v, a, j, s = _by_differences(law, t, 4)
    kdot, kddot = drag_max / tau_s, 2.0 * drag_max / tau_s**2
    g_dot = np.maximum(*(np.abs(j + k * a) for k in ends)) + kdot * np.abs(v)
    g_ddot = np.maximum(*(np.abs(s + k * j) for k in ends))
    g_ddot = g_ddot + 2.0 * kdot * np.abs(a) + kddot * np.abs(v)
    assert r.g_dot_max == pytest.approx(g_dot[4:-4].max(), rel=2e-3)
    assert r.g_ddot_max == pytest.approx(g_ddot[4:-4].max(), rel=2e-3)


def test_the_observers_horizontal_bound_is_added_on_x_and_y_its_vertical_on_z() -> None:
    """A hover 1 m east and 1 m up (the route's y is west for a vehicle facing north): the
    transfer moves along ENU x and z only, so y needs nothing of its own. With the observer
    (b = (3, 2) m/s²) each horizontal axis needs b_xy = 3 more, z needs b_z = 2 more:
    r_xy = max |ẍ| + 3 (finite differences), not b_z on x (r_xy = max(|ẍ| + 2, 3))."""

    def law(bw: float) -> FlightLaw:
        f = FlightLaw(
            _flight_controller(), Setpoint((0.0, -1.0, 1.0)), FlightConfig(disturbance_bw=bw)
        )
        f.start(0.0, np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]))
        return f

    on = _check(law(4.5), 10.0)
    off = law(0.0)
    t = np.arange(on.samples) / 100.0
    p = np.array([off.reference(x).position for x in t])
    acc = np.gradient(np.gradient(p, t, axis=0), t, axis=0)[2:-2]
    assert np.abs(acc[:, 1]).max() < 1e-9 and np.abs(acc[:, 0]).max() > 0.1
    assert on.r_xy_needed == pytest.approx(np.abs(acc[:, 0]).max() + 3.0, rel=2e-3)
    assert on.r_z_needed == pytest.approx(np.abs(acc[:, 2]).max() + 2.0, rel=2e-3)


def test_the_refusals_name_the_observer_only_when_it_is_on_and_its_own_bound() -> None:
    """Without the observer the horizontal refusal says nothing of it; with it on, the vertical
    refusal names b_z = 2 m/s² (not b_xy = 3): a 1.7 m/s climb needs 8.0 alone."""
    with pytest.raises(RouteRejected, match=r"of horizontal acceleration \(at t = ") as e:
        _check(_anchored(circle(radius_m=1.0, period_s=2.3)))
    assert "observer" not in str(e.value)
    law = FlightLaw(
        _flight_controller(),
        WaypointRoute([[0, 0, 1.0], [0, 0, 6.0]], speed_m_s=1.7),
        FlightConfig(drag_per_mass=1.0, disturbance_bw=4.5),
    )
    law.start(0.0, np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]))
    with pytest.raises(RouteRejected, match="observer's bound 2 m/s², its disturbance_max"):
        _check(law)


def test_the_horizontal_refusal_names_when_the_need_peaks() -> None:
    """3 m east in a 2 s transfer with drag 1 /s: |p̈ + k_d ṗ| peaks once, while accelerating
    (the drag adds to it then, takes from it when braking); the time named is that peak's on
    the route's clock (negative: in the transfer), by finite differences of the route."""
    law = FlightLaw(
        _flight_controller(),
        Setpoint((0.0, -3.0, 1.0)),
        FlightConfig(drag_per_mass=1.0, takeoff_s=2.0),
    )
    law.start(0.0, np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]))
    with pytest.raises(RouteRejected, match="horizontal acceleration") as err:
        _check(law, 5.0)
    t = np.arange(701) / 100.0
    _, v, a = _by_differences(law, t, 2)
    need = np.abs(a + v)[2:-2, :2].max(axis=1)
    assert need.max() > 7.0
    said = float(str(err.value).split("(at t = ")[1].split(" s)")[0])
    assert said == pytest.approx(t[2:-2][np.argmax(need)] - 2.0, abs=0.03)
