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
from dataclasses import dataclass, field
from typing import Any, Literal, NamedTuple, Protocol

import numpy as np
from numpy.typing import NDArray

from vt_offboard.control.geometry import Scalar, Vec
from vt_offboard.errors import ConfigError


class DIJet(Protocol):
    """A double-integrator law and its Lyapunov pair, with derivatives, at one point (p, v)."""

    @property
    def u(self) -> Vec:
        """The law ``u(p, v)`` (m/s²)."""
        ...

    @property
    def V(self) -> Scalar:
        """``V_di(p, v)``."""
        ...

    @property
    def grad_p(self) -> Vec:
        """``∂V_di/∂p``."""
        ...

    @property
    def grad_v(self) -> Vec:
        """``∂V_di/∂v``."""
        ...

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
    """``W_di = −∂V_di/∂p · v − ∂V_di/∂v · u`` (12), positive definite for a valid pair
    (:func:`w_di` of the jet's values)."""
    (gp0, gp1, gp2), (q0, q1, q2), (u0, u1, u2), (v0, v1, v2) = jet.grad_p, jet.grad_v, jet.u, v
    return w_di(gp0, gp1, gp2, q0, q1, q2, u0, u1, u2, v0, v1, v2)


def w_di(
    gp0: Scalar,
    gp1: Scalar,
    gp2: Scalar,
    q0: Scalar,
    q1: Scalar,
    q2: Scalar,
    u0: Scalar,
    u1: Scalar,
    u2: Scalar,
    v0: Scalar,
    v1: Scalar,
    v2: Scalar,
) -> Scalar:
    """``W_di = −∂V_di/∂p · v − ∂V_di/∂v · u`` (12) from the components of ``∂V_di/∂p`` (gp),
    ``∂V_di/∂v`` (q), ``u`` and ``v``: the one formula of it, plain Python on floats or (N,)
    arrays, and inlined into the compiled kernel (:mod:`vt_offboard.control.kernel_scalar`)."""
    return -(gp0 * v0 + gp1 * v1 + gp2 * v2) - (q0 * u0 + q1 * u1 + q2 * u2)


