"""The law (13)–(32) for any double-integrator law and any ``V_θ``: the general form.

Frame: the paper's inertial frame, **z-up**; SI (units as :mod:`vt_offboard.control.vector_thrust`).
The straight-line kernel :func:`vt_offboard.control.law_core.law_terms` (what
:meth:`~vt_offboard.control.vector_thrust.VectorThrustController.evaluate` and every batch path
run) has the saturated PD's diagonal Jacobians and the two ``V_θ`` families written in; this form
goes through the objects' methods instead, for a law or ``V_θ`` that kernel does not cover (and
for the ``ξ`` (22) of a state outside the admissible set, which the callers name in their error).
Pure: no I/O, no clock, no global state.
"""

from __future__ import annotations

from vt_offboard.control.barrier import VTheta
from vt_offboard.control.double_integrator import DoubleIntegratorLaw
from vt_offboard.control.law_types import LawInput, LawOutput, new_output


def law_general(
    law: DoubleIntegratorLaw,
    v_theta: VTheta,
    k_theta: float,
    v_omega: float,
    k_omega: float,
    x: LawInput,
) -> LawOutput:
    """The law for any :class:`DoubleIntegratorLaw` and any :class:`VTheta`, through their
    objects: the jet's directional derivatives (full Jacobians for a law that couples
    the axes, as ``tests/numerics/test_plugin_law.py``'s) and ``V_θ.eval``.

    Why a second form of (13)–(32): compiled code cannot call an arbitrary Python law,
    and the straight-line kernel has the saturated PD's diagonal Jacobians written in.
    It is used only for a law or ``V_θ`` the kernel does not cover (and for the ``ξ`` of
    a state outside the admissible set); it is checked against the independent
    reference of ``tests/numerics/reference_law.py`` and numerical derivatives, not
    against the kernel. Components are floats or (N,) arrays.
    """
    p, v, n, w, g, gd, gdd = x
    jet = law.jet(p, v)
    u0, u1, u2 = jet.u
    q0, q1, q2 = jet.grad_v
    gp0, gp1, gp2 = jet.grad_p
    V_di = jet.V
    n0, n1, n2 = n
    w0, w1, w2 = w
    g0, g1, g2 = g
    A0, A1, A2 = g0 + u0, g1 + u1, g2 + u2  # (13) Tcl
    N = (A0 * A0 + A1 * A1 + A2 * A2) ** 0.5
    iN = 1.0 / N
    c0, c1, c2 = iN * A0, iN * A1, iN * A2  # (14) n_cl
    T = n0 * A0 + n1 * A1 + n2 * A2  # (19)
    a0, a1, a2 = T * n0 - g0, T * n1 - g1, T * n2 - g2  # v̇ = T^cl n − g along (1)
    v0, v1, v2 = v
    du = jet.du(v, (a0, a1, a2))  # d/dt Tcl = ġ + J_p u v + J_v u v̇
    D0, D1, D2 = gd[0] + du[0], gd[1] + du[1], gd[2] + du[2]
    o0 = iN * (c1 * D2 - c2 * D1)  # (17) ω_n_cl = S(n_cl) Ṫcl / ‖Tcl‖
    o1 = iN * (c2 * D0 - c0 * D2)
    o2 = iN * (c0 * D1 - c1 * D0)
    xi = 1.0 - (n0 * c0 + n1 * c1 + n2 * c2)  # (22)
    Vth, Vth1, Vth2 = v_theta.eval(xi)
    k = N / Vth1
    s0, s1, s2 = n1 * q2 - n2 * q1, n2 * q0 - n0 * q2, n0 * q1 - n1 * q0  # S(n) ∂V_di/∂v
    x0, x1, x2 = c1 * n2 - c2 * n1, c2 * n0 - c0 * n2, c0 * n1 - c1 * n0  # S(n_cl) n
    W0 = o0 - k_theta * x0 - k * s0  # (25)
    W1 = o1 - k_theta * x1 - k * s1
    W2 = o2 - k_theta * x2 - k * s2

    # (30): d/dt ω^cl along ṗ = v, v̇ = a, ṅ = S(ω) n with the actual ω.
    m0, m1, m2 = w1 * n2 - w2 * n1, w2 * n0 - w0 * n2, w0 * n1 - w1 * n0  # ṅ
    Td = (m0 * A0 + m1 * A1 + m2 * A2) + (n0 * D0 + n1 * D1 + n2 * D2)
    b0, b1, b2 = Td * n0 + T * m0 - gd[0], Td * n1 + T * m1 - gd[1], Td * n2 + T * m2 - gd[2]
    h = jet.du((a0, a1, a2), (b0, b1, b2))  # d²/dt² Tcl = g̈ + J u (v̇, v̈) + D²u[…]
    f = jet.d2u(v, (a0, a1, a2))
    E0, E1, E2 = gdd[0] + (h[0] + f[0]), gdd[1] + (h[1] + f[1]), gdd[2] + (h[2] + f[2])
    Nd = c0 * D0 + c1 * D1 + c2 * D2  # d/dt ‖Tcl‖
    cd0, cd1, cd2 = iN * (D0 - Nd * c0), iN * (D1 - Nd * c1), iN * (D2 - Nd * c2)  # ṅ_cl
    od0 = iN * ((cd1 * D2 - cd2 * D1) + (c1 * E2 - c2 * E1) - Nd * o0)
    od1 = iN * ((cd2 * D0 - cd0 * D2) + (c2 * E0 - c0 * E2) - Nd * o1)
    od2 = iN * ((cd0 * D1 - cd1 * D0) + (c0 * E1 - c1 * E0) - Nd * o2)
    xid = -(m0 * c0 + m1 * c1 + m2 * c2) - (n0 * cd0 + n1 * cd1 + n2 * cd2)
    kd = (Nd - k * Vth2 * xid) / Vth1
    r0, r1, r2 = jet.dgrad_v(v, (a0, a1, a2))  # d/dt ∂V_di/∂v
    sd0 = (m1 * q2 - m2 * q1) + (n1 * r2 - n2 * r1)
    sd1 = (m2 * q0 - m0 * q2) + (n2 * r0 - n0 * r2)
    sd2 = (m0 * q1 - m1 * q0) + (n0 * r1 - n1 * r0)
    xd0 = (cd1 * n2 - cd2 * n1) + (c1 * m2 - c2 * m1)
    xd1 = (cd2 * n0 - cd0 * n2) + (c2 * m0 - c0 * m2)
    xd2 = (cd0 * n1 - cd1 * n0) + (c0 * m1 - c1 * m0)
    t0 = od0 - k_theta * xd0 - (kd * s0 + k * sd0)  # (30)
    t1 = od1 - k_theta * xd1 - (kd * s1 + k * sd1)
    t2 = od2 - k_theta * xd2 - (kd * s2 + k * sd2)

    d0, d1, d2 = w0 - W0, w1 - W1, w2 - W2
    e0, e1, e2 = n1 * d2 - n2 * d1, n2 * d0 - n0 * d2, n0 * d1 - n1 * d0  # (28)
    nt = n0 * t0 + n1 * t1 + n2 * t2
    nW = n0 * W0 + n1 * W1 + n2 * W2
    z = Vth1 / v_omega
    tau = (  # (31); S(n) n_cl = −S(n_cl) n
        (t0 - nt * n0) + nW * (n1 * W2 - n2 * W1) + k_omega * (n1 * e2 - n2 * e1) - z * x0,
        (t1 - nt * n1) + nW * (n2 * W0 - n0 * W2) + k_omega * (n2 * e0 - n0 * e2) - z * x1,
        (t2 - nt * n2) + nW * (n0 * W1 - n1 * W0) + k_omega * (n0 * e1 - n1 * e0) - z * x2,
    )
    ee = e0 * e0 + e1 * e1 + e2 * e2
    V = V_di + Vth + 0.5 * v_omega * ee  # (23), (32)
    W_di = -(gp0 * v0 + gp1 * v1 + gp2 * v2) - (q0 * u0 + q1 * u1 + q2 * u2)  # (12)
    W = W_di + k_theta * Vth1 * (x0 * x0 + x1 * x1 + x2 * x2) + k_omega * v_omega * ee  # (24), (32)

    ig = 1.0 / (g0 * g0 + g1 * g1 + g2 * g2) ** 0.5
    ns0, ns1, ns2 = ig * g0, ig * g1, ig * g2  # (15)
    return new_output(  # LawOutput(...) without its Python-level __new__
        (
            T,
            (W0, W1, W2),
            tau,
            V,
            W,
            xi,
            (c0, c1, c2),
            (ns0, ns1, ns2),
            (  # (18)
                ig * (ns1 * gd[2] - ns2 * gd[1]),
                ig * (ns2 * gd[0] - ns0 * gd[2]),
                ig * (ns0 * gd[1] - ns1 * gd[0]),
            ),
            (o0, o1, o2),
            (e0, e1, e2),
            (t0, t1, t2),
        )
    )


__all__ = ["law_general"]
