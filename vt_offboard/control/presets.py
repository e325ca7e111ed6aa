"""Named gain sets of the law: ``paper`` (Section V, for its simulation) and ``flight``.

A preset is the keyword arguments of :func:`vt_offboard.config.build_controller`; both are the
paper's law (13)–(32) with the saturated PD of [14], only the numbers differ, and both satisfy
assumption (9) (``u∞_z < g − r_z``, checked when the controller is built).

``flight``, for a real quadrotor (PX4 SIH: 1 kg, ~90 ms from a rate command to the measured
rate, EKF2's estimate, linear drag 1 /s):

- The paper's ``V_θ(s) = 5 s`` makes the last term of (25), ``(‖T_cl‖ / V_θ') S(n) ∂V_di/∂v``,
  a velocity → tilt-rate feedback of ``g / 5 ≈ 2 rad/s per m/s``. With ``v̇ ≈ g n_⊥`` it closes a
  loop ``n̈ + k_θ ṅ + (g² / k) n ≈ 0``: ω ≈ √(g²/5) ≈ 4.4 rad/s (0.7 Hz) damped only by
  ``k_θ = 2`` (ζ ≈ 0.25). The rate loop's ~90 ms delay takes ~25° of phase there: a limit
  cycle of about 1 Hz in the body rates. ``V_θ(s) = 40 s`` lowers that gain to 0.25 rad/s per
  m/s, and ``k_θ = 5`` (5 rad/s, ≈ 65° of phase margin with 90 ms) makes the attitude loop the
  fast one, well separated from the position loop.
- The saturated PD: ``k_p = 2 /s²``, ``k_v = 2.5 /s`` (with SIH's drag on the error, ζ ≈ 1.2 at
  1.4 rad/s) and saturations of 1 m and 1 m/s on x, y (``u∞_xy = 4.5 m/s²``); on z ``k_p = 2``,
  ``k_v = 2.5``, 0.5 m and 0.5 m/s (``u∞_z = 2.25 m/s²``).
- ``g_box = (7, 3.5)``: ``g(t) = g e3 + p̈_d + k_d ṗ_d − ŵ`` (the flight extensions of
  :mod:`vt_offboard.flight`) stays within 7 m/s² horizontally and 3.5 m/s² vertically: the
  disturbance observer's bound ``b = (3, 2)`` m/s² (``FlightConfig.disturbance_max``,
  ``|ŵ_i| ≤ b_i`` at every time, :class:`~vt_offboard.flight.DisturbanceObserver`) plus routes
  up to ~2 m/s with any drag the estimate may take, ``k_d ∈ [0, 2]`` /s (the pre-flight check
  takes the worst end and adds ``b``: the benchmarks' routes need 3.6 m/s² horizontally and
  1.1 m/s² vertically at most, so 6.6 and 3.1 with ŵ). Assumption (9):
  ``u∞_z = 2.25 < g − r_z = 6.31``. Proposition 2's cone (g = 9.80665):
  ``α⋆ = arccos(4.06 / √(4.06² + 2 · 11.5²)) = 76.0°`` (the worst case of g in that box with u at
  its bound; the flights tilt far less). ``b`` was chosen from the largest ``|ŵ|`` flown with
  the earlier bound (3, 3), hover and paper route: the mock 0.53 / 0.32 / 0.51 m/s² in x / y /
  z, PX4 SIH 0.49 / 0.44 / 0.53, SIH 30 % heavier 0.43 / 0.42 / 1.61, ArduCopter SITL 0.07 /
  0.12 / 1.60 (ArduCopter's vertical peak in the take-off transfer, 0.9 on the route itself).
  ``b_xy = 3`` is six times the largest horizontal ŵ (and a 6 m/s wind on a drag of 0.5 /s):
  with ``b_xy = 1.5`` the clamp on the observer's integrator ``z1``, which overshoots ŵ at a
  route's corners, cost the PX4 waypoint route 3–7 cm (docs/benchmarks.md); ``b_z = 2`` is
  25 % over the largest vertical one. Flown with (1.5, 2): the
  mock's lockstep commands are bit-identical; on ArduCopter the clamp acts in the take-off
  transfer only (ŵ_z's peak 1.2–1.45 instead of 1.4–1.6) and the route's figures stay within
  their spread. A larger ``b_z`` costs the route its vertical room: (9)'s margin,
  ``0.9 (g − u∞_z) = 6.8`` m/s², less ``b_z``, is what the route's ``|z̈_d + k_d ż_d|`` may take
  (a 1 m take-off in 2 s at ``k_d = 2`` needs 3.9). (The earlier box, (4, 2) with ``b = (3, 3)``,
  held neither: ŵ alone could take more than ``r_z`` and, with the waypoint route, than
  ``r_xy``.)
- The drag is estimated in flight (``drag_max = 2``), from ``k_d = 0.5`` /s, a multirotor's
  usual rotor drag: one preset for vehicles whose drag differs (PX4 SIH's ``SIH_KDV /
  SIH_MASS`` = 1 /s; ArduCopter SITL's quadrotor 0.29 /s; SIH made 30 % heavier with
  ``SIH_KDV`` 0.6: 0.46 /s). The start matters until the route moves (the estimate learns from
  0.3 m/s of the reference on): in ArduCopter's take-off, which its 2.5 s of arming delay and
  spool-up make a jump, 1 /s cost 3–5 cm more RMS on the paper route than 0.5 /s; on PX4 SIH
  the two starts flew alike.
"""

from __future__ import annotations

from typing import Any

PAPER: dict[str, Any] = {
    "gains_xy": [0.5, 0.5, 0.5, 0.5],
    "gains_z": [0.5, 0.5, 0.5, 0.5],
    "lyapunov": "A",
    "v_theta": "linear",
    "v_theta_k": 5.0,
    "eps": None,
    "alpha": 1.0,
    "k_theta": 2.0,
    "v_omega": 10.0,
    "k_omega": 2.0,
    "g_box": [2.5, 0.0],
}

FLIGHT: dict[str, Any] = {
    "gains_xy": [2.0, 2.5, 1.0, 1.0],
    "gains_z": [2.0, 2.5, 0.5, 0.5],
    "lyapunov": "A",
    "v_theta": "linear",
    "v_theta_k": 40.0,
    "eps": None,
    "alpha": 1.0,
    "k_theta": 5.0,
    "v_omega": 10.0,
    "k_omega": 2.0,
    "g_box": [7.0, 3.5],
}

PRESETS: dict[str, dict[str, Any]] = {"paper": PAPER, "flight": FLIGHT}

#: The flight extensions each preset switches on (:class:`vt_offboard.flight.FlightConfig`):
#: the drag feed-forward ``k_d`` (1/s; PX4 SIH's SIH_KDV / SIH_MASS), the bound of its
#: in-flight estimate (1/s; 0: ``k_d`` fixed; otherwise ``k_d`` is where the estimate starts)
#: and the disturbance observer's bandwidth (rad/s). With the paper's, ``g(t) = g e3 + p̈_d``
#: exactly.
EXTENSIONS: dict[str, dict[str, float]] = {
    "paper": {"drag_per_mass": 0.0, "drag_max": 0.0, "disturbance_bw": 0.0},
    "flight": {"drag_per_mass": 0.5, "drag_max": 2.0, "disturbance_bw": 4.5},
}

__all__ = ["EXTENSIONS", "FLIGHT", "PAPER", "PRESETS"]
