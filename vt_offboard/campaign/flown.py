"""The campaign's runs flown by :class:`~vt_offboard.flight.FlightLaw`: the law ``fly`` flies,
extensions and all, on the campaign's vehicle (a sampled group: one decision per step, held).

Frame: the campaign's state is the paper's z-up tracking error ``x = (p, v, n, ω)`` about a hover
at the origin; FlightLaw takes MAVLink's NED/FRD estimate and answers a normalised thrust and
FRD body rates. Every conversion is :mod:`vt_offboard.frames`' (the attitude of a state that
carries ``n`` alone: :func:`~vt_offboard.frames.q_wxyz_of_thrust_axis`, heading 0).

Each run has its own FlightLaw (the observer, the drag estimate and the hover-thrust filter are
per flight), built once, the way ``fly`` builds it: the controller and the
:class:`~vt_offboard.flight.FlightConfig` that :meth:`FlightSettings.flight_config
<vt_offboard.settings.flight.FlightSettings.flight_config>` makes from ``fly``'s options
(:func:`flight_config`), on a hover at the origin (``--trajectory hover --altitude 0``) read in
the local frame (``--frame local``: the campaign's initial error is the error the law sees; with
``--frame start`` the route would be anchored where the vehicle starts and the error would be
0). Per step, :meth:`FlownLaws.evaluate`:

- gives each law the run's estimate (the delayed, noisy state of
  :meth:`~vt_offboard.campaign.vehicle.Vehicle.estimate`) at the step's time, and the IMU: the
  specific force over the last step of the true state as the estimate is delayed,
  ``(v_k − v_{k−1})/h + g e3``, in the body axes of the estimate's attitude (a delta-velocity
  IMU, noise-free; the true attitude is within the estimate's noise of it);
- turns the command back into the vehicle's inputs: the thrust acceleration
  ``thrust_norm · g / hover_thrust`` (the vehicle's thrust per unit command at its nominal mass,
  the config's hover thrust; a mass error or a thrust curve then acts as on ``fly``'s vehicle
  and the hover-thrust filter sees it) and the rate setpoint ``ω_cl = Π(n) R Ω`` (25) for the
  vehicle's rate loop (``rate_lag_s`` > 0: FlightLaw commands rates, not torques).

``V`` and ``ξ`` are the law's own (at its ``g(t)``, ŵ included). This path is Python (FlightLaw
is): ~60 µs a step, ~200 times the CPU of the compiled kernel's run (``benchmarks/
bench_campaign.py``); the campaign runs it in chunks on Dask, resumable, like any other group.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vt_offboard.control.vector_thrust import VectorThrustController
from vt_offboard.errors import ConfigError, InvalidStateError
from vt_offboard.flight import FlightConfig, FlightLaw
from vt_offboard.frames import (
    body_frd_to_world_enu_floats,
    enu_to_ned_floats,
    paper_attitude_floats,
    q_wxyz_of_thrust_axis,
    world_enu_to_body_frd_floats,
)
from vt_offboard.model import X_N, X_P, X_V, X_W
from vt_offboard.settings.flight import FlightSettings
from vt_offboard.trajectory import Setpoint

Array = NDArray[np.float64]

#: The law-table keys that set a FlightLaw group's flight options: ``fly``'s own options of the
#: same names (:class:`~vt_offboard.settings.flight.FlightSettings`), unset = the preset's.
FLIGHT_OPTIONS = ("drag_per_mass", "drag_max", "disturbance_bw", "no_hover_estimate")


def flight_config(preset: str, options: Mapping[str, Any]) -> FlightConfig:
    """The :class:`FlightConfig` ``fly --preset PRESET --frame local`` flies with ``options``
    (keys of :data:`FLIGHT_OPTIONS`): :meth:`FlightSettings.flight_config`, ``fly``'s path."""
    unknown = sorted(set(options) - set(FLIGHT_OPTIONS))
    if unknown:
        raise ConfigError(f"unknown flight option(s) {', '.join(unknown)}")
    return FlightSettings(frame="local", **options).flight_config(preset)


