"""The safety policy as a table, without sockets: ``Pilot.decide(estimate, now, landed_state)``.

Each row hands the pilot an estimate (NED/FRD, as telemetry gives it) at an autopilot time and
checks the action, the reason and the command. Hand-worked: at rest on the reference at the
start of the transfer, ``g(t) = g e3`` and ``u = 0``, so ``T^cl = g`` and the normalised thrust
is the hover thrust exactly, with zero body rates; a level command at heading ψ is the
quaternion ``(cos ψ/2, 0, 0, sin ψ/2)``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from vt_offboard.config import build_controller
from vt_offboard.errors import InvalidStateError
from vt_offboard.flight import FlightConfig, FlightLaw
from vt_offboard.mavlink.telemetry import Estimate
from vt_offboard.pilot import TYPE_MASK_ATTITUDE, TYPE_MASK_RATES, AttitudeTarget, Pilot
from vt_offboard.supervisor import Action, SafetyLimits, Supervisor
from vt_offboard.trajectory import Setpoint

G = 9.80665
HOVER = 0.49
IN_AIR, ON_GROUND = mavlink.MAV_LANDED_STATE_IN_AIR, mavlink.MAV_LANDED_STATE_ON_GROUND


def _pilot(limits: SafetyLimits | None = None, **kw: Any) -> Pilot:
    law = FlightLaw(
        build_controller(g=G),
        Setpoint((0.0, 0.0, 1.0)),
        FlightConfig(hover_thrust=HOVER, estimate_hover=False),
    )
    law.start(0.0, np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]))
    sup = Supervisor(limits or SafetyLimits())
    sup.arm_fence(np.zeros(3))
    return Pilot(law, sup, **kw)


def _est(t: float, pos_ned: tuple[float, float, float] = (0.0, 0.0, 0.0), **kw: Any) -> Estimate:
    e = Estimate()
    e.t_att_s = e.t_rates_s = kw.get("t_att", t)
    e.t_pos_s = kw.get("t_pos", t)
    e.position_ned = np.array(pos_ned, dtype=float)
    e.q_wxyz = np.array(kw.get("q", (1.0, 0.0, 0.0, 0.0)), dtype=float)
    return e


def test_at_rest_on_the_reference_it_flies_hover_thrust_and_zero_rates() -> None:
    d = _pilot().decide(_est(0.0), 0.0, ON_GROUND)
    assert d.action is Action.FLY and d.reason == ""
    assert d.command is not None and d.command.type_mask == TYPE_MASK_RATES
    assert d.command.thrust_norm == pytest.approx(HOVER, abs=1e-12)
    assert d.command.rates_frd == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
    assert d.cycle is not None


def test_no_attitude_yet_falls_back_to_a_level_hover_command() -> None:
    e = _est(0.0)
    e.t_att_s = e.t_rates_s = -math.inf
    d = _pilot().decide(e, 0.0, ON_GROUND)
    assert d.action is Action.FALLBACK and d.reason == "no attitude yet"
    assert d.command is not None and d.command.type_mask == TYPE_MASK_ATTITUDE
    assert d.command.thrust_norm == HOVER
    assert d.cycle is None  # the law did not run


def test_stale_data_falls_back_and_lands_once_it_lasted_fallback_s() -> None:
    p = _pilot(SafetyLimits(stale_s=0.2, fallback_s=1.0))
    assert p.decide(_est(0.0), 0.0, IN_AIR).action is Action.FLY
    # the position stops at t = 0: 0.2 s later it is stale (0.21 > 0.2)
    timeline = [(0.19, Action.FLY), (0.21, Action.FALLBACK), (1.0, Action.FALLBACK)]
    timeline += [(1.20, Action.FALLBACK), (1.22, Action.LAND)]  # fallback since 0.21: 1.01 s
    for t, want in timeline:
        d = p.decide(_est(t, t_pos=0.0), t, IN_AIR)
        assert d.action is want, (t, d)
    assert "stale position" in d.reason and "for 1.01 s" in d.reason
    assert d.command is None  # LAND: no setpoint, the bridge hands over


def test_fresh_data_ends_a_fallback_and_restarts_its_timer() -> None:
    p = _pilot(SafetyLimits(stale_s=0.2, fallback_s=1.0))
    assert p.decide(_est(0.5, t_pos=0.0), 0.5, IN_AIR).action is Action.FALLBACK
    assert p.decide(_est(0.9), 0.9, IN_AIR).action is Action.FLY
    # stale again from 1.2 s: 1.0 s later it is still a fallback (not 1.7 s since 0.5)
    assert p.decide(_est(1.2, t_pos=0.9), 1.2, IN_AIR).action is Action.FALLBACK
    assert p.decide(_est(2.19, t_pos=0.9), 2.19, IN_AIR).action is Action.FALLBACK
    assert p.decide(_est(2.21, t_pos=0.9), 2.21, IN_AIR).action is Action.LAND


def test_a_tilt_beyond_the_cone_lands_at_once() -> None:
    a = math.radians(50.0)  # roll 50° about north
    d = _pilot().decide(_est(0.0, q=(math.cos(a / 2), math.sin(a / 2), 0.0, 0.0)), 0.0, IN_AIR)
    assert d.action is Action.LAND and "tilt 50.0°" in d.reason


def test_leaving_the_geofence_lands_at_once() -> None:
    d = _pilot(SafetyLimits(fence_xy_m=15.0)).decide(_est(0.0, (16.0, 0.0, -1.0)), 0.0, IN_AIR)
    # 16 m north is ENU y = +16
    assert d.action is Action.LAND and "geofence: +0.0, +16.0, +1.0 m" in d.reason


def test_a_state_the_law_refuses_falls_back_then_lands_after_fallback_s(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    p = _pilot(SafetyLimits(fallback_s=0.5))

    def refuse(*_a: Any, **_k: Any) -> Any:
        raise InvalidStateError("ξ ≥ ε")

    monkeypatch.setattr(p.law, "step", refuse)
    d0 = p.decide(_est(0.0), 0.0, IN_AIR)
    assert d0.action is Action.FALLBACK and "law refused the state: ξ ≥ ε" in d0.reason
    assert d0.command is not None and d0.command.type_mask == TYPE_MASK_ATTITUDE
    assert p.decide(_est(0.49), 0.49, IN_AIR).action is Action.FALLBACK
    assert p.decide(_est(0.5), 0.5, IN_AIR).action is Action.LAND


def test_a_tracking_error_beyond_the_limit_lands() -> None:
    # 2.5 m east of a reference at the start point, inside the fence: error 2.5 m > 2 m
    d = _pilot(SafetyLimits(max_error_m=2.0)).decide(_est(0.0, (0.0, 2.5, 0.0)), 0.0, IN_AIR)
    assert d.action is Action.LAND and "tracking error 2.50 m" in d.reason
    assert d.cycle is not None  # the law ran: its evaluation is logged


@pytest.mark.parametrize(("guid", "thrust"), [(0, 0.5), (8, HOVER), (None, 0.5)])
def test_ardupilot_level_thrust_follows_guid_options_as_read(
    guid: int | None, thrust: float
) -> None:
    e = _est(0.0)
    e.t_att_s = e.t_rates_s = -math.inf
    d = _pilot(autopilot="ardupilot", guid_options=guid).decide(e, 0.0, IN_AIR)
    assert d.command is not None and d.command.thrust_norm == thrust


def test_prestream_idles_on_the_ground_and_holds_level_aloft() -> None:
    p = _pilot()
    psi = math.radians(90.0)  # facing east
    e = _est(0.0, q=(math.cos(psi / 2), 0.0, 0.0, math.sin(psi / 2)))
    idle = p.prestream(e, mavlink.MAV_LANDED_STATE_ON_GROUND, armed=True)
    assert idle.thrust_norm == 0.0 and idle.type_mask == TYPE_MASK_RATES
    aloft = p.prestream(e, mavlink.MAV_LANDED_STATE_IN_AIR, armed=True)
    assert aloft.type_mask == TYPE_MASK_ATTITUDE and aloft.thrust_norm == HOVER
    assert aloft.q_wxyz == pytest.approx((math.cos(psi / 2), 0.0, 0.0, math.sin(psi / 2)))
    assert p.prestream(e, mavlink.MAV_LANDED_STATE_IN_AIR, armed=False).thrust_norm == 0.0


def test_unknown_landed_state_with_an_armed_vehicle_is_airborne() -> None:
    """No EXTENDED_SYS_STATE yet (landed state 0) and armed: the vehicle may be in the air, so
    the pre-stream holds it level at the hover thrust; zero thrust would drop it."""
    p = _pilot()
    e = _est(0.0)
    unknown = mavlink.MAV_LANDED_STATE_UNDEFINED
    assert unknown == 0
    cmd = p.prestream(e, unknown, armed=True)
    assert cmd.type_mask == TYPE_MASK_ATTITUDE and cmd.thrust_norm == HOVER
    assert p.prestream(e, unknown, armed=False).thrust_norm == 0.0  # disarmed: idle


# -- issue 23 item 6: what mutation testing showed no test looked at -----------------------------
START_NED = (0.0, 0.0, -50.0)  # a start 50 m up the autopilot's NED frame (a hill, a roof)
T_ROUTE = 5.0  # FlightConfig.takeoff_s: the transfer is over, the reference is 1 m above start


def _pilot_at(start_ned: tuple[float, float, float], limits: SafetyLimits | None = None) -> Pilot:
    """:func:`_pilot` anchored (law and fence) at ``start_ned`` instead of the origin."""
    law = FlightLaw(
        build_controller(g=G),
        Setpoint((0.0, 0.0, 1.0)),
        FlightConfig(hover_thrust=HOVER, estimate_hover=False),
    )
    law.start(0.0, np.array(start_ned), np.array([1.0, 0.0, 0.0, 0.0]))
    sup = Supervisor(limits or SafetyLimits())
    sup.arm_fence(np.array(start_ned))
    return Pilot(law, sup)


def _up(pilot: Pilot, height_m: float, t: float, landed: int, vd: float = 0.0) -> Any:
    """One cycle at ``height_m`` above :data:`START_NED` (NED down velocity ``vd``)."""
    e = _est(t, (0.0, 0.0, START_NED[2] - height_m))
    e.velocity_ned = (0.0, 0.0, vd)
    return pilot.decide(e, t, landed)


def test_level_and_idle_commands_are_exactly_the_safe_ones() -> None:
    """Level at heading ψ: q = (cos ψ/2, 0, 0, sin ψ/2), zero rates; idle: the identity
    attitude, zero rates and zero thrust in the rates mask (the rates are flown)."""
    psi = math.radians(60.0)
    lvl = AttitudeTarget.level(psi, 0.4)
    assert lvl.type_mask == TYPE_MASK_ATTITUDE and lvl.thrust_norm == 0.4
    assert lvl.q_wxyz == pytest.approx((math.cos(psi / 2), 0.0, 0.0, math.sin(psi / 2)))
    assert lvl.rates_frd == (0.0, 0.0, 0.0)
    idle = AttitudeTarget.idle()
    assert idle == (TYPE_MASK_RATES, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0)


def test_heights_are_measured_from_a_start_that_is_not_at_the_origin() -> None:
    """Started 50 m up: airborne at 1 m above the start, then on the ground 0.05 m above it
    while the route is 1 m up: ground contact (the heights are relative to the start)."""
    p = _pilot_at(START_NED)
    assert _up(p, 1.0, T_ROUTE, IN_AIR).action is Action.FLY
    d = _up(p, 0.05, T_ROUTE + 0.1, ON_GROUND)
    assert d.action is Action.LAND
    assert d.reason == "ground contact at +0.05 m while the route is 1.00 m up"


def test_a_descent_into_the_ground_above_a_high_start_lands() -> None:
    """0.2 m above the start, sinking at 1 m/s (NED vd = +1): descending into the ground."""
    p = _pilot_at(START_NED)
    assert _up(p, 1.0, T_ROUTE, IN_AIR).action is Action.FLY
    d = _up(p, 0.2, T_ROUTE + 0.1, IN_AIR, vd=1.0)
    assert d.action is Action.LAND and "descending into the ground at 1.00 m/s" in d.reason


def test_a_vehicle_that_never_lifts_off_lands_3_s_after_the_route_rose() -> None:
    """On the ground at the start while the transfer lifts the reference: the no-lift-off guard
    lands it once the route has been above 2 × margin (0.6 m) for more than 3 s."""
    p = _pilot_at(START_NED)
    actions = []
    for k in range(int(12.0 / 0.25)):
        d = _up(p, 0.0, 0.25 * k, ON_GROUND)
        actions.append(d.action)
        if d.action is Action.LAND:
            assert "no lift-off" in d.reason
            break
    assert actions[-1] is Action.LAND
    assert all(a is Action.FLY for a in actions[:-1])


@pytest.mark.parametrize("age_s", [0.125, -0.125])
def test_the_position_is_brought_to_the_cycles_time_by_its_velocity(age_s: float) -> None:
    """A position sample 0.125 s old, moving at (1, 2, −0.5) m/s NED, is where it is now:
    p + 0.125 v (worked by hand below, ENU); a sample stamped after the cycle is not moved."""
    e = _est(10.0, (0.5, 0.25, -1.0), t_pos=10.0 - age_s)
    e.velocity_ned = (1.0, 2.0, -0.5)
    d = _pilot().decide(e, 10.0, IN_AIR)
    assert d.cycle is not None
    want_enu = (0.5, 0.625, 1.0625) if age_s > 0 else (0.25, 0.5, 1.0)
    assert d.cycle.position_enu == pytest.approx(want_enu, abs=1e-12)


def test_the_law_gets_the_accelerometer_only_while_fresh_and_knows_when_airborne(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """What the pilot hands the law (its hover-thrust filter and the observer use both): the
    IMU sample when younger than 0.2 s, else None; airborne when the autopilot says in the air
    or the vehicle is more than 0.3 m above the start."""
    p = _pilot()
    seen: list[tuple[Any, Any]] = []
    step = p.law.step

    def spy(*a: Any, **k: Any) -> Any:
        seen.append((a[5], a[6]))
        return step(*a, **k)

    monkeypatch.setattr(p.law, "step", spy)
    accel = (0.0, 0.0, -9.5)

    def one(now: float, t_imu: float, landed: int, height: float = 0.0) -> tuple[Any, Any]:
        # each call a new attitude sample (the same one twice is held, not run again)
        e = _est(now, (0.0, 0.0, -height), t_att=now - 1e-4 * len(seen))
        e.t_imu_s, e.accel_frd = t_imu, accel
        p.decide(e, now, landed)
        imu, airborne = seen[-1]
        assert isinstance(airborne, bool | np.bool_)  # a flag, never None
        return imu, bool(airborne)

    assert one(10.0, 9.875, IN_AIR) == (accel, True)  # 0.125 s old: fresh
    assert one(0.2, 0.0, IN_AIR)[0] is None  # exactly 0.2 s old: not fresh
    assert one(10.0, -math.inf, IN_AIR)[0] is None  # none yet
    assert one(10.0, 9.875, ON_GROUND, 0.0)[1] is False
    assert one(10.0, 9.875, ON_GROUND, 0.5)[1] is True  # 0.5 m up: airborne whatever it says
    assert one(10.0, 9.875, ON_GROUND, 0.3)[1] is False  # exactly 0.3 m: not above it
    p.supervisor.start_enu = None  # no fence armed: heights are from the NED origin
    assert one(10.0, 9.875, ON_GROUND, 0.5)[1] is True
    assert one(10.0, 9.875, ON_GROUND, 0.25)[1] is False


def test_a_non_finite_setpoint_falls_back_and_counts_toward_fallback_s(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A law that returns NaN thrust (no exception) never reaches the wire: a level hover
    command, the reason, and a land once the fallback has lasted ``fallback_s``."""
    p = _pilot(SafetyLimits(fallback_s=0.5))
    step = p.law.step
    monkeypatch.setattr(p.law, "step", lambda *a, **k: step(*a, **k)._replace(thrust_norm=math.nan))
    d0 = p.decide(_est(0.0), 0.0, IN_AIR)
    assert d0.action is Action.FALLBACK
    assert d0.reason.startswith("law refused the state: non-finite setpoint (rates ")
    assert d0.command is not None and d0.command.type_mask == TYPE_MASK_ATTITUDE
    assert d0.command.thrust_norm == HOVER
    d1 = p.decide(_est(0.5), 0.5, IN_AIR)
    assert d1.action is Action.LAND and d1.reason.endswith("for 0.50 s")


