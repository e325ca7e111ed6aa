"""The inner loop, shaped like PX4's multicopter rate controller and control allocator.

Body-rate PID (FRD, rad/s) on angular acceleration with derivative on the measurement and an
integrator that stops in the direction the mixer saturates (anti-windup), then a quad-X mixer
that turns collective thrust (normalised 0..1, linear in force like PX4 with THR_MDL_FAC = 0) and
body torques into per-rotor thrusts, with PX4's priorities on saturation: yaw gives way first,
then the collective shifts, then roll/pitch are scaled.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from sitl_mock.dynamics import ROTORS
from sitl_mock.vehicle import VehicleParams


@dataclass(slots=True)
class RateGains:
    """PID gains on angular acceleration (1/s, 1/s², dimensionless) per axis roll, pitch, yaw."""

    kp: tuple[float, float, float] = (18.0, 18.0, 6.0)
    ki: tuple[float, float, float] = (2.0, 2.0, 0.5)
    kd: tuple[float, float, float] = (0.25, 0.25, 0.0)
    #: Integrator limit (rad/s²).
    i_limit: float = 8.0


@dataclass(slots=True)
class Saturation:
    """Which torque axes the mixer could not deliver (for anti-windup)."""

    roll_pitch: bool = False
    yaw: bool = False


@dataclass
class RateController:
    """Body-rate PID + quad-X mixer. ``update`` returns normalised rotor-speed commands."""

    params: VehicleParams
    gains: RateGains = field(default_factory=RateGains)
    _integ: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    _prev_rates: tuple[float, float, float] | None = None
    _sat: Saturation = field(default_factory=Saturation)

    def reset(self) -> None:
        """Clear the integrators (PX4 does so while landed)."""
        self._integ = [0.0, 0.0, 0.0]
        self._prev_rates = None

    def update(
        self,
        dt_s: float,
        rates_sp_frd: tuple[float, float, float],
        thrust_norm: float,
        rates_frd: tuple[float, float, float],
        integrate: bool = True,
    ) -> tuple[float, float, float, float]:
        """One control step: rate setpoint (FRD, rad/s) and collective thrust (0..1)."""
        g, P = self.gains, self.params
        lim = P.max_rate_rad_s
        sp = tuple(max(-lim, min(lim, r)) for r in rates_sp_frd)
        prev = self._prev_rates or rates_frd
        self._prev_rates = rates_frd
        alpha = []
        for i in range(3):
            e = sp[i] - rates_frd[i]
            sat = self._sat.yaw if i == 2 else self._sat.roll_pitch
            if integrate and not (sat and e * self._integ[i] > 0):
                self._integ[i] = max(
                    -g.i_limit, min(g.i_limit, self._integ[i] + g.ki[i] * e * dt_s)
                )
            d_meas = (rates_frd[i] - prev[i]) / dt_s
            alpha.append(g.kp[i] * e + self._integ[i] - g.kd[i] * d_meas)
        I = P.inertia_kg_m2
        p, q, r = rates_frd
        # torque = I α + Ω × IΩ (cancel the gyroscopic term like a model-based allocator)
        tau = (
            I[0] * alpha[0] + (I[2] - I[1]) * q * r,
            I[1] * alpha[1] + (I[0] - I[2]) * r * p,
            I[2] * alpha[2] + (I[1] - I[0]) * p * q,
        )
        thrusts, self._sat = mix(P, thrust_norm, tau)
        Tmax = P.max_thrust_per_rotor_n
        return tuple(math.sqrt(max(0.0, t) / Tmax) for t in thrusts)  # type: ignore[return-value]


def mix(
    params: VehicleParams, thrust_norm: float, torque_frd: tuple[float, float, float]
) -> tuple[list[float], Saturation]:
    """Per-rotor thrusts (N) for a collective (0..1) and body torques (N m), saturation-aware."""
    Tmax = params.max_thrust_per_rotor_n
    d = params.arm_length_m / math.sqrt(2.0)
    k = params.max_torque_per_rotor_nm / Tmax
    c = 4.0 * Tmax * max(0.0, min(1.0, thrust_norm)) / 4.0
    tx, ty, tz = torque_frd
    # Inverse of the quad-X effectiveness: τx = −Σ y_i T_i, τy = Σ x_i T_i, τz = Σ ±k T_i.
    rp = [(-ry * tx / d + rx * ty / d) / 4.0 for rx, ry, _ in ROTORS]
    yw = [sgn * tz / (4.0 * k) for _, _, sgn in ROTORS]
    sat = Saturation()

    def fits(vals: list[float]) -> bool:
        return all(-1e-12 <= v <= Tmax + 1e-12 for v in vals)

    out = [c + a + b for a, b in zip(rp, yw, strict=True)]
    if fits(out):
        return out, sat
    # 1) yaw gives way
    lam = 1.0
    for a, b in zip(rp, yw, strict=True):
        base = c + a
        if b > 0 and base + b > Tmax:
            lam = min(lam, max(0.0, (Tmax - base) / b))
        elif b < 0 and base + b < 0:
            lam = min(lam, max(0.0, -base / b))
    sat.yaw = lam < 1.0
    out = [c + a + lam * b for a, b in zip(rp, yw, strict=True)]
    if fits(out):
        return out, sat
    # 2) the collective shifts, 3) roll/pitch are scaled when their span exceeds the range
    span = max(rp) - min(rp)
    scale = 1.0 if span <= Tmax else Tmax / span
    rp = [scale * a for a in rp]
    lo, hi = -min(rp), Tmax - max(rp)
    c2 = min(max(c, lo), hi)
    sat.roll_pitch = True
    sat.yaw = True
    return [min(Tmax, max(0.0, c2 + a)) for a in rp], sat
