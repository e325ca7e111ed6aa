"""Pre-flight check of the whole route, before anything moves.

The route the bridge will fly (the start segment, then the trajectory, anchored where the
vehicle is) is sampled at the law's rate and checked against the safety limits and the law's
own assumptions:

- every sample finite;
- never below the start during the take-off transfer, and at least ``ground_margin_m`` above
  it on the route itself (a route given in NED by mistake, ``z = −2``, is caught here);
- inside the geofence box around the start (ENU, ``fence_xy_m``, ``fence_down_m``,
  ``fence_up_m``);
- ``g(t) = g e3 + p̈_d + k_d ṗ_d`` (the paper's g of Section V plus the drag feed-forward of the
  flight extensions; when the drag is estimated in flight, for every ``k_d`` in the estimate's
  bounds ``[0, drag_max]``: the worst is at one end) within assumption (2)'s box horizontally
  (``|g_x|, |g_y| ≤ r_xy``, the law's declared ``g_box``), and vertically within what
  assumption (9) leaves (``|g_z − g| < g − u∞_z``: thrust never has to vanish). Past the
  declared ``r_z`` the law still works but Proposition 2's cone is wider: the check reports the
  cone for the route's actual box.
- with the disturbance observer on, ``g`` also carries ``−ŵ``, which no route sample shows:
  its bound ``b`` (:func:`~vt_offboard.flight.observer_bounds`, ``|ŵ_i| ≤ b_i`` at every time)
  is added to the route's need on every axis, so the box checked and the cone reported are
  those of ``g + ŵ``'s worst case (the paper's (2) and (9) for the estimated system). The
  bounds of ``ġ`` and ``g̈`` (assumption (2) asks them bounded) are reported the same way: the
  route's, the drag estimate's rates (``|k̂̇_d| ≤ k_max/τ_d``, ``|k̂̈_d| ≤ 2 k_max/τ_d²``,
  :class:`~vt_offboard.flight.DragEstimator`) times the reference's velocity and acceleration,
  and ŵ's ``2b/τ``, ``4b/τ²``.

Pure: a function of the law, the anchor and the limits; the bridge calls it before arming and
refuses with the reason (exit 2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vt_offboard.errors import ConfigError
from vt_offboard.flight import FlightLaw
from vt_offboard.supervisor import SafetyLimits

#: margin on assumption (9)'s vertical bound: |g_z − g| ≤ 0.9 (g − u∞_z)
_Z_MARGIN = 0.9


class RouteRejected(ConfigError):
    """The route breaks a safety limit or the law's assumptions (exit 2, before arming)."""


@dataclass(frozen=True, slots=True)
class RouteSummary:
    """What the route needs: extents relative to the start (ENU, m), the box of g it needs
    (m/s², the observer's bound ``w_bound_m_s2`` (xy, z) included), the cone angle of
    Proposition 2 for that box (deg), the samples checked, and the largest ``|ġ_i|`` (m/s³) and
    ``|g̈_i|`` (m/s⁴) ``g(t)`` may take (the route's, the drag estimate's and ŵ's)."""

    min_height_m: float
    max_height_m: float
    max_horizontal_m: float
    r_xy_needed: float
    r_z_needed: float
    alpha_star_deg: float
    samples: int
    w_bound_m_s2: tuple[float, float] = (0.0, 0.0)
    g_dot_max: float = 0.0
    g_ddot_max: float = 0.0


