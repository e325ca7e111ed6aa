"""The safety supervisor, outside the law: decides whether a setpoint may be computed at all.

Rules, in order: no attitude or position yet, stale telemetry (older than ``stale_s`` in the
autopilot's clock), invalid state (rejected samples are never held; the law's own checks raise,
the bridge catches them and reports them with :meth:`Supervisor.refuse`), the tilt cone and the
geofence box around the start. Every reason to fall back (missing or stale data, a state the law
refuses) gives a fallback (level, hover thrust) and shares one timer: if the fallback lasts
``fallback_s``, a land. The tilt cone and the geofence abort to land at once.

In-flight guards, once the law has run (:meth:`Supervisor.guard`): a tracking error beyond
``max_error_m``, ground contact (or a descent into the ground) while the route is above the
ground margin, and a take-off that never leaves the ground abort to land at once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

from numpy.typing import ArrayLike
from pymavlink.dialects.v20 import common as mavlink

from vt_offboard.frames import Vec3, ned_to_enu_floats
from vt_offboard.mavlink.telemetry import Estimate
from vt_offboard.settings.limits import LimitsSettings


class Action(Enum):
    """What the bridge must do this cycle."""

    FLY = "fly"
    FALLBACK = "fallback"  # level, hover thrust; land if it lasts
    LAND = "land"  # abort: switch the autopilot to its land mode now
    #: not a verdict of the supervisor: the bridge's own hand-over, level at the hover thrust
    #: until the autopilot confirms the mode it was handed (the flight log's action 3)
    HANDOVER = "handover"


#: the limits the supervisor applies: the ``[limits]`` settings themselves (declared once, with
#: their defaults and bounds, in :mod:`vt_offboard.settings.limits`)
SafetyLimits = LimitsSettings


@dataclass(frozen=True, slots=True)
class Verdict:
    """The supervisor's decision and why."""

    action: Action
    reason: str = ""


#: the verdict of a cycle that may fly (one object: it carries nothing else)
_FLY = Verdict(Action.FLY)


#: MAV_LANDED_STATEs that say the vehicle is in the air (2 IN_AIR, 3 TAKEOFF, 4 LANDING)
_ALOFT = frozenset(
    (
        mavlink.MAV_LANDED_STATE_IN_AIR,
        mavlink.MAV_LANDED_STATE_TAKEOFF,
        mavlink.MAV_LANDED_STATE_LANDING,
    )
)


