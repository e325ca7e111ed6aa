"""The law (13)–(32), written once: the arithmetic every path of the law runs.

Frame: the paper's z-up inertial frame; units as :mod:`vt_offboard.control.vector_thrust`
(``p`` m, ``v`` m/s, ``ω`` rad/s, ``g``/``T`` m/s², ``ġ`` m/s³, ``g̈`` m/s⁴, ``τ`` rad/s²).

The law is three stages, for any double-integrator law and any ``V_θ``:
:func:`thrust_terms` ((13), (14), (19), (22) and ``v̇``), :func:`flow_terms` (``Ṫcl``, ``ṅ``,
``v̈`` along (1)) and :func:`omega_tau_terms` ((15), (17), (18), (23)–(32)). Between them the
caller supplies the double-integrator law's jet along the closed-loop flow and ``V_θ`` at
``ξ`` (21). Two callers feed them:

* :func:`law_terms` (and :func:`law_scalar`, its fields named), for the laws the campaigns
  vary — the saturated PD of [14] with Lyapunov version A or B (gains per axis group, its
  diagonal jet :func:`~vt_offboard.control.double_integrator.axis_jet`), ``V_θ`` linear or
  barrier (21) with its ``ε`` and ``α``, and ``k_θ``, ``v_ω``, ``k_ω`` — as straight-line
  arithmetic in numba's subset. It is plain Python, and its components may be floats (one
  state) or (N,) numpy arrays (N states): so it is what :meth:`VectorThrustController.evaluate
  <vt_offboard.control.vector_thrust.VectorThrustController.evaluate>` runs (floats, CPython),
  what the numpy path of ``evaluate_batch`` runs (arrays, block by block) and, compiled by
  numba through :mod:`vt_offboard.control.kernel_scalar` (the stages inlined), what the
  compiled paths run (a compiled ``evaluate_batch``, the campaign's closed loop). The law's
  settings come in as one :class:`LawParams` (from :func:`law_params`).
* :func:`vt_offboard.control.law_general.law_general`, for any other law or ``V_θ``, through
  their objects' methods (``DIJet.du``, ``d2u``, ``dgrad_v``, ``VTheta.eval``).

This module imports no numba: the bridge's law loads without it.

No input check (the public paths validate): ``n`` must be unit and the inputs finite. Outside
the admissible set (``ξ ≥ ε`` (22), or ``‖g + u‖ = 0`` giving a NaN ``ξ``) a single state
gives :data:`NAN_OUTPUT` (every output NaN; :func:`law_scalar`'s ``valid`` False), as a masked
row of ``evaluate_batch``; on arrays every row is computed and the caller masks the rows with
``ξ ≥ ε``.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

from vt_offboard.control.barrier import BarrierVTheta, LinearVTheta, barrier_terms, linear_terms
from vt_offboard.control.double_integrator import (
    AxisConstants,
    SaturatedPD,
    axis_constants,
    axis_jet,
    w_di,
)
from vt_offboard.control.geometry import Scalar, Vec
from vt_offboard.errors import ConfigError


class LawParams(NamedTuple):
    """The law's settings as floats and flags (:func:`law_params` builds it).

    The saturated PD per axis group, ``axis_xy`` (x and y) and ``axis_z``: the constants of
    :func:`~vt_offboard.control.double_integrator.axis_jet` (its gains ``k_p`` 1/s², ``k_v``
    1/s, ``σ_p`` m, ``σ_v`` m/s and the Lyapunov ``β`` and version, by
    :func:`~vt_offboard.control.double_integrator.axis_constants`). ``V_θ`` (21): ``barrier``
    (else linear ``k s``), gain ``vt_k``, ``eps`` (``inf`` for the linear one unless set),
    exponent ``alpha``. Then ``k_θ``, ``v_ω``, ``k_ω`` of (25), (31), (32).
    """

    axis_xy: AxisConstants
    axis_z: AxisConstants
    barrier: bool
    vt_k: float
    eps: float
    alpha: float
    k_theta: float
    v_omega: float
    k_omega: float


class ScalarLawOutput(NamedTuple):
    """The law at one state, the fields of :class:`~vt_offboard.control.vector_thrust.LawOutput`
    as named floats (``_x``/``_y``/``_z``: the components of a vector), plus ``valid``.

    ``thrust`` ``T^cl`` (19) m/s²; ``omega_cl`` ``ω^cl`` (25); ``tau`` ``τ^cl`` (31); ``V``, ``W``
    (23), (24), (32); ``xi`` ``ξ`` (22); ``n_cl`` (14); ``n_star`` (15); ``omega_star`` (18);
    ``omega_n_cl`` (17); ``e_omega`` (28); ``tau_omega_cl`` (30).
    """

    thrust: float
    omega_cl_x: float
    omega_cl_y: float
    omega_cl_z: float
    tau_x: float
    tau_y: float
    tau_z: float
    V: float
    W: float
    xi: float
    n_cl_x: float
    n_cl_y: float
    n_cl_z: float
    n_star_x: float
    n_star_y: float
    n_star_z: float
    omega_star_x: float
    omega_star_y: float
    omega_star_z: float
    omega_n_cl_x: float
    omega_n_cl_y: float
    omega_n_cl_z: float
    e_omega_x: float
    e_omega_y: float
    e_omega_z: float
    tau_omega_cl_x: float
    tau_omega_cl_y: float
    tau_omega_cl_z: float
    valid: bool


def law_params(controller: Any) -> LawParams:
    """The :class:`LawParams` of a :class:`~vt_offboard.control.vector_thrust.
    VectorThrustController`; :class:`ConfigError` for a law the kernel does not cover (another
    double-integrator law or ``V_θ`` family: use ``evaluate``/``evaluate_batch``)."""
    law, vt = controller.law, controller.v_theta
    if type(law) is not SaturatedPD:
        raise ConfigError(f"the scalar kernel covers the saturated PD only, not {type(law)}")
    if type(vt) is BarrierVTheta:
        barrier, alpha = True, float(vt.alpha)
    elif type(vt) is LinearVTheta:
        barrier, alpha = False, 1.0
    else:
        raise ConfigError(f"the scalar kernel covers linear and barrier V_θ, not {type(vt)}")
    b_xy, b_z = law.betas
    xy, z = law.xy, law.z
    version_b = law.lyapunov == "B"
    return LawParams(
        axis_constants(
            float(xy.k_p),
            float(xy.k_v),
            float(xy.sigma_p),
            float(xy.sigma_v),
            float(b_xy),
            version_b,
        ),
        axis_constants(
            float(z.k_p),
            float(z.k_v),
            float(z.sigma_p),
            float(z.sigma_v),
            float(b_z),
            version_b,
        ),
        barrier,
        float(vt.k),
        float(vt.eps),
        alpha,
        float(controller.k_theta),
        float(controller.v_omega),
        float(controller.k_omega),
    )


def outside(xi: Scalar, eps: float) -> bool:
    """Whether one state is outside the admissible set, ``ξ ≥ ε`` (22) or a NaN ``ξ``.

    Always False for (N,) arrays: every row is computed and the caller masks its rows (a
    branch on an array has no meaning). Compiled, ``not xi < eps`` (its numba form is
    registered by :mod:`vt_offboard.control.kernel_scalar`: compiled code has floats only).
    """
    return isinstance(xi, float) and not xi < eps


_NAN = math.nan
#: What :func:`law_terms` gives for a single state outside the admissible set (22), this very
#: object (a caller tests ``out is NAN_OUTPUT``): ``LawOutput``'s fields, nested, all NaN.
_NAN3 = (_NAN, _NAN, _NAN)
NAN_OUTPUT = (_NAN, _NAN3, _NAN3, _NAN, _NAN, _NAN, _NAN3, _NAN3, _NAN3, _NAN3, _NAN3, _NAN3)


# The law in three stages, for any double-integrator law and any V_θ: between them the caller
# supplies what depends on the law's jet once the flow is known (its directional derivatives
# along (ṗ, v̇) = (v, T^cl n − g), then along (v̇, v̈)) and V_θ at ξ. law_terms feeds them the
# saturated PD's diagonal jet (axis_jet) and V_θ's two families, straight-line (so numba
# compiles it, inlining the stages); law_general the objects' methods (any law, any V_θ).
# Vectors cross the stages as 3-tuples: fewer values through each call (CPython), and a call
# of 30 arguments or more is compiled by CPython as f(*args), which numba does not inline.
def thrust_terms(u0: Scalar, u1: Scalar, u2: Scalar, g: Vec, n: Vec) -> tuple[Any, ...]:
    """Stage 1 of the law, from the double-integrator law's ``u``, ``g`` and ``n``:
    ``(A, ‖A‖, 1/‖A‖, n_cl, ξ, T^cl, v̇)`` (vectors as 3-tuples), with ``A = T_cl = g + u``
    (13), ``n_cl = A/‖A‖`` (14), ``ξ = 1 − nᵀn_cl`` (22), ``T^cl = nᵀA`` (19) and
    ``v̇ = T^cl n − g`` along (1)."""
    g0, g1, g2 = g
    n0, n1, n2 = n
    A0, A1, A2 = g0 + u0, g1 + u1, g2 + u2  # (13) Tcl = g + u
    N = (A0 * A0 + A1 * A1 + A2 * A2) ** 0.5  # ** 0.5: floats and arrays
    iN = 1.0 / N
    c0, c1, c2 = iN * A0, iN * A1, iN * A2  # (14) n_cl
    xi = 1.0 - (n0 * c0 + n1 * c1 + n2 * c2)  # (22)
    T = n0 * A0 + n1 * A1 + n2 * A2  # (19)
    a = (T * n0 - g0, T * n1 - g1, T * n2 - g2)  # v̇ = T^cl n − g along (1)
    return (A0, A1, A2), N, iN, (c0, c1, c2), xi, T, a


def flow_terms(
    du0: Scalar, du1: Scalar, du2: Scalar, gd: Vec, A: Vec, T: Scalar, n: Vec, w: Vec
) -> tuple[Vec, Vec, Vec]:
    """Stage 2, from ``du = J_p u v + J_v u v̇`` (the jet along stage 1's flow), ``ġ``, stage
    1's ``A`` and ``T^cl``, ``n`` and the actual ``ω``: ``(Ṫcl, ṅ, v̈)``, with
    ``Ṫcl = ġ + du``, ``ṅ = S(ω) n`` and ``v̈ = Ṫ^cl n + T^cl ṅ − ġ`` along (1) with
    ``T = T^cl`` (19)."""
    gd0, gd1, gd2 = gd
    A0, A1, A2 = A
    n0, n1, n2 = n
    w0, w1, w2 = w
    D0, D1, D2 = gd0 + du0, gd1 + du1, gd2 + du2  # d/dt Tcl = ġ + J_p u v + J_v u v̇
    m0, m1, m2 = w1 * n2 - w2 * n1, w2 * n0 - w0 * n2, w0 * n1 - w1 * n0  # ṅ = S(ω) n
    Td = (m0 * A0 + m1 * A1 + m2 * A2) + (n0 * D0 + n1 * D1 + n2 * D2)  # d/dt T^cl
    b = (Td * n0 + T * m0 - gd0, Td * n1 + T * m1 - gd1, Td * n2 + T * m2 - gd2)  # v̈
    return (D0, D1, D2), (m0, m1, m2), b


def omega_tau_terms(
    N: Scalar,
    iN: Scalar,
    c: Vec,
    xi: Scalar,
    T: Scalar,
    D: Vec,
    m: Vec,
    h0: Scalar,
    h1: Scalar,
    h2: Scalar,
    q0: Scalar,
    q1: Scalar,
    q2: Scalar,
    r0: Scalar,
    r1: Scalar,
    r2: Scalar,
    V_di: Scalar,
    W_di: Scalar,
    Vth: Scalar,
    Vth1: Scalar,
    Vth2: Scalar,
    n: Vec,
    w: Vec,
    g: Vec,
    gd: Vec,
    gdd: Vec,
    k_theta: float,
    v_omega: float,
    k_omega: float,
) -> tuple[Any, ...]:
    """Stage 3, the rest of the law: :class:`~vt_offboard.control.law_types.LawOutput`'s
    fields in order (vectors as 3-tuples).

    Inputs: stage 1's ``‖A‖``, ``1/‖A‖``, ``n_cl``, ``ξ``, ``T^cl``; stage 2's ``Ṫcl``, ``ṅ``;
    from the jet ``h = J u (v̇, v̈) + D²u[(v, v̇), (v, v̇)]``, ``q = ∂V_di/∂v``, ``r = d/dt
    ∂V_di/∂v = D(∂V_di/∂v)[(v, v̇)]``, ``V_di`` and ``W_di`` (12); ``V_θ, V_θ', V_θ''`` at ξ (21);
    the state's ``n``, ``ω``, the reference ``g, ġ, g̈``; ``k_θ``, ``v_ω``, ``k_ω``.
    Computes ``ω_n_cl`` (17), ``ω^cl`` (25), its exact derivative ``τ_ω_cl`` (30) along (1)
    with the actual ``ω``, ``e_ω`` (28), ``τ^cl`` (31), ``V`` and ``W`` (23), (24), (32),
    ``n⋆`` (15) and ``ω⋆`` (18).
    """
    c0, c1, c2 = c
    D0, D1, D2 = D
    m0, m1, m2 = m
    n0, n1, n2 = n
    w0, w1, w2 = w
    g0, g1, g2 = g
    gd0, gd1, gd2 = gd
    gdd0, gdd1, gdd2 = gdd
    o0 = iN * (c1 * D2 - c2 * D1)  # (17) ω_n_cl = S(n_cl) Ṫcl / ‖Tcl‖
    o1 = iN * (c2 * D0 - c0 * D2)
    o2 = iN * (c0 * D1 - c1 * D0)
    iV1 = 1.0 / Vth1
    k = N * iV1
    s0, s1, s2 = n1 * q2 - n2 * q1, n2 * q0 - n0 * q2, n0 * q1 - n1 * q0  # S(n) ∂V_di/∂v
    x0, x1, x2 = c1 * n2 - c2 * n1, c2 * n0 - c0 * n2, c0 * n1 - c1 * n0  # S(n_cl) n
    W0 = o0 - k_theta * x0 - k * s0  # (25)
    W1 = o1 - k_theta * x1 - k * s1
    W2 = o2 - k_theta * x2 - k * s2

    # (30): d/dt ω^cl along ṗ = v, v̇ = a, ṅ = S(ω) n with the actual ω
    E0, E1, E2 = gdd0 + h0, gdd1 + h1, gdd2 + h2  # d²/dt² Tcl
    Nd = c0 * D0 + c1 * D1 + c2 * D2  # d/dt ‖Tcl‖
    cd0, cd1, cd2 = iN * (D0 - Nd * c0), iN * (D1 - Nd * c1), iN * (D2 - Nd * c2)  # ṅ_cl
    od0 = iN * ((cd1 * D2 - cd2 * D1) + (c1 * E2 - c2 * E1) - Nd * o0)
    od1 = iN * ((cd2 * D0 - cd0 * D2) + (c2 * E0 - c0 * E2) - Nd * o1)
    od2 = iN * ((cd0 * D1 - cd1 * D0) + (c0 * E1 - c1 * E0) - Nd * o2)
    xid = -(m0 * c0 + m1 * c1 + m2 * c2) - (n0 * cd0 + n1 * cd1 + n2 * cd2)
    kd = (Nd - k * Vth2 * xid) * iV1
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
    # (31); S(n) n_cl = −S(n_cl) n
    tau0 = (t0 - nt * n0) + nW * (n1 * W2 - n2 * W1) + k_omega * (n1 * e2 - n2 * e1) - z * x0
    tau1 = (t1 - nt * n1) + nW * (n2 * W0 - n0 * W2) + k_omega * (n2 * e0 - n0 * e2) - z * x1
    tau2 = (t2 - nt * n2) + nW * (n0 * W1 - n1 * W0) + k_omega * (n0 * e1 - n1 * e0) - z * x2
    ee = e0 * e0 + e1 * e1 + e2 * e2
    V = V_di + Vth + 0.5 * v_omega * ee  # (23), (32)
    W = W_di + k_theta * Vth1 * (x0 * x0 + x1 * x1 + x2 * x2) + k_omega * v_omega * ee  # (24), (32)
    ig = 1.0 / (g0 * g0 + g1 * g1 + g2 * g2) ** 0.5
    ns0, ns1, ns2 = ig * g0, ig * g1, ig * g2  # (15)
    return (
        T,
        (W0, W1, W2),
        (tau0, tau1, tau2),
        V,
        W,
        xi,
        (c0, c1, c2),
        (ns0, ns1, ns2),
        (  # (18)
            ig * (ns1 * gd2 - ns2 * gd1),
            ig * (ns2 * gd0 - ns0 * gd2),
            ig * (ns0 * gd1 - ns1 * gd0),
        ),
        (o0, o1, o2),
        (e0, e1, e2),
        (t0, t1, t2),
    )


def law_terms(
    p: Vec,
    v: Vec,
    n: Vec,
    w: Vec,
    g: Vec,
    gd: Vec,
    gdd: Vec,
    lp: LawParams,
) -> tuple[Any, ...]:
    """The law (13)–(32) at the state ``(p, v, n, ω)`` and reference ``(g, ġ, g̈)`` (z-up, SI)
    for the saturated PD (8)–(12) and a linear or barrier ``V_θ`` (21):
    :class:`~vt_offboard.control.law_types.LawOutput`'s fields in order (vectors as 3-tuples;
    :func:`law_scalar` names them flat).

    The three stages (:func:`thrust_terms`, :func:`flow_terms`, :func:`omega_tau_terms`) fed
    with :func:`~vt_offboard.control.double_integrator.axis_jet`'s diagonal jet and
    :func:`~vt_offboard.control.barrier.barrier_terms` or :func:`~vt_offboard.control.barrier.
    linear_terms`. :data:`NAN_OUTPUT` when ``ξ ≥ ε`` (22) at a single state.
    """
    p0, p1, p2 = p
    v0, v1, v2 = v
    # the settings unpacked once (one unpack, not an attribute lookup per use)
    axy, az, barrier, vt_k, eps, alpha, k_theta, v_omega, k_omega = lp
    # the double-integrator law per axis (8)–(12): diagonal Jacobians
    u0, V_0, gp0, q0, up0, uv0, upp0, uvv0, gvp0, gvv0 = axis_jet(p0, v0, axy)
    u1, V_1, gp1, q1, up1, uv1, upp1, uvv1, gvp1, gvv1 = axis_jet(p1, v1, axy)
    u2, V_2, gp2, q2, up2, uv2, upp2, uvv2, gvp2, gvv2 = axis_jet(p2, v2, az)
    A, N, iN, c, xi, T, a = thrust_terms(u0, u1, u2, g, n)
    if outside(xi, eps):  # outside the admissible set (also a NaN ξ from ‖g + u‖ = 0)
        return NAN_OUTPUT
    a0, a1, a2 = a
    D, m, (b0, b1, b2) = flow_terms(
        up0 * v0 + uv0 * a0,  # J_p u v + J_v u v̇, diagonal
        up1 * v1 + uv1 * a1,
        up2 * v2 + uv2 * a2,
        gd, A, T, n, w,
    )  # fmt: skip
    # V_θ (21) and its derivatives at ξ: the barrier or the linear family
    Vth, Vth1, Vth2 = barrier_terms(xi, vt_k, eps, alpha) if barrier else linear_terms(xi, vt_k)
    return omega_tau_terms(
        N, iN, c, xi, T, D, m,
        # J u (v̇, v̈) + D²u[(v, v̇), (v, v̇)], diagonal, no mixed p–v term
        (up0 * a0 + uv0 * b0) + (upp0 * v0 * v0 + uvv0 * a0 * a0),
        (up1 * a1 + uv1 * b1) + (upp1 * v1 * v1 + uvv1 * a1 * a1),
        (up2 * a2 + uv2 * b2) + (upp2 * v2 * v2 + uvv2 * a2 * a2),
        q0, q1, q2,
        gvp0 * v0 + gvv0 * a0, gvp1 * v1 + gvv1 * a1, gvp2 * v2 + gvv2 * a2,  # d/dt ∂V/∂v
        V_0 + V_1 + V_2,
        w_di(gp0, gp1, gp2, q0, q1, q2, u0, u1, u2, v0, v1, v2),  # (12)
        Vth, Vth1, Vth2, n, w, g, gd, gdd, k_theta, v_omega, k_omega,
    )  # fmt: skip


def law_scalar(
    p0: Scalar,
    p1: Scalar,
    p2: Scalar,
    v0: Scalar,
    v1: Scalar,
    v2: Scalar,
    n0: Scalar,
    n1: Scalar,
    n2: Scalar,
    w0: Scalar,
    w1: Scalar,
    w2: Scalar,
    g0: Scalar,
    g1: Scalar,
    g2: Scalar,
    gd0: Scalar,
    gd1: Scalar,
    gd2: Scalar,
    gdd0: Scalar,
    gdd1: Scalar,
    gdd2: Scalar,
    lp: LawParams,
) -> ScalarLawOutput:
    """:func:`law_terms` as a :class:`ScalarLawOutput` (its fields named, flat; ``valid``:
    ``ξ < ε`` (22), false for the NaN of a state outside)."""
    (
        T, (W0, W1, W2), (t0, t1, t2), V, W, xi, (c0, c1, c2), (s0, s1, s2), (o0, o1, o2),
        (m0, m1, m2), (e0, e1, e2), (d0, d1, d2),
    ) = law_terms(
        (p0, p1, p2), (v0, v1, v2), (n0, n1, n2), (w0, w1, w2), (g0, g1, g2),
        (gd0, gd1, gd2), (gdd0, gdd1, gdd2), lp,
    )  # fmt: skip
    return ScalarLawOutput(
        T, W0, W1, W2, t0, t1, t2, V, W, xi, c0, c1, c2, s0, s1, s2, o0, o1, o2,
        m0, m1, m2, e0, e1, e2, d0, d1, d2, xi < lp.eps,
    )  # fmt: skip


__all__ = [
    "NAN_OUTPUT",
    "LawParams",
    "ScalarLawOutput",
    "flow_terms",
    "law_params",
    "law_scalar",
    "law_terms",
    "omega_tau_terms",
    "outside",
    "thrust_terms",
]