def jacobians(jet: DIJet) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The 3×3 Jacobians ``(J_p u, J_v u)`` of a single-state jet, built from ``du``."""
    zero = (0.0, 0.0, 0.0)
    basis = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    Jp = np.array([jet.du(e, zero) for e in basis], dtype=np.float64).T
    Jv = np.array([jet.du(zero, e) for e in basis], dtype=np.float64).T
    return Jp, Jv


class SeparableJet(NamedTuple):
    """Jet of a law whose axis ``i`` depends on ``(p_i, v_i)`` only: all Jacobians are diagonal.

    Coefficients per axis: ``u_p = ∂u_i/∂p_i``, ``u_v = ∂u_i/∂v_i``, ``u_pp``, ``u_vv`` (the mixed
    ``∂²u/∂p∂v`` is zero for the laws here), ``gv_p = ∂²V/∂v_i∂p_i``, ``gv_v = ∂²V/∂v_i²``.
    Immutable; a NamedTuple because it is built once per evaluation on the hot path.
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
        return (
            a[0] * dp[0] + b[0] * dv[0],
            a[1] * dp[1] + b[1] * dv[1],
            a[2] * dp[2] + b[2] * dv[2],
        )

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
        return (
            a[0] * dp[0] + b[0] * dv[0],
            a[1] * dp[1] + b[1] * dv[1],
            a[2] * dp[2] + b[2] * dv[2],
        )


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
                raise ConfigError(
                    f"saturated PD gain {name} must be a finite number > 0, got {value!r}"
                )

    @property
    def u_inf(self) -> float:
        """Bound ``k_p σ_p + k_v σ_v`` of ``|u_i|`` on this axis (m/s²)."""
        return self.k_p * self.sigma_p + self.k_v * self.sigma_v

    @property
    def beta_B_max(self) -> float:
        """Upper bound of ``β`` for Lyapunov version B: ``k_v / (1 + k_v² / (4 k_p))``."""
        return self.k_v / (1.0 + self.k_v**2 / (4.0 * self.k_p))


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
    _cache: dict[str, Any] = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.lyapunov not in ("A", "B"):
            raise ConfigError(f"Lyapunov version must be 'A' or 'B', got {self.lyapunov!r}")
        if self.beta_B is not None:
            if self.lyapunov != "B":
                raise ConfigError("beta_B is only used by Lyapunov version B")
            if len(self.beta_B) != 2:
                raise ConfigError(f"beta_B is (β_xy, β_z), got {self.beta_B!r}")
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

    @property
    def betas(self) -> tuple[float, float]:
        """``(β_xy, β_z)`` of the Lyapunov function in use."""
        if self.lyapunov == "A":
            return 1.0 / (2.0 * self.xy.k_p), 1.0 / (2.0 * self.z.k_p)
        if self.beta_B is not None:
            return self.beta_B
        return 0.5 * self.xy.beta_B_max, 0.5 * self.z.beta_B_max

    def jet(self, p: Vec, v: Vec) -> SeparableJet:
        """The law, ``V_di``, its gradient and second derivatives at ``(p, v)``."""
        # per-axis tuples transposed into per-field 3-vectors by zip (in C: building the ten
        # vectors one index at a time cost a third of the law)
        u, V, gp, gv, up, uv, upp, uvv, gvp, gvv = zip(*self.axes(p, v), strict=True)
        return SeparableJet(u, V[0] + V[1] + V[2], gp, gv, up, uv, upp, uvv, gvp, gvv)

    def axes(self, p: Vec, v: Vec) -> tuple[tuple[Scalar, ...], ...]:
        """The jet per axis, untransposed: for x, y, z the tuple ``(u, V, ∂V/∂p, ∂V/∂v, u_p,
        u_v, u_pp, u_vv, gv_p, gv_v)`` of :func:`axis_jet` (the same numbers as :meth:`jet`,
        without building its ten 3-vectors)."""
        try:
            axis, cxy, cz = self._cache["plan"]
        except KeyError:
            axis, cxy, cz = self._plan
        return axis(p[0], v[0], cxy), axis(p[1], v[1], cxy), axis(p[2], v[2], cz)

    @property
    def _plan(self) -> tuple[Any, AxisConstants, AxisConstants]:
        """The axis function and its constants, computed once (the jet runs every cycle)."""
        plan = self._cache.get("plan")
        if plan is None:
            b_xy, b_z = self.betas
            xy, z = self.xy, self.z
            version_b = self.lyapunov == "B"
            plan = (
                axis_jet,
                axis_constants(xy.k_p, xy.k_v, xy.sigma_p, xy.sigma_v, b_xy, version_b),
                axis_constants(z.k_p, z.k_v, z.sigma_p, z.sigma_v, b_z, version_b),
            )
            self._cache["plan"] = plan
        return plan


#: The constants of :func:`axis_jet` on one axis (:func:`axis_constants` builds them).
AxisConstants = tuple[
    bool, float, float, float, float, float, float, float, float, float, float, float
]


def axis_constants(
    kp: float, kv: float, sp: float, sv: float, beta: float, version_b: bool
) -> AxisConstants:
    """The constants of :func:`axis_jet` for gains ``k_p`` (1/s²), ``k_v`` (1/s), ``σ_p`` (m),
    ``σ_v`` (m/s), the Lyapunov ``β`` and version (B if ``version_b``, else A): the products of
    gains its formulas begin with, computed once per law, not once per axis and state.

    Each is the leading product of a formula as :func:`axis_jet` writes it (``k_p σ_p³`` is
    ``((k_p σ_p) σ_p) σ_p`` there too), so the numbers are those of the formulas unfolded.
    Version A: ``(False, σ_p², σ_v², σ_p, k_p σ_p, k_p σ_p³, k_v σ_v, k_v σ_v³, k_v², 1 + β k_v²,
    β, β/2)``; version B: ``(True, σ_p², σ_v², σ_p, σ_p³, σ_v, σ_v³, k_p σ_p, k_p, k_v, β, 0)``.
    """
    sp2, sv2 = sp * sp, sv * sv
    if not version_b:
        kv2 = kv * kv
        return (
            False, sp2, sv2, sp, kp * sp, kp * sp * sp * sp, kv * sv, kv * sv * sv * sv, kv2,
            1.0 + beta * kv2, beta, 0.5 * beta,
        )  # fmt: skip
    return (True, sp2, sv2, sp, sp * sp * sp, sv, sv * sv * sv, kp * sp, kp, kv, beta, 0.0)


