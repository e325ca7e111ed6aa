"""Vehicle parameters of the mock quadrotor (SI units, body FRD).

The default is PX4 v1.16's SIH quadrotor as its parameters set it (``SIH_*``, see
``../shared/peers/px4-sitl/README.md``): 1 kg (``SIH_MASS``), inertia 0.025 / 0.025 / 0.03 kg m²
(``SIH_IXX/IYY/IZZ``), 5 N maximum thrust and 0.1 N m maximum yaw torque per rotor
(``SIH_T_MAX``, ``SIH_Q_MAX``), roll and pitch moment arms 0.2 m (``SIH_L_ROLL``,
``SIH_L_PITCH``: SIH's roll moment is ``L_ROLL T_MAX (−u0 + u1 + u2 − u3)``, so each rotor sits
0.2 m off each axis), motor time constant 0.05 s (``SIH_T_TAU``), linear drag 1 N per m/s
(``SIH_KDV``; SIH applies ``F = −KDV v``) and angular damping 0.025 N m per rad/s (``SIH_KDW``;
``M = −KDW Ω``). SIH's rotor thrust is linear in the motor command, ``T_MAX u`` (with the
first-order lag of ``SIH_T_TAU`` on ``u``); ``thrust_curve_quadratic`` bends it towards ``u²``
(PX4's ``THR_MDL_FAC`` form) for a vehicle whose thrust curve is not. Hover thrust is then
``m g / (4 T_max) = 0.4905``. :meth:`VehicleParams.ideal` is the flattering vehicle (no drag,
no damping). Other vehicles load from a TOML parameter file whose keys are the field names below.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, fields, replace
from pathlib import Path

GRAVITY = 9.80665  # m/s², as in PX4's CONSTANTS_ONE_G


class VehicleConfigError(ValueError):
    """A vehicle parameter is missing, unknown or out of range."""


@dataclass(frozen=True, slots=True)
class VehicleParams:
    """Physical parameters of a quad-X multicopter, body FRD, SI."""

    mass_kg: float = 1.0
    inertia_kg_m2: tuple[float, float, float] = (0.025, 0.025, 0.03)
    #: Distance of each rotor from the body x axis (roll moment arm, SIH_L_ROLL) and from the
    #: body y axis (pitch moment arm, SIH_L_PITCH), m.
    roll_arm_m: float = 0.2
    pitch_arm_m: float = 0.2
    max_thrust_per_rotor_n: float = 5.0
    max_torque_per_rotor_nm: float = 0.1
    motor_time_constant_s: float = 0.05
    #: Rotor thrust ``T_max ((1 − k) u + k u²)`` of the lagged motor command ``u`` (0..1);
    #: SIH: k = 0 (linear).
    thrust_curve_quadratic: float = 0.0
    #: Linear aerodynamic drag on the air-relative velocity (N per m/s), SIH_KDV.
    linear_drag_n_per_m_s: float = 1.0
    #: Angular damping on the body rates (N m per rad/s), SIH_KDW.
    angular_damping_nm_per_rad_s: float = 0.025
    #: Body-rate limit of the inner loop (rad/s): PX4's MC_*RATE_MAX order of magnitude.
    max_rate_rad_s: float = 3.5

    def __post_init__(self) -> None:
        positive = (
            "mass_kg",
            "roll_arm_m",
            "pitch_arm_m",
            "max_thrust_per_rotor_n",
            "max_torque_per_rotor_nm",
            "motor_time_constant_s",
            "max_rate_rad_s",
        )
        for name in positive:
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise VehicleConfigError(f"vehicle parameter {name} must be > 0, got {v!r}")
        for name in ("linear_drag_n_per_m_s", "angular_damping_nm_per_rad_s"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise VehicleConfigError(f"vehicle parameter {name} must be ≥ 0, got {v!r}")
        k = self.thrust_curve_quadratic
        if not (isinstance(k, int | float) and 0.0 <= k <= 1.0):
            raise VehicleConfigError(f"thrust_curve_quadratic must lie in [0, 1], got {k!r}")
        if len(self.inertia_kg_m2) != 3 or not all(x > 0 for x in self.inertia_kg_m2):
            raise VehicleConfigError(
                f"inertia_kg_m2 must be three values > 0, got {self.inertia_kg_m2!r}"
            )
        if 4 * self.max_thrust_per_rotor_n <= self.mass_kg * GRAVITY:
            raise VehicleConfigError("the vehicle cannot hover: 4 × max_thrust_per_rotor_n ≤ m g")

    def rotor_thrust_n(self, u: float) -> float:
        """Thrust (N) of one rotor at the motor command ``u`` (0..1)."""
        k = self.thrust_curve_quadratic
        return self.max_thrust_per_rotor_n * ((1.0 - k) * u + k * u * u)

    @property
    def hover_thrust(self) -> float:
        """Normalised collective thrust (0..1) that balances gravity: the ``u`` with
        ``4 T(u) = m g``; ``m g / (4 T_max)`` for SIH's linear rotors."""
        f = self.mass_kg * GRAVITY / (4.0 * self.max_thrust_per_rotor_n)
        k = self.thrust_curve_quadratic
        if k == 0.0:
            return f
        return (-(1.0 - k) + math.sqrt((1.0 - k) ** 2 + 4.0 * k * f)) / (2.0 * k)

    @classmethod
    def ideal(cls, **overrides: object) -> VehicleParams:
        """The flattering vehicle for tests of the law's exactness: no aerodynamic drag, no
        angular damping (``overrides`` are field = value pairs on top)."""
        base: dict[str, object] = {
            "linear_drag_n_per_m_s": 0.0,
            "angular_damping_nm_per_rad_s": 0.0,
        }
        return replace(cls(), **{**base, **overrides})  # type: ignore[arg-type]

    @classmethod
    def from_file(cls, path: str | Path) -> VehicleParams:
        """Load a TOML file of field = value pairs over the defaults (unknown keys are errors)."""
        try:
            data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
        except (OSError, tomllib.TOMLDecodeError) as exc:
            raise VehicleConfigError(f"cannot read vehicle file {path}: {exc}") from exc
        data = data.get("vehicle", data)
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise VehicleConfigError(
                f"{path}: unknown vehicle parameters {unknown}; known: {sorted(known)}"
            )
        if "inertia_kg_m2" in data:
            data["inertia_kg_m2"] = tuple(float(x) for x in data["inertia_kg_m2"])
        return replace(cls(), **data)
