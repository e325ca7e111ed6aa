"""The disturbance observer's one reset rule (issue 23 item 4; :mod:`vt_offboard.flight.law`),
through ``Pilot.decide`` as ``fly`` and ``shadow`` run it: ground contact (not airborne for
``GROUND_HOLD_S`` = 0.5 s on end, or not yet flown) and every cycle that is not the law's (a
fallback) restart it at ``ŵ = 0``; an airborne flicker of the landed state does not.

The vehicle is held 0.2 m up (below the 0.3 m that counts as airborne by height alone, so the
landed state decides) while the reference, a hover 0.5 m up, asks it to climb: the law commands
more than the hover thrust, the position does not move, and the observer reads a downward
push (``ŵ_z < 0``) growing from 0, whatever its exact value. The supervisor's ground guards stay
quiet (the route is not 2 × 0.3 m up). Times are the autopilot's, 100 Hz.
"""

from __future__ import annotations

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from vt_offboard.config import build_controller
from vt_offboard.control.presets import FLIGHT
from vt_offboard.flight import GROUND_HOLD_S, FlightConfig, FlightLaw
from vt_offboard.mavlink.telemetry import Estimate
from vt_offboard.pilot import Pilot
from vt_offboard.supervisor import Action, SafetyLimits, Supervisor
from vt_offboard.trajectory import Setpoint

IN_AIR, ON_GROUND = mavlink.MAV_LANDED_STATE_IN_AIR, mavlink.MAV_LANDED_STATE_ON_GROUND
LOW = (0.0, 0.0, -0.2)  # NED: 0.2 m above the start
DT = 0.01


def _pilot() -> Pilot:
    ctrl = build_controller(**{**FLIGHT, "g_box": tuple(FLIGHT["g_box"])})
    cfg = FlightConfig(estimate_hover=False, disturbance_bw=4.5, takeoff_s=1.0, ramp_s=0.0)
    law = FlightLaw(ctrl, Setpoint((0.0, 0.0, 0.5)), cfg)
    law.start(0.0, np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]))
    sup = Supervisor(SafetyLimits())
    sup.arm_fence(np.zeros(3))
    return Pilot(law, sup)


def _est(t: float, t_pos: float | None = None) -> Estimate:
    e = Estimate()
    e.t_att_s = e.t_rates_s = t
    e.t_pos_s = t if t_pos is None else t_pos
    e.position_ned = np.array(LOW)
    e.q_wxyz = np.array([1.0, 0.0, 0.0, 0.0])
    return e


def _fly(p: Pilot, t0: float, n: int, landed: int) -> tuple[float, list[float]]:
    """``n`` cycles from ``t0`` with the landed state ``landed``: the next time and ŵ_z."""
    w = []
    for k in range(n):
        d = p.decide(_est(t0 + k * DT), t0 + k * DT, landed)
        assert d.action is Action.FLY and d.cycle is not None, d.reason
        w.append(d.cycle.w_hat[2])
    return t0 + n * DT, w


def test_before_the_first_lift_off_the_observer_stays_reset() -> None:
    """On the ground from the start (the take-off's spool-up): ŵ = 0 on every cycle, however
    long, since contact forces are no disturbance to learn."""
    _, w = _fly(_pilot(), 0.0, 200, ON_GROUND)
    assert w == [0.0] * 200


def test_a_flicker_of_the_landed_state_in_flight_keeps_the_estimate() -> None:
    """Airborne 3 s (ŵ_z grows below 0), then ON_GROUND for 0.3 s (< 0.5 s), then IN_AIR: the
    estimate goes on from where it was, never back to 0."""
    p = _pilot()
    t, w_air = _fly(p, 0.0, 300, IN_AIR)
    assert w_air[-1] < -0.05  # an estimate to keep
    t, w_flick = _fly(p, t, round(0.3 / DT), ON_GROUND)
    _, w_after = _fly(p, t, 50, IN_AIR)
    assert all(w < -0.05 for w in w_flick + w_after)


def test_ground_contact_held_for_the_hold_time_resets_the_estimate() -> None:
    """Airborne 3 s, then ON_GROUND: ŵ goes on for GROUND_HOLD_S (0.5 s), then is exactly 0 for
    as long as the contact lasts, and grows again from 0 after lift-off."""
    p = _pilot()
    t, _ = _fly(p, 0.0, 300, IN_AIR)
    n_hold = round(GROUND_HOLD_S / DT)
    t, w_ground = _fly(p, t, n_hold + 30, ON_GROUND)
    assert all(w < -0.05 for w in w_ground[:n_hold])  # (the contact began at its first cycle)
    assert w_ground[n_hold:] == [0.0] * 30
    _, w_up = _fly(p, t, 100, IN_AIR)
    assert w_up[0] == 0.0 and w_up[-1] < -0.05


def test_a_fallback_restarts_the_observer_when_the_law_flies_again() -> None:
    """Airborne 3 s, then one cycle with a stale position (a fallback: level, hover thrust, not
    the law's command), then fresh data: the first flown cycle starts from ŵ = 0."""
    p = _pilot()
    t, w_air = _fly(p, 0.0, 300, IN_AIR)
    assert w_air[-1] < -0.05
    d = p.decide(_est(t, t_pos=t - 1.0), t, IN_AIR)
    assert d.action is Action.FALLBACK
    _, w_after = _fly(p, t + DT, 20, IN_AIR)
    assert w_after[0] == 0.0
    assert -0.05 < w_after[-1] < 0.0  # learning again, from 0