class FlownLaws:
    """One :class:`FlightLaw` per run of a batch, started at t = 0, evaluated on (12, M) rows."""

    def __init__(
        self, controller: VectorThrustController, config: FlightConfig, count: int
    ) -> None:
        if config.frame != "local":
            raise ConfigError("a campaign's FlightLaw reads the hover in the local frame")
        self.g = controller.g
        #: the vehicle's thrust acceleration per unit of normalised command (m/s²)
        self.accel_per_command = controller.g / config.hover_thrust
        hover = Setpoint((0.0, 0.0, 0.0))  # the campaign's error is about a hover at 0
        level = q_wxyz_of_thrust_axis((0.0, 0.0, 1.0))
        self.laws = [FlightLaw(controller, hover, config) for _ in range(count)]
        for law in self.laws:
            law.start(0.0, (0.0, 0.0, 0.0), level)

    def evaluate(
        self,
        xh: Array,
        imu_prev: Array | None,
        imu_now: Array,
        idx: NDArray[np.intp],
        t_s: float,
        h_s: float,
    ) -> tuple[Array, Array, Array, Array, Array, NDArray[np.bool_]]:
        """The commands of runs ``idx`` (batch indices) at ``t_s``: ``(T, τ, ω_cl, V, ξ, ok)``
        as the numpy path's law gives them (``τ`` zero: rate commands only; ``ok`` False
        where the law refused the state, InvalidStateError). ``xh``: the estimates (12, M);
        ``imu_prev``/``imu_now``: the true states a step apart the IMU differences (None at
        the first step: no IMU sample yet); ``h_s`` the step."""
        M = idx.shape[0]
        T = np.full(M, math.nan)
        tau = np.zeros((3, M))
        wcl = np.full((3, M), math.nan)
        V = np.full(M, math.nan)
        xi = np.full(M, math.nan)
        ok = np.ones(M, bool)
        X = xh.T.tolist()  # rows of Python floats: the law's path is on floats
        if imu_prev is not None:
            dv = ((imu_now[X_V : X_V + 3] - imu_prev[X_V : X_V + 3]) / h_s).T.tolist()
        g0, k_acc = self.g, self.accel_per_command
        for j in range(M):
            r = X[j]
            n = (r[X_N], r[X_N + 1], r[X_N + 2])
            q = q_wxyz_of_thrust_axis(n)
            R = paper_attitude_floats(q, (0.0, 0.0, 0.0))[3]
            rates = world_enu_to_body_frd_floats(R, (r[X_W], r[X_W + 1], r[X_W + 2]))
            accel = None
            if imu_prev is not None:
                # the IMU is in the true body axes; the estimate's (≤ its attitude noise off)
                # stand in for them: their heading is the same convention's
                a = dv[j]
                accel = world_enu_to_body_frd_floats(R, (a[0], a[1], a[2] + g0))
            law = self.laws[int(idx[j])]
            try:
                cyc = law.step(
                    t_s,
                    enu_to_ned_floats((r[X_P], r[X_P + 1], r[X_P + 2])),
                    enu_to_ned_floats((r[X_V], r[X_V + 1], r[X_V + 2])),
                    q,
                    rates,
                    accel,
                    True,
                )
            except (InvalidStateError, ZeroDivisionError):
                ok[j] = False
                continue
            if not math.isfinite(cyc.thrust_norm):
                ok[j] = False
                continue
            T[j] = cyc.thrust_norm * k_acc
            # the rate setpoint Π(n) R Ω: the body command in the world, less its yaw (the
            # reduced model has no axis for it)
            w0, w1, w2 = body_frd_to_world_enu_floats(R, cyc.rates_frd)
            nw = n[0] * w0 + n[1] * w1 + n[2] * w2
            wcl[0, j], wcl[1, j], wcl[2, j] = w0 - nw * n[0], w1 - nw * n[1], w2 - nw * n[2]
            V[j], xi[j] = cyc.law.V, cyc.law.xi
        return T, tau, wcl, V, xi, ok


__all__ = ["FLIGHT_OPTIONS", "FlownLaws", "flight_config"]