def check_route(
    law: FlightLaw,
    start_enu: tuple[float, float, float],
    duration_s: float,
    rate_hz: float,
    limits: SafetyLimits,
) -> RouteSummary:
    """Sample the anchored route of ``law`` (``law.start`` was called) over the transfer and
    ``duration_s`` of route at ``rate_hz``; raise :class:`RouteRejected` with the first reason.

    ``start_enu`` is where the vehicle is (the geofence's centre, ENU, m)."""
    a = law.anchor
    if a is None:
        raise RuntimeError("check_route needs an anchored law (FlightLaw.start)")
    if not (math.isfinite(duration_s) and duration_s > 0 and rate_hz > 0):
        raise RouteRejected(f"route duration must be finite and > 0 s, got {duration_s}")
    takeoff = law.cfg.takeoff_s
    n = math.ceil((takeoff + duration_s) * rate_hz) + 1
    if n > 5_000_000:
        raise RouteRejected(f"route of {takeoff + duration_s:g} s is too long to check")
    ctrl = law.ctrl
    g0 = ctrl.g
    cfg = law.cfg
    # the drags the law may feed forward: the setting, or the ends of its estimate's bounds
    kds = (0.0, cfg.drag_max) if cfg.drag_max > 0 else (cfg.drag_per_mass,)
    start = np.asarray(start_enu, dtype=float)
    rel = np.empty((n, 3))
    acc = np.empty((n, 3))
    vel = np.empty((n, 3))
    jerk = np.empty((n, 3))
    snap = np.empty((n, 3))
    t_rel = np.arange(n) / rate_hz
    for i, t in enumerate(t_rel):
        ref = law.reference(a.t0_s + t)
        rel[i] = ref.position - start
        acc[i] = ref.acceleration
        vel[i] = ref.velocity
        jerk[i] = ref.jerk
        snap[i] = ref.snap
    # |g − g e3| ≤ |p̈_d + k_d ṗ_d| + |ŵ| per axis, at the worst k_d and ŵ's bound
    wb = law.observer_bounds
    b_axes = np.array([wb.w[0], wb.w[0], wb.w[1]])
    need = np.max([np.abs(acc + kd * vel) for kd in kds], axis=0) + b_axes
    # ġ and g̈ (module docstring): the route's at the worst k_d, the drag estimate's rates, ŵ's
    kdot, kddot = (
        (cfg.drag_max / cfg.drag_tau_s, 2.0 * cfg.drag_max / cfg.drag_tau_s**2)
        if cfg.drag_max > 0
        else (0.0, 0.0)
    )
    g_dot = np.max([np.abs(jerk + kd * acc) for kd in kds], axis=0) + kdot * np.abs(vel)
    g_ddot = np.max([np.abs(snap + kd * jerk) for kd in kds], axis=0)
    g_ddot = g_ddot + 2.0 * kdot * np.abs(acc) + kddot * np.abs(vel)
    g_dot_max = float(g_dot.max()) + max(wb.w_dot)
    g_ddot_max = float(g_ddot.max()) + max(wb.w_ddot)
    if not (np.all(np.isfinite(rel)) and np.all(np.isfinite(need))):
        bad = float(t_rel[~np.all(np.isfinite(rel) & np.isfinite(need), axis=1)][0]) - takeoff
        raise RouteRejected(f"the route is not finite at t = {bad:.2f} s")
    on_route = t_rel >= takeoff - 1e-9
    lim = limits
    h = rel[:, 2]
    if h.min() < -1e-6:
        i = int(np.argmin(h))
        raise RouteRejected(
            f"the route goes {-h[i]:.2f} m below the start at t = {t_rel[i] - takeoff:.2f} s "
            "(heights are up, ENU: a NED 'z = −2' means 2 m up)"
        )
    if on_route.any() and h[on_route].min() < lim.ground_margin_m:
        i = int(np.flatnonzero(on_route)[np.argmin(h[on_route])])
        raise RouteRejected(
            f"the route is {h[i]:.2f} m above the start at t = {t_rel[i] - takeoff:.2f} s, "
            f"below the ground margin {lim.ground_margin_m:g} m (--ground-margin-m)"
        )
    horiz = np.abs(rel[:, :2]).max()
    if horiz > lim.fence_xy_m or h.max() > lim.fence_up_m:
        i = int(np.argmax(np.maximum(np.abs(rel[:, :2]).max(axis=1), h - lim.fence_up_m)))
        raise RouteRejected(
            f"the route leaves the geofence at t = {t_rel[i] - takeoff:.2f} s: "
            f"{rel[i, 0]:+.1f}, {rel[i, 1]:+.1f}, {rel[i, 2]:+.1f} m from the start (ENU) "
            f"against ±{lim.fence_xy_m:g} m and {lim.fence_up_m:g} m up"
        )
    r_xy_decl, r_z_decl = ctrl.g_box
    r_xy = float(need[:, :2].max())
    r_z = float(need[:, 2].max())
    with_w = (
        f" (with the disturbance observer's bound {wb.w[0]:g} m/s², its disturbance_max)"
        if wb.w[0] > 0
        else ""
    )
    if r_xy > r_xy_decl + 1e-9:
        i = int(np.argmax(need[:, :2].max(axis=1)))
        raise RouteRejected(
            f"the route needs {r_xy:.2f} m/s² of horizontal acceleration{with_w} (at t = "
            f"{t_rel[i] - takeoff:.2f} s), beyond the law's bound r_xy = {r_xy_decl:g} m/s² on "
            "g(t) (assumption (2)): slow it down or enlarge it"
        )
    u_z = ctrl.law.u_inf[1]
    z_max = _Z_MARGIN * (g0 - u_z)
    if r_z > z_max:
        i = int(np.argmax(need[:, 2]))
        with_wz = with_w.replace(f"{wb.w[0]:g}", f"{wb.w[1]:g}")
        raise RouteRejected(
            f"the route needs {r_z:.2f} m/s² of vertical acceleration{with_wz} (at t = "
            f"{t_rel[i] - takeoff:.2f} s): assumption (9) allows {z_max:.2f} m/s²"
        )
    u_xy = ctrl.law.u_inf[0]
    a_ = g0 - max(r_z, r_z_decl) - u_z
    b_ = max(r_xy, r_xy_decl) + u_xy
    alpha = math.degrees(math.acos(a_ / math.sqrt(a_ * a_ + 2.0 * b_ * b_)))
    return RouteSummary(
        float(h.min()),
        float(h.max()),
        float(horiz),
        r_xy,
        r_z,
        alpha,
        n,
        wb.w,
        g_dot_max,
        g_ddot_max,
    )