class Supervisor:
    """Applies :class:`SafetyLimits` to an estimate at an autopilot time.

    It owns the fallback timer for every reason to fall back. Per cycle the bridge calls
    :meth:`check`; when that says FLY and the law then refuses the state, it calls
    :meth:`refuse` for the same cycle. A FLY verdict not followed by a refusal is a flown cycle:
    it ends the fallback (the next call sees it and restarts the timer).
    """

    def __init__(self, limits: SafetyLimits) -> None:
        limits.check_relations()  # ConfigError: the fields alone were checked when made
        self.limits = limits
        self.start_enu: Vec3 | None = None
        self._fallback_since: float | None = None
        self._fly_pending = False  # the last verdict was FLY and no refusal followed yet
        self._was_airborne = False
        self._up_since: float | None = None
        # cos of the tilt limit, 1e-9 inside: above it the tilt is surely within the cone, and
        # the exact test (acos, in degrees) runs only near or beyond it
        self._n_up_surely_inside = math.cos(math.radians(limits.tilt_max_deg)) + 1e-9

    def arm_fence(self, position_ned: ArrayLike, landed_state: int = 0) -> None:
        """Centre the geofence on the start position (NED, m, the autopilot's local frame).

        A flight that starts in the air (a ``--take-over`` aloft) has lifted off already: the
        lift-off guard is for a take-off from the ground, and would otherwise demand a climb of
        the ground margin above a start that is no ground. In the air takes two independent
        signs: the autopilot's ``landed_state`` not on the ground (IN_AIR, TAKEOFF, LANDING), and
        the start more than ``ground_margin_m`` above the local frame's origin (the EKF's, where
        the vehicle stood at power-up). The landed state alone is not enough: PX4's land
        detector leaves "landed" as soon as the thrust is above idle in a mode without climb-rate
        control (OFFBOARD on rates), and ArduCopter as soon as GUIDED commands thrust, both with
        the vehicle still on the ground; trusting it would switch the guard off there."""
        self.start_enu = ned_to_enu_floats(position_ned)
        aloft_reported = landed_state in _ALOFT
        self._was_airborne = aloft_reported and self.start_enu[2] > self.limits.ground_margin_m

    def check(self, est: Estimate, now_s: float) -> Verdict:
        """The verdict for this cycle."""
        if self._fly_pending:  # the previous cycle flew: its fallback, if any, is over
            self._fallback_since = None
        self._fly_pending = False
        lim = self.limits
        stale = lim.stale_s
        if not (  # every sample fresh (the usual cycle), else the reason (NaN: not fresh)
            now_s - est.t_att_s <= stale
            and now_s - est.t_rates_s <= stale
            and now_s - est.t_pos_s <= stale
        ):
            v = self._data_verdict(est, now_s)
            if v is not None:
                return self._fall_back(v, now_s)
        _, qx, qy, _ = est.q_wxyz
        n_up = 1.0 - 2.0 * (qx * qx + qy * qy)  # e3ᵀ n = the NED z of body z (Section V's n)
        if not n_up > self._n_up_surely_inside:  # near or beyond the cone: the exact test
            tilt = math.degrees(math.acos(max(-1.0, min(1.0, n_up))))
            if tilt > lim.tilt_max_deg:
                why = f"tilt {tilt:.1f}° beyond the {lim.tilt_max_deg:g}° cone"
                return Verdict(Action.LAND, why)
        s = self.start_enu
        if s is not None:
            north, east, down = est.position_ned
            d = (east - s[0], north - s[1], -down - s[2])
            if (
                abs(d[0]) > lim.fence_xy_m
                or abs(d[1]) > lim.fence_xy_m
                or not -lim.fence_down_m <= d[2] <= lim.fence_up_m
            ):
                return Verdict(
                    Action.LAND,
                    f"geofence: {d[0]:+.1f}, {d[1]:+.1f}, {d[2]:+.1f} m from the start (ENU)",
                )
        self._fly_pending = True
        return _FLY

    def refuse(self, reason: str, now_s: float) -> Verdict:
        """The law refused this cycle's state (after a FLY verdict): fall back, and land once the
        fallback, whatever its reasons, has lasted ``fallback_s``."""
        self._fly_pending = False
        return self._fall_back(f"law refused the state: {reason}", now_s)

    def guard(
        self,
        error_m: float,
        height_m: float,
        climb_m_s: float,
        ref_height_m: float,
        on_ground: bool,
        t_traj_s: float,
    ) -> Verdict | None:
        """In-flight guards after the law has run; None when the flight may go on.

        ``height_m``/``ref_height_m``: the vehicle's and the reference's height above the start
        (m, up), ``climb_m_s`` the vertical velocity (m/s, up), ``on_ground`` the autopilot's
        landed state, ``t_traj_s`` the route's clock (negative during the transfer)."""
        lim = self.limits
        if error_m > lim.max_error_m:
            why = f"tracking error {error_m:.2f} m beyond the {lim.max_error_m:g} m limit"
            return Verdict(Action.LAND, why)
        up = ref_height_m > 2 * lim.ground_margin_m  # the route wants the vehicle well up
        if height_m > lim.ground_margin_m and not on_ground:
            self._was_airborne = True
        low = height_m < lim.ground_margin_m
        if up and self._was_airborne and on_ground and low:
            return Verdict(
                Action.LAND,
                f"ground contact at {height_m:+.2f} m while the route is {ref_height_m:.2f} m up",
            )
        if up and self._was_airborne and low and climb_m_s < -0.5:
            return Verdict(
                Action.LAND,
                f"descending into the ground at {-climb_m_s:.2f} m/s, {height_m:.2f} m up, "
                f"the route {ref_height_m:.2f} m up",
            )
        if up and not self._was_airborne:
            if self._up_since is None:
                self._up_since = t_traj_s
            elif t_traj_s - self._up_since > 3.0:
                return Verdict(
                    Action.LAND,
                    f"no lift-off: still {height_m:+.2f} m up 3 s after the route rose above "
                    f"{2 * lim.ground_margin_m:g} m",
                )
        return None

    def _fall_back(self, reason: str, now_s: float) -> Verdict:
        """FALLBACK for ``reason``, or LAND when the fallback has lasted ``fallback_s``."""
        if self._fallback_since is None:
            self._fallback_since = now_s
        lasted = now_s - self._fallback_since
        if lasted >= self.limits.fallback_s:
            return Verdict(Action.LAND, f"{reason} for {lasted:.2f} s")
        return Verdict(Action.FALLBACK, reason)

    def _data_verdict(self, est: Estimate, now_s: float) -> str | None:
        if not est.has_attitude:
            return "no attitude yet"
        if not est.has_position:
            return "no position estimate"
        age_att = now_s - est.t_att_s
        age_rates = now_s - est.t_rates_s
        age_pos = now_s - est.t_pos_s
        ages = {"attitude": age_att, "body rates": age_rates, "position": age_pos}
        for which, age in ages.items():  # a NaN age first: max() would drop one not first
            if not math.isfinite(age):
                return f"stale {which} ({age:.3f} s old > {self.limits.stale_s:g} s)"
        worst = max(age_att, age_rates, age_pos)
        if worst > self.limits.stale_s:
            which = next(k for k, a in ages.items() if a == worst)
            return f"stale {which} ({worst:.3f} s old > {self.limits.stale_s:g} s)"
        return None
