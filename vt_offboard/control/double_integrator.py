"""Bounded double-integrator laws ``u(p, v)`` with a Lyapunov pair ``(V_di, W_di)``, (8)–(12).

Frame: any inertial frame (the law acts per axis of the paper's z-up frame). Units: ``p`` in m,
``v`` in m/s, ``u`` in m/s² (an acceleration).

A law plugs into the vector-thrust controller by implementing :class:`DoubleIntegratorLaw`: it
gives, at a point ``(p, v)``, a :class:`DIJet` holding ``u``, ``V_di``, ``∂V_di/∂p``,
``∂V_di/∂v`` and the directional derivatives that (17), (25) and (30)–(31) need:

* ``du(dp, dv)    = J_p u · dp + J_v u · dv``                  (Jacobians of ``u``)
* ``d2u(dp, dv)   = D²u[(dp, dv), (dp, dv)]``                   (second derivative of ``u``)
* ``dgrad_v(dp, dv) = D(∂V_di/∂v)[(dp, dv)]``                  (second derivatives of ``V_di``)

Directional derivatives rather than matrices: the law only ever needs them along the closed-loop
flow ``(ṗ, v̇)``, and for the separable laws used here they cost a few multiplications.
Components are floats or (N,) arrays (see :mod:`vt_offboard.control.geometry`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np
from numpy.typing import NDArray

from vt_offboard.control.geometry import Scalar, Vec, dot
from vt_offboard.errors import ConfigError


class DIJet(Protocol):
    """A double-integrator law and its Lyapunov pair, with derivatives, at one point (p, v)."""

    u: Vec
    V: Scalar
    grad_p: Vec
    grad_v: Vec

    def du(self, dp: Vec, dv: Vec) -> Vec:
        """``J_p u · dp + J_v u · dv`` (m/s² per unit of the direction)."""
        ...

    def d2u(self, dp: Vec, dv: Vec) -> Vec:
        """Second derivative of ``u`` along ``(dp, dv)``: ``Σ_ij ∂²u/∂x_i∂x_j dx_i dx_j``."""
        ...

    def dgrad_v(self, dp: Vec, dv: Vec) -> Vec:
        """Derivative of ``∂V_di/∂v`` along ``(dp, dv)``."""
        ...


class DoubleIntegratorLaw(Protocol):
    """Any bounded double-integrator law with a Lyapunov pair, (8)–(12)."""

    @property
    def u_inf(self) -> tuple[float, float]:
        """Bounds ``(u∞_xy, u∞_z)`` with ``|u_x|, |u_y| ≤ u∞_xy`` and ``|u_z| ≤ u∞_z`` (m/s²)."""
        ...

    def jet(self, p: Vec, v: Vec) -> DIJet:
        """The law, its Lyapunov pair and their derivatives at ``(p, v)``."""
        ...


def W_di(jet: DIJet, v: Vec) -> Scalar:
    """``W_di = −∂V_di/∂p · v − ∂V_di/∂v · u`` (12), positive definite for a valid pair."""
    return -dot(jet.grad_p, v) - dot(jet.grad_v, jet.u)


def jacobians(jet: DIJet) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The 3×3 Jacobians ``(J_p u, J_v u)`` of a single-state jet, built from ``du``."""
    zero = (0.0, 0.0, 0.0)
    basis = [tuple(float(i == j) for j in range(3)) for i in range(3)]
    Jp = np.array([jet.du(e, zero) for e in basis], dtype=float).T  # type: ignore[arg-type]
    Jv = np.array([jet.du(zero, e) for e in basis], dtype=float).T  # type: ignore[arg-type]
    return Jp, Jv