def axis_jet(p: Scalar, v: Scalar, k: AxisConstants) -> tuple[Scalar, ...]:
    """One axis of the saturated PD and its Lyapunov function, version A (8)–(12) or B
    (equations.md, "The double-integrator law"): ``(u, V, ∂V/∂p, ∂V/∂v, u_p, u_v, u_pp, u_vv,
    gv_p, gv_v)``, the fields of :class:`SeparableJet` for this axis, at ``p`` (m), ``v``
    (m/s), with the gains' constants ``k`` (:func:`axis_constants`).

    ``u = −k_p σ(p; σ_p) − k_v σ(v; σ_v)`` with ``σ(x; s) = s x / √(s² + x²)``. Version A:
    ``h1 = k_p σ(p)``, ``h2 = k_v σ(v)``, ``H1 = ∫₀^p h1``, ``β = 1/(2 k_p)``; version B:
    ``V = H1 + β σ(p) σ(v) + v²/2``. The one formula of the saturated PD: plain Python on
    floats or (N,) arrays (``p``, ``v``), and inlined into the compiled kernel
    (:mod:`vt_offboard.control.kernel_scalar`).
    """
    # one division per variable: 1/r and 1/r² = (1/r)² stand in for the divisions by r, q
    # and q r (divisions are the slow part); ** 0.5 serves floats and arrays
    sp2, sv2 = k[1], k[2]  # σ_p², σ_v² (both versions)
    qp = sp2 + p * p
    rp = qp**0.5
    irp = 1.0 / rp
    iqp = irp * irp
    qv = sv2 + v * v
    rv = qv**0.5
    irv = 1.0 / rv
    iqv = irv * irv
    if not k[0]:  # version A
        _, _, _, sp, kp_sp, kp_sp3, kv_sv, kv_sv3, kv2, c, beta, half_beta = k
        h1 = kp_sp * p * irp
        h1d = kp_sp3 * (iqp * irp)  # k_p σ'(p) = k_p σ_p³ / (σ_p² + p²)^(3/2)
        h1dd = -3.0 * p * h1d * iqp  # k_p σ''(p)
        h2 = kv_sv * v * irv
        h2d = kv_sv3 * (iqv * irv)
        h2dd = -3.0 * v * h2d * iqv
        H1 = kp_sp * (rp - sp)
        V = c * H1 + beta * h1 * h2 + 0.5 * v * v + half_beta * (kv2 * v * v - h2 * h2)
        Vp = c * h1 + beta * h1d * h2
        Vv = beta * h1 * h2d + v + beta * (kv2 * v - h2 * h2d)
        gv_p = beta * h1d * h2d
        gv_v = beta * h1 * h2dd + 1.0 + beta * (kv2 - h2d * h2d - h2 * h2dd)
        return (-h1 - h2, V, Vp, Vv, -h1d, -h2d, -h1dd, -h2dd, gv_p, gv_v)
    _, _, _, sp, sp3, sv, sv3, kp_sp, kp, kv, beta, _ = k
    s_p = sp * p * irp  # σ(p; σ_p)
    s_pd = sp3 * (iqp * irp)
    s_pdd = -3.0 * p * s_pd * iqp
    s_v = sv * v * irv
    s_vd = sv3 * (iqv * irv)
    s_vdd = -3.0 * v * s_vd * iqv
    H1 = kp_sp * (rp - sp)
    V = H1 + beta * s_p * s_v + 0.5 * v * v
    Vp = kp * s_p + beta * s_pd * s_v
    Vv = beta * s_p * s_vd + v
    gv_p = beta * s_pd * s_vd
    gv_v = beta * s_p * s_vdd + 1.0
    return (
        -kp * s_p - kv * s_v,
        V,
        Vp,
        Vv,
        -kp * s_pd,
        -kv * s_vd,
        -kp * s_pdd,
        -kv * s_vdd,
        gv_p,
        gv_v,
    )
