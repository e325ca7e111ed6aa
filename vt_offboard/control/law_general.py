"""The law (13)–(32) for any double-integrator law and any ``V_θ``, through their objects.

Frame: the paper's inertial frame, **z-up**; SI (units as :mod:`vt_offboard.control.vector_thrust`).
The law's arithmetic is written once, in :mod:`vt_offboard.control.law_core`'s three stages
(:func:`~vt_offboard.control.law_core.thrust_terms`, :func:`~vt_offboard.control.law_core.
flow_terms`, :func:`~vt_offboard.control.law_core.omega_tau_terms`). :func:`~vt_offboard.
control.law_core.law_terms` feeds them the saturated PD's diagonal jet and ``V_θ``'s two
families written in (what ``evaluate`` and every batch path run, compiled or not); this module
feeds them a :class:`~vt_offboard.control.double_integrator.DIJet`'s directional derivatives
and ``V_θ.eval``, for a law or ``V_θ`` that kernel does not cover (and for the ``ξ`` (22) of
a state outside the admissible set, which the callers name in their error).
Pure: no I/O, no clock, no global state.
"""

from __future__ import annotations

from vt_offboard.control.barrier import VTheta
from vt_offboard.control.double_integrator import DoubleIntegratorLaw, W_di
from vt_offboard.control.law_core import flow_terms, omega_tau_terms, thrust_terms
from vt_offboard.control.law_types import LawInput, LawOutput, new_output


def law_general(
    law: DoubleIntegratorLaw,
    v_theta: VTheta,
    k_theta: float,
    v_omega: float,
    k_omega: float,
    x: LawInput,
) -> LawOutput:
    """The law (13)–(32) at ``x`` for any :class:`DoubleIntegratorLaw` and any
    :class:`VTheta`: :mod:`~vt_offboard.control.law_core`'s stages fed by the law's jet
    (``u``, ``∂V_di/∂p``, ``∂V_di/∂v``, ``V_di``, ``W_di`` (12) and the directional
    derivatives ``du``, ``d2u``, ``dgrad_v`` along the closed-loop flow: full Jacobians for a
    law that couples the axes, as ``tests/numerics/test_plugin_law.py``'s) and ``V_θ.eval``
    (21). Components are floats or (N,) arrays.
    """
    p, v, n, w, g, gd, gdd = x
    jet = law.jet(p, v)
    u0, u1, u2 = jet.u
    A, N, iN, c, xi, T, a = thrust_terms(u0, u1, u2, g, n)
    du0, du1, du2 = jet.du(v, a)  # J_p u v + J_v u v̇
    D, m, b = flow_terms(du0, du1, du2, gd, A, T, n, w)
    h = jet.du(a, b)  # J u (v̇, v̈)
    f = jet.d2u(v, a)  # D²u[(v, v̇), (v, v̇)]
    Vth, Vth1, Vth2 = v_theta.eval(xi)
    q0, q1, q2 = jet.grad_v
    r0, r1, r2 = jet.dgrad_v(v, a)  # d/dt ∂V_di/∂v
    out = omega_tau_terms(
        N, iN, c, xi, T, D, m, h[0] + f[0], h[1] + f[1], h[2] + f[2], q0, q1, q2, r0, r1, r2,
        jet.V, W_di(jet, v), Vth, Vth1, Vth2, n, w, g, gd, gdd, k_theta, v_omega, k_omega,
    )  # fmt: skip
    return new_output(out)  # LawOutput(...) without its Python-level __new__


__all__ = ["law_general"]