@dataclass(frozen=True, slots=True)
class SeparableJet:
    """Jet of a law whose axis ``i`` depends on ``(p_i, v_i)`` only: all Jacobians are diagonal.

    Coefficients per axis: ``u_p = ∂u_i/∂p_i``, ``u_v = ∂u_i/∂v_i``, ``u_pp``, ``u_vv`` (the mixed
    ``∂²u/∂p∂v`` is zero for the laws here), ``gv_p = ∂²V/∂v_i∂p_i``, ``gv_v = ∂²V/∂v_i²``.
    """

    u: Vec
    V: Scalar
    grad_p: Vec
    grad_v: Vec
    u_p: Vec
    u_v: Vec
    u_pp: Vec
    u_vv: Vec
    gv_p: Vec
    gv_v: Vec

    def du(self, dp: Vec, dv: Vec) -> Vec:
        """``J_p u · dp + J_v u · dv`` with diagonal Jacobians."""
        a, b = self.u_p, self.u_v
        return (a[0] * dp[0] + b[0] * dv[0], a[1] * dp[1] + b[1] * dv[1], a[2] * dp[2] + b[2] * dv[2])

    def d2u(self, dp: Vec, dv: Vec) -> Vec:
        """``D²u[(dp, dv), (dp, dv)]`` for a law with no mixed p–v second derivative."""
        a, b = self.u_pp, self.u_vv
        return (
            a[0] * dp[0] * dp[0] + b[0] * dv[0] * dv[0],
            a[1] * dp[1] * dp[1] + b[1] * dv[1] * dv[1],
            a[2] * dp[2] * dp[2] + b[2] * dv[2] * dv[2],
        )

    def dgrad_v(self, dp: Vec, dv: Vec) -> Vec:
        """``D(∂V_di/∂v)[(dp, dv)]`` with a diagonal Hessian per block."""
        a, b = self.gv_p, self.gv_v
        return (a[0] * dp[0] + b[0] * dv[0], a[1] * dp[1] + b[1] * dv[1], a[2] * dp[2] + b[2] * dv[2])


