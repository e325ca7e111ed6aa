"""An independent reference for the law (13)–(32), for tests only.

Written from equations.md in matrix form (``S(a)`` and ``Π(x)`` as 3×3 matrices, numpy), with
none of the controller's code: no ``_kernel``, no closed-form time derivatives. Its building
blocks are the double-integrator law's jet (``u``, ``V_di``, ``∂V_di/∂v``, the Jacobians of
``u``) and ``V_θ``, each checked against numerical differentiation in ``test_derivatives.py``.
The time derivative ``τ_ω_cl`` (30) is a central difference of this module's ``ω^cl`` along the
flow of system (1) with this module's ``T^cl``: the controller's closed forms are then compared
with numbers they had no part in.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from vt_offboard.control import VectorThrustController, jacobians

Vec = np.ndarray


def S(a: Vec) -> np.ndarray:
    """The skew matrix: ``S(a) b = a × b``."""
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def Pi(x: Vec) -> np.ndarray:
    """``Π(x) = I − x xᵀ``."""
    return np.eye(3) - np.outer(x, x)


@dataclass(frozen=True)
class Ref:
    """The reference's values at one state (same names as the controller's LawOutput)."""

    thrust: float
    n_cl: Vec
    xi: float
    omega_n_cl: Vec
    omega_cl: Vec
    e_omega: Vec
    V: float
    W: float
    n_star: Vec
    omega_star: Vec


def _vec(x: object) -> Vec:
    return np.asarray(x, dtype=float)


def reference(ctrl: VectorThrustController, p: Vec, v: Vec, n: Vec, w: Vec, g: Vec, gd: Vec) -> Ref:
    """(13), (14), (15), (17), (18), (19), (22), (24), (25), (28), (32) at one state."""
    jet = ctrl.law.jet(tuple(p), tuple(v))
    u, grad_p, grad_v = _vec(jet.u), _vec(jet.grad_p), _vec(jet.grad_v)
    Jp, Jv = jacobians(jet)
    Tc = g + u  # (13)
    N = float(np.linalg.norm(Tc))
    ncl = Tc / N  # (14)
    T = float(n @ Tc)  # (19)
    bracket = gd + Jp @ v + Jv @ (u - Pi(n) @ Tc)  # d/dt Tcl along the closed loop
    om_n = S(ncl) @ bracket / N  # (17)
    xi = 1.0 - float(n @ ncl)  # (22)
    Vth, Vth1, _ = (float(x) for x in ctrl.v_theta.eval(xi))
    omega_cl = om_n - ctrl.k_theta * S(ncl) @ n - (N / Vth1) * S(n) @ grad_v  # (25)
    W_di = -(grad_p @ v) - (grad_v @ u)  # (12)
    W_bar = W_di + ctrl.k_theta * Vth1 * float(np.sum((S(n) @ ncl) ** 2))  # (24)
    e_w = S(n) @ (w - omega_cl)  # (28)
    V = float(jet.V) + Vth + 0.5 * ctrl.v_omega * float(e_w @ e_w)  # (23), V_ω, (32)
    W = float(W_bar) + 2.0 * ctrl.k_omega * 0.5 * ctrl.v_omega * float(e_w @ e_w)  # (32)
    n_star = g / np.linalg.norm(g)  # (15)
    omega_star = S(n_star) @ gd / np.linalg.norm(g)  # (18)
    return Ref(T, ncl, xi, om_n, omega_cl, e_w, V, float(W), n_star, omega_star)


def flow(
    ctrl: VectorThrustController,
    state: tuple[Vec, ...],
    tau: Vec | None = None,
) -> Callable[[float], tuple[Vec, ...]]:
    """``h ↦ x + h ẋ`` along system (1) with ``T = T^cl`` of the reference (first order: exact
    for a first derivative at h = 0). ``τ`` drives ``ω̇ = Π(n) τ`` (zero if None)."""
    p, v, n, w, g, gd, gdd = state
    T = reference(ctrl, p, v, n, w, g, gd).thrust
    a = T * n - g  # v̇ = T n − g   (1)
    wd = np.zeros(3) if tau is None else Pi(n) @ tau  # ω̇ = Π(n) τ   (1)

    def at(h: float) -> tuple[Vec, ...]:
        return (p + h * v, v + h * a, n + h * (S(w) @ n), w + h * wd, g + h * gd, gd + h * gdd)

    return at


def central(f: Callable[[float], Vec | float], h: float = 1e-5) -> Vec:
    """d/dh f at 0, 4th-order central difference."""
    y = [np.asarray(f(k * h), dtype=float) for k in (2, 1, -1, -2)]
    return (-y[0] + 8 * y[1] - 8 * y[2] + y[3]) / (12 * h)


def tau_omega_cl(ctrl: VectorThrustController, state: tuple[Vec, ...]) -> Vec:
    """(30): the time derivative of the reference ``ω^cl`` along the reference flow."""
    at = flow(ctrl, state)
    return central(lambda h: reference(ctrl, *at(h)).omega_cl)


def tau_cl(ctrl: VectorThrustController, state: tuple[Vec, ...]) -> Vec:
    """(31) with the numerical (30)."""
    p, v, n, w, g, gd, _ = state
    r = reference(ctrl, p, v, n, w, g, gd)
    Vth1 = float(ctrl.v_theta.eval(r.xi)[1])
    return (
        Pi(n) @ tau_omega_cl(ctrl, state)
        + S(n) @ r.omega_cl * float(n @ r.omega_cl)
        + ctrl.k_omega * S(n) @ r.e_omega
        + (Vth1 / ctrl.v_omega) * S(n) @ r.n_cl
    )