def test_a_fallback_holds_level_at_the_current_heading_and_never_sends_nan() -> None:
    """Stale position, facing east (ψ = 90°): level at ψ with the hover thrust; with a NaN
    attitude the level command would be NaN, so there is none (the bridge sends nothing)."""
    psi = math.radians(90.0)
    q = (math.cos(psi / 2), 0.0, 0.0, math.sin(psi / 2))
    d = _pilot().decide(_est(1.0, t_pos=0.0, q=q), 1.0, IN_AIR)
    assert d.action is Action.FALLBACK and d.command is not None
    assert d.command.q_wxyz == pytest.approx(q) and d.command.thrust_norm == HOVER
    d = _pilot().decide(_est(1.0, t_pos=0.0, q=(math.nan, 0.0, 0.0, 0.0)), 1.0, IN_AIR)
    assert d.action is Action.FALLBACK and d.command is None


def _law_steps(p: Pilot, monkeypatch: pytest.MonkeyPatch) -> list[float]:
    """The times the pilot's law is stepped at, recorded as it runs (the law itself runs)."""
    steps: list[float] = []
    step = p.law.step

    def spy(*a: Any, **k: Any) -> Any:
        steps.append(a[0])
        return step(*a, **k)

    monkeypatch.setattr(p.law, "step", spy)
    return steps