@dataclass(frozen=True, slots=True)
class AxisGains:
    """Gains of the saturated PD on one axis: ``u = −k_p σ(p; σ_p) − k_v σ(v; σ_v)``.

    ``k_p`` in 1/s², ``k_v`` in 1/s, ``sigma_p`` in m, ``sigma_v`` in m/s; all > 0.
    """

    k_p: float = 0.5
    k_v: float = 0.5
    sigma_p: float = 0.5
    sigma_v: float = 0.5

    def __post_init__(self) -> None:
        for name in ("k_p", "k_v", "sigma_p", "sigma_v"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ConfigError(f"saturated PD gain {name} must be a finite number > 0, got {value!r}")

    @property
    def u_inf(self) -> float:
        """Bound ``k_p σ_p + k_v σ_v`` of ``|u_i|`` on this axis (m/s²)."""
        return self.k_p * self.sigma_p + self.k_v * self.sigma_v

    @property
    def beta_B_max(self) -> float:
        """Upper bound of ``β`` for Lyapunov version B: ``k_v / (1 + k_v² / (4 k_p))``."""
        return self.k_v / (1.0 + self.k_v**2 / (4.0 * self.k_p))


def _sat(x: Scalar, s: float) -> tuple[Scalar, Scalar, Scalar]:
    """``σ(x; s)``, ``σ'`` and ``σ''`` of the saturation ``s x / sqrt(s² + x²)``."""
    q = s * s + x * x
    r = q**0.5
    s3 = s * s * s
    d1 = s3 / (q * r)  # s³ / (s² + x²)^(3/2)
    return s * x / r, d1, -3.0 * x * d1 / q  # σ'' = −3 s³ x / (s² + x²)^(5/2)


@dataclass(frozen=True, slots=True)
class SaturatedPD:
    """Component-wise saturated PD of reference [14] with a Lyapunov pair, version A or B.

    ``u_i = −k_p σ(p_i; σ_p) − k_v σ(v_i; σ_v)`` on each axis, gains ``xy`` for x and y and ``z``
    for z (equations.md, "The double-integrator law"). Version A uses ``β = 1/(2 k_p)``; version B
    ``V = H1 + β σ(p) σ(v) + v²/2`` with ``0 < β < k_v/(1 + k_v²/(4 k_p))`` (default: half the
    bound). ``beta_B = (β_xy, β_z)`` overrides the version-B default.
    """

    xy: AxisGains = AxisGains()
    z: AxisGains = AxisGains()
    lyapunov: Literal["A", "B"] = "A"
    beta_B: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        if self.lyapunov not in ("A", "B"):
            raise ConfigError(f"Lyapunov version must be 'A' or 'B', got {self.lyapunov!r}")
        if self.beta_B is not None:
            if self.lyapunov != "B":
                raise ConfigError("beta_B is only used by Lyapunov version B")
            for beta, gains, axis in zip(self.beta_B, (self.xy, self.z), ("xy", "z"), strict=True):
                if not 0.0 < beta < gains.beta_B_max:
                    raise ConfigError(
                        f"version-B β_{axis} must lie in (0, k_v/(1 + k_v²/(4 k_p))) = "
                        f"(0, {gains.beta_B_max:.6g}), got {beta!r}"
                    )

    @property
    def u_inf(self) -> tuple[float, float]:
        """``(u∞_xy, u∞_z)`` in m/s²."""
        return self.xy.u_inf, self.z.u_inf

    def _betas(self) -> tuple[float, float]:
        if self.lyapunov == "A":
            return 1.0 / (2.0 * self.xy.k_p), 1.0 / (2.0 * self.z.k_p)
        if self.beta_B is not None:
            return self.beta_B
        return 0.5 * self.xy.beta_B_max, 0.5 * self.z.beta_B_max

    def jet(self, p: Vec, v: Vec) -> SeparableJet:
        """The law, ``V_di``, its gradient and second derivatives at ``(p, v)``."""
        beta_xy, beta_z = self._betas()
        axis = self._axis_A if self.lyapunov == "A" else self._axis_B
        x = axis(p[0], v[0], self.xy, beta_xy)
        y = axis(p[1], v[1], self.xy, beta_xy)
        z = axis(p[2], v[2], self.z, beta_z)
        return SeparableJet(
            u=(x[0], y[0], z[0]),
            V=x[1] + y[1] + z[1],
            grad_p=(x[2], y[2], z[2]),
            grad_v=(x[3], y[3], z[3]),
            u_p=(x[4], y[4], z[4]),
            u_v=(x[5], y[5], z[5]),
            u_pp=(x[6], y[6], z[6]),
            u_vv=(x[7], y[7], z[7]),
            gv_p=(x[8], y[8], z[8]),
            gv_v=(x[9], y[9], z[9]),
        )

    @staticmethod
    def _axis_A(p: Scalar, v: Scalar, k: AxisGains, beta: float) -> tuple[Scalar, ...]:
        """One axis of version A: ``(u, V, ∂V/∂p, ∂V/∂v, u_p, u_v, u_pp, u_vv, gv_p, gv_v)``."""
        kp, kv, sp = k.k_p, k.k_v, k.sigma_p
        sp0, sp1, sp2 = _sat(p, sp)
        sv0, sv1, sv2 = _sat(v, k.sigma_v)
        h1, h1d, h1dd = kp * sp0, kp * sp1, kp * sp2
        h2, h2d, h2dd = kv * sv0, kv * sv1, kv * sv2
        H1 = kp * sp * ((sp * sp + p * p) ** 0.5 - sp)  # ∫₀^p h1
        c = 1.0 + beta * kv * kv
        V = c * H1 + beta * h1 * h2 + 0.5 * v * v + 0.5 * beta * (kv * kv * v * v - h2 * h2)
        Vp = c * h1 + beta * h1d * h2
        Vv = beta * h1 * h2d + v + beta * (kv * kv * v - h2 * h2d)
        gv_p = beta * h1d * h2d
        gv_v = beta * h1 * h2dd + 1.0 + beta * (kv * kv - h2d * h2d - h2 * h2dd)
        return (-h1 - h2, V, Vp, Vv, -h1d, -h2d, -h1dd, -h2dd, gv_p, gv_v)

    @staticmethod
    def _axis_B(p: Scalar, v: Scalar, k: AxisGains, beta: float) -> tuple[Scalar, ...]:
        """One axis of version B: same tuple as :meth:`_axis_A`."""
        kp, kv, sp = k.k_p, k.k_v, k.sigma_p
        sp0, sp1, sp2 = _sat(p, sp)
        sv0, sv1, sv2 = _sat(v, k.sigma_v)
        H1 = kp * sp * ((sp * sp + p * p) ** 0.5 - sp)
        V = H1 + beta * sp0 * sv0 + 0.5 * v * v
        Vp = kp * sp0 + beta * sp1 * sv0
        Vv = beta * sp0 * sv1 + v
        gv_p = beta * sp1 * sv1
        gv_v = beta * sp0 * sv2 + 1.0
        return (-kp * sp0 - kv * sv0, V, Vp, Vv, -kp * sp1, -kv * sv1, -kp * sp2, -kv * sv2, gv_p, gv_v)
