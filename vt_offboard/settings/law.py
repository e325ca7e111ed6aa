"""``[law]``: the control law's settings (13)–(32): a preset and the single values that override
it (:class:`LawSettings`)."""

# ruff: noqa: RUF009  (setting() returns a dataclasses.field with its metadata)
from __future__ import annotations

import typing
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

from sitl_mock.declare import setting
from vt_offboard.control import VectorThrustController
from vt_offboard.control.presets import PRESETS
from vt_offboard.settings.base import Checked
from vt_offboard.settings.build import controller_from_kwargs

if typing.TYPE_CHECKING:
    pass


_GAINS = "KP,KV,SP,SV"
Gains = tuple[float, float, float, float]


@dataclass(frozen=True)
class LawSettings(Checked):
    """The control law (13)–(32): a preset, and single values that override it (None: the
    preset's). Gains are ``(k_p, k_v, σ_p, σ_v)`` per axis group."""

    TITLE: ClassVar[str] = (
        "control law (defaults: the '{preset}' preset; see vt_offboard/control/presets.py)"
    )

    preset: Literal["paper", "flight"] = setting(
        "paper",
        "gain set: 'paper' (Section V, for its simulation) or 'flight' (a real quadrotor: "
        "stiffer PD, V_θ(s) = 40 s, k_θ = 5); the options below override single values",
    )
    gains: Gains | None = setting(
        None,
        "saturated PD gains on every axis (shorthand for the same --gains-xy and --gains-z)",
        metavar=_GAINS,
        default_text="the preset's --gains-xy and --gains-z",
    )
    gains_xy: Gains | None = setting(
        None,
        "saturated PD gains on x and y: k_p (1/s²), k_v (1/s), σ_p (m), σ_v (m/s)",
        metavar=_GAINS,
    )
    gains_z: Gains | None = setting(
        None,
        "saturated PD gains on z; u∞_z = k_p σ_p + k_v σ_v must stay below g − r_z (9)",
        metavar=_GAINS,
    )
    lyapunov: Literal["A", "B"] | None = setting(
        None, "Lyapunov pair of the double-integrator law (equations.md versions A/B)"
    )
    vtheta: Literal["linear", "barrier"] | None = setting(
        None, "V_θ family (21): linear k·s (ε > 2) or barrier k s (ε^α − s^α)^(−1/α) (ε ≤ 2)"
    )
    vtheta_k: float | None = setting(None, "V_θ gain k", gt=0, le=1e3)
    eps: float | None = setting(
        None,
        "ε of (21): admissible set ξ < ε",
        gt=0,
        allow_inf=True,
        default_text="∞ for linear, 1 for barrier",
    )
    alpha: float | None = setting(None, "barrier exponent α ≥ 1", ge=1, le=100)
    k_theta: float | None = setting(None, "k_θ of (25)", gt=0, le=1e3)
    v_omega: float | None = setting(None, "v_ω of (31)-(32)", gt=0, le=1e3)
    k_omega: float | None = setting(None, "k_ω of (31)", gt=0, le=1e3)
    gravity: float = setting(
        9.81,
        "g of the law: the paper's 9.81 in simulate; standard gravity 9.80665 (PX4's) in "
        "flight, so hover needs no feedback offset",
        "m/s²",
        gt=0,
        le=30,  # Jupiter's 24.8 included; beyond, the thrust model overflows later
    )
    g_box: tuple[float, float] | None = setting(
        None,
        "radii of the box B(g e3, r) that g(t) stays in, assumption (2)",
        "m/s²",
        metavar="R_XY,R_Z",
        ge=0,
        le=100,
    )

    #: the setting → its key in a preset (:data:`~vt_offboard.control.presets.PRESETS`)
    PRESET_KEYS: ClassVar[Mapping[str, str]] = {
        "gains_xy": "gains_xy",
        "gains_z": "gains_z",
        "lyapunov": "lyapunov",
        "vtheta": "v_theta",
        "vtheta_k": "v_theta_k",
        "eps": "eps",
        "alpha": "alpha",
        "k_theta": "k_theta",
        "v_omega": "v_omega",
        "k_omega": "k_omega",
        "g_box": "g_box",
    }

    def preset_value(self, name: str) -> Any:
        """The value the law uses for setting ``name`` when it is not given: its preset's
        (None where the preset leaves it to the family, or the setting has no single value)."""
        key = self.PRESET_KEYS.get(name)
        return None if key is None else PRESETS[self.preset][key]

    def controller_kwargs(self) -> dict[str, Any]:
        """The keyword arguments of :func:`build_controller` (also stored in every log's
        metadata): the preset's values, overridden by every value set."""
        base = PRESETS[self.preset]

        def pick(value: Any, key: str) -> Any:
            return base[key] if value is None else value

        xy = self.gains or self.gains_xy
        z = self.gains or self.gains_z
        g_box = self.g_box or tuple(base["g_box"])
        return {
            "gains_xy": list(xy) if xy else list(base["gains_xy"]),
            "gains_z": list(z) if z else list(base["gains_z"]),
            "lyapunov": pick(self.lyapunov, "lyapunov"),
            "v_theta": pick(self.vtheta, "v_theta"),
            "v_theta_k": pick(self.vtheta_k, "v_theta_k"),
            "eps": pick(self.eps, "eps"),
            "alpha": pick(self.alpha, "alpha"),
            "k_theta": pick(self.k_theta, "k_theta"),
            "v_omega": pick(self.v_omega, "v_omega"),
            "k_omega": pick(self.k_omega, "k_omega"),
            "g_box": [g_box[0], g_box[1]],
            "g": self.gravity,
        }

    def build(self) -> VectorThrustController:
        """The controller these settings describe."""
        return controller_from_kwargs(self.controller_kwargs())