def test_a_cycle_without_a_new_attitude_sample_holds_the_laws_last_command(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The bridge's timer cycle on a late sample: the supervisor judges it at its own time,
    the law does not run again on the old sample (the same command goes out, the law is not
    stepped); once the sample is stale it is the fallback, and a new sample runs the law."""
    p = _pilot()
    steps = _law_steps(p, monkeypatch)
    e = _est(10.0, (0.25, 0.5, -1.0))  # off the reference: a command that is not zero
    first = p.decide(e, 10.0, IN_AIR)
    assert first.action is Action.FLY and first.command is not None
    assert first.command.rates_frd != pytest.approx((0.0, 0.0, 0.0), abs=1e-6)
    again = p.decide(e, 10.03, IN_AIR)  # the timer, 30 ms on, the same sample
    assert again.action is Action.FLY and again.command == first.command
    assert steps == [10.0]
    stale = p.decide(e, 10.0 + 0.25, IN_AIR)  # older than the supervisor's 0.2 s
    assert stale.action is Action.FALLBACK and "stale" in stale.reason, stale.reason
    assert p.decide(_est(10.26, (0.25, 0.5, -1.0)), 10.26, IN_AIR).action is Action.FLY
    assert steps == [10.0, 10.26]


def test_a_fallback_ends_the_hold(monkeypatch: pytest.MonkeyPatch) -> None:
    """One attitude sample throughout: flown (its position 0.15 s old), then the position goes
    stale (0.25 s > 0.2) on a timer cycle: the fallback, the law interrupted; then a position
    arrives, still on that attitude sample: the law runs again, it does not re-send the command
    held from before the fallback."""
    p = _pilot()
    steps = _law_steps(p, monkeypatch)
    pos = (0.25, 0.5, -1.0)
    first = p.decide(_est(10.0, pos, t_att=10.0, t_pos=9.85), 10.0, IN_AIR)
    assert first.action is Action.FLY and not first.held
    fell = p.decide(_est(10.1, pos, t_att=10.0, t_pos=9.85), 10.1, IN_AIR)
    assert fell.action is Action.FALLBACK and "stale" in fell.reason, fell.reason
    fresh = p.decide(_est(10.12, pos, t_att=10.0, t_pos=10.12), 10.12, IN_AIR)
    assert fresh.action is Action.FLY and not fresh.held
    assert steps == [10.0, 10.12]


def test_a_guards_land_is_not_held_the_next_cycle_on_its_sample_is_judged_again(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Sample A flies (0.56 m off the reference 1 m up), sample B is 2.5 m east of it: the
    tracking-error guard lands. A timer cycle on sample B, no new attitude: the hold is for
    a flown command only, so the law runs on B again and the guard lands again; A's command,
    flown before the guard, is not sent."""
    p = _pilot(SafetyLimits(max_error_m=2.0))
    steps = _law_steps(p, monkeypatch)
    a = p.decide(_est(10.0, (0.25, 0.5, -1.0)), 10.0, IN_AIR)
    assert a.action is Action.FLY and a.command is not None
    b = _est(10.02, (0.0, 2.5, -1.0))
    landed = p.decide(b, 10.02, IN_AIR)
    assert landed.action is Action.LAND and "tracking error 2.50 m" in landed.reason
    again = p.decide(b, 10.05, IN_AIR)  # the timer, the same sample B
    assert again.action is Action.LAND and again.command is None and not again.held
    assert "tracking error 2.50 m" in again.reason
    assert steps == [10.0, 10.02, 10.05]


def test_a_nan_attitude_that_passed_the_supervisor_is_refused_by_the_law() -> None:
    """The telemetry rejects a non-finite quaternion; should one reach the pilot, the tilt test
    sees no tilt in it (NaN compares false) and the law refuses the state: a fallback at the
    supervisor's hover thrust, no command with NaN in it, no exception."""
    d = _pilot().decide(_est(1.0, q=(math.nan,) * 4), 1.0, IN_AIR)
    assert d.action is Action.FALLBACK and d.reason.startswith("law refused the state")
    assert d.command is None  # level at a NaN heading is not finite: nothing is sent
