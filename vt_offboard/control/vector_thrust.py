"""The vector-thrust controller of the paper: (13)–(32).

Frame: the paper's inertial frame, **z-up** (``e3 = [0, 0, 1]``, gravity along −e3); ``n`` is the
unit thrust axis in that frame. Units: ``p`` m, ``v`` m/s, ``ω`` rad/s, ``g``/``T`` m/s²,
``ġ`` m/s³, ``g̈`` m/s⁴, ``τ`` rad/s². ``T^cl`` is an acceleration (thrust force / mass).

The law is pure: the state ``(p, v, n, ω)`` and the reference ``(g, ġ, g̈)`` at the instant come in
as arguments; there is no clock, no I/O and no global state. Every derivative is in closed form:
``τ_ω_cl`` (30) is the exact time derivative of ``ω^cl`` (25) along the flow of system (1) with
``T = T^cl``, the actual ``ω`` entering through ``ṅ = S(ω) n``.
"""

from __future__ import annotations

import functools
import math
import sys
from dataclasses import dataclass, field
from typing import Any, Literal, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vt_offboard.control.barrier import BarrierVTheta, LinearVTheta, VTheta
from vt_offboard.control.double_integrator import DoubleIntegratorLaw, SaturatedPD
from vt_offboard.control.geometry import Scalar, Vec
from vt_offboard.control.law_core import LawParams, law_params, law_terms
from vt_offboard.errors import ConfigError, InvalidStateError

#: Standard gravity (m/s²), the paper's ``g``.
G_STANDARD = 9.81
#: Tolerance on ``|‖n‖ − 1|`` for a state to be accepted.
UNIT_TOL = 1e-6
#: Rows per block in the vectorised evaluation: keeps each temporary inside the CPU cache.
_BLOCK = 8192
#: Below this many states ``evaluate_batch`` does not load numba for its compiled path.
_COMPILED_MIN_ROWS = 100_000

Array = NDArray[np.float64]


class LawInput(NamedTuple):
    """The law's inputs at one instant: the state ``x = (p, v, n, ω)`` and the reference
    ``(g, ġ, g̈)`` of system (1), paper frame (z-up), SI.

    ``p`` m and ``v`` m/s (tracking errors ``p_Q − p_d``, ``v_Q − ṗ_d`` in Section V), ``n`` the
    unit thrust axis, ``omega`` rad/s, ``g`` m/s², ``g_dot`` m/s³, ``g_ddot`` m/s⁴. Each field is
    a 3-vector of components: floats for one state, (N,) arrays for N states (the convention of
    :mod:`vt_offboard.control.geometry`). The one declaration of the law's input list: the
    keyword names of :meth:`VectorThrustController.evaluate` and of ``evaluate_batch``, and the
    flight log's ``p_x`` … ``g_ddot_z`` columns, are these fields.

    :meth:`checked` builds one from anything array-like and validates it (finite, ``|‖n‖ − 1| ≤
    1e-6``, ``g ≠ 0``); :meth:`VectorThrustController.evaluate` validates the same way.
    A NamedTuple: immutable, slotted, and ``ctrl.evaluate(*x)`` passes it on.
    """

    p: Vec
    v: Vec
    n: Vec
    omega: Vec
    g: Vec
    g_dot: Vec
    g_ddot: Vec

    @classmethod
    def checked(
        cls,
        p: ArrayLike,
        v: ArrayLike,
        n: ArrayLike,
        omega: ArrayLike,
        g: ArrayLike,
        g_dot: ArrayLike,
        g_ddot: ArrayLike,
    ) -> LawInput:
        """One state as float 3-tuples, validated; :class:`InvalidStateError` names the fault."""
        return _validated(p, v, n, omega, g, g_dot, g_ddot)


class LawOutput(NamedTuple):
    """The law at one state, paper frame (z-up): floats, vectors as float 3-tuples.

    ``thrust`` is ``T^cl`` (19) in m/s²; ``omega_cl`` is ``ω^cl`` (25) and ``tau`` is ``τ^cl`` (31);
    ``V``/``W`` are ``V_x``/``W_x`` (32); ``xi`` is ``ξ`` (22); ``n_cl`` (14), ``n_star`` (15),
    ``omega_star`` (18), ``omega_n_cl`` (17), ``e_omega`` (28), ``tau_omega_cl`` (30).
    Immutable, and no numpy on the scalar path (a numpy (3,) array costs more to build than a
    term of the law to compute): ``np.asarray(out.tau)`` where an array is wanted; numpy
    operators take the tuples as they are (``out.tau - n * (n @ out.tau)`` with an array ``n``).
    The kernel fills the same fields with (N,) component arrays on the vectorised path.
    """

    thrust: Scalar
    omega_cl: Vec
    tau: Vec
    V: Scalar
    W: Scalar
    xi: Scalar
    n_cl: Vec
    n_star: Vec
    omega_star: Vec
    omega_n_cl: Vec
    e_omega: Vec
    tau_omega_cl: Vec


@dataclass(frozen=True, slots=True)
class LawOutputBatch:
    """The law over N states: the fields of :class:`LawOutput`, shapes (N,) or (N, 3).

    ``valid`` marks the rows computed; rows of an invalid state are NaN (only with
    ``invalid="mask"``; the default raises).
    """

    thrust: Array
    omega_cl: Array
    tau: Array
    V: Array
    W: Array
    xi: Array
    n_cl: Array
    n_star: Array
    omega_star: Array
    omega_n_cl: Array
    e_omega: Array
    tau_omega_cl: Array
    valid: NDArray[np.bool_]


_FIELDS = LawOutput._fields
#: ``LawOutput`` from a 12-tuple, as ``LawOutput._make`` builds it but without its checks
_new_output = functools.partial(tuple.__new__, LawOutput)


@dataclass(frozen=True, slots=True)
class VectorThrustController:
    """The controller (13)–(32) for a double-integrator law, a ``V_θ`` and gains.

    ``g_box = (r_xy, r_z)`` is the radius of the box ``B(g e3, r)`` of assumption (2) that ``g(t)``
    stays in; it enters the check of assumption (9) and the cone angle ``α⋆`` (Proposition 2).
    """

    law: DoubleIntegratorLaw = field(default_factory=SaturatedPD)
    v_theta: VTheta = field(default_factory=LinearVTheta)
    k_theta: float = 2.0
    v_omega: float = 10.0
    k_omega: float = 2.0
    g: float = G_STANDARD
    g_box: tuple[float, float] = (2.5, 0.0)
    #: The law's settings for the scalar kernel, built once (None: a law it does not cover).
    _lp: LawParams | None = field(init=False, default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("k_theta", "v_omega", "k_omega", "g"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ConfigError(f"{name} must be a finite number > 0, got {value!r}")
        r_xy, r_z = self.g_box
        if not (math.isfinite(r_xy) and math.isfinite(r_z) and r_xy >= 0 and r_z >= 0):
            raise ConfigError(
                f"gravity box radii (r_xy, r_z) must be finite and ≥ 0, got {self.g_box}"
            )
        if not r_z < self.g:
            raise ConfigError(f"assumption (2) needs r_z < g, got r_z = {r_z} ≥ g = {self.g}")
        u_z = self.law.u_inf[1]
        if not u_z < self.g - r_z:
            raise ConfigError(
                f"assumption (9) needs u∞_z < g − r_z so that thrust never vanishes: "
                f"u∞_z = {u_z:.6g} ≥ g − r_z = {self.g - r_z:.6g}; lower the z gains or r_z"
            )
        try:
            lp: LawParams | None = law_params(self)
        except ConfigError:
            lp = None  # another law or V_θ: the general path
        object.__setattr__(self, "_lp", lp)

    @property
    def alpha_star(self) -> float:
        """Cone angle ``α⋆`` of Proposition 2 (rad): ``e3ᵀ n_cl ≥ cos α⋆`` for g in the box."""
        r_xy, r_z = self.g_box
        u_xy, u_z = self.law.u_inf
        a = self.g - r_z - u_z
        b = r_xy + u_xy
        return math.acos(a / math.sqrt(a * a + 2.0 * b * b))

    # ------------------------------------------------------------------------------------------
    def _kernel(self, x: LawInput) -> LawOutput:
        """The whole law on components (floats: one state; (N,) arrays: N states).

        No check here: the public paths validate first. For the laws the scalar kernel covers
        (:attr:`_lp` set) this is :func:`~vt_offboard.control.law_core.law_terms`, the one
        source of the law's arithmetic (also what the compiled paths run); any other law goes
        through :meth:`_kernel_general`. A single state outside the admissible set (the
        kernel's NaN) is evaluated by :meth:`_kernel_general` too, for its ``ξ`` (22), which the
        callers name in their error.
        """
        lp = self._lp
        if lp is None:
            return self._kernel_general(x)
        (p0, p1, p2), (v0, v1, v2), (n0, n1, n2), (w0, w1, w2), (g0, g1, g2), gd, gdd = x
        # LawOutput's fields in order, vectors flat: T^cl, ω^cl (W), τ^cl (t), V, W, ξ, n_cl
        # (c), n⋆ (s), ω⋆ (o), ω_n_cl (m), e_ω (e), τ_ω_cl (d)
        try:
            (
                T, W0, W1, W2, t0, t1, t2, V, W, xi, c0, c1, c2, s0, s1, s2, o0, o1, o2,
                m0, m1, m2, e0, e1, e2, d0, d1, d2, valid,
            ) = law_terms(
                p0, p1, p2, v0, v1, v2, n0, n1, n2, w0, w1, w2, g0, g1, g2,
                gd[0], gd[1], gd[2], gdd[0], gdd[1], gdd[2], lp,
            )  # fmt: skip
            if not valid:
                return self._kernel_general(x)
        except ZeroDivisionError:
            # exactly on the boundary, where the law divides by zero: ‖g + u‖ = 0 (no thrust
            # direction) or ξ = ε (V_θ's barrier); named for the caller
            self._boundary_error(x)
            raise
        return _new_output(  # LawOutput(...) without its Python-level __new__
            (
                T,
                (W0, W1, W2),
                (t0, t1, t2),
                V,
                W,
                xi,
                (c0, c1, c2),
                (s0, s1, s2),
                (o0, o1, o2),
                (m0, m1, m2),
                (e0, e1, e2),
                (d0, d1, d2),
            )
        )

    def _boundary_error(self, x: LawInput) -> None:
        """Raise the :class:`InvalidStateError` for a state exactly on the admissible set's
        boundary: ``‖g + u‖ = 0`` (2), else ``ξ = ε`` (22)."""
        p, v, _, _, g, _, _ = x
        u = self.law.jet(p, v).u
        N = math.hypot(g[0] + u[0], g[1] + u[1], g[2] + u[2])
        self._check_result(self.v_theta.eps, N > 0.0)

    def _kernel_general(self, x: LawInput) -> LawOutput:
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
        k_theta, k_omega, v_omega = self.k_theta, self.k_omega, self.v_omega
        jet = self.law.jet(p, v)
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
        Vth, Vth1, Vth2 = self.v_theta.eval(xi)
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
        W = (
            W_di + k_theta * Vth1 * (x0 * x0 + x1 * x1 + x2 * x2) + k_omega * v_omega * ee
        )  # (24), (32)

        ig = 1.0 / (g0 * g0 + g1 * g1 + g2 * g2) ** 0.5
        ns0, ns1, ns2 = ig * g0, ig * g1, ig * g2  # (15)
        return _new_output(  # LawOutput(...) without its Python-level __new__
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

    def _check_result(self, xi: float, N_ok: bool) -> None:
        if not N_ok:
            raise InvalidStateError("‖g + u‖ is zero: g(t) is outside every admissible box (2)")
        if not xi < self.v_theta.eps:
            raise InvalidStateError(
                f"state outside the admissible set: ξ = 1 − nᵀn_cl = {xi:.6g} "
                f"≥ ε = {self.v_theta.eps:.6g} (22)"
            )

    def evaluate(
        self,
        p: ArrayLike,
        v: ArrayLike,
        n: ArrayLike,
        omega: ArrayLike,
        g: ArrayLike,
        g_dot: ArrayLike,
        g_ddot: ArrayLike,
    ) -> LawOutput:
        """Evaluate the law at one state; inputs are (3,) arrays in the paper frame (z-up).

        The fields of :class:`LawInput`, in its order (``ctrl.evaluate(*law_input)``).
        ``ω`` is used as given (the paper's state has ``nᵀω = 0``; the bridge passes ``Π(n) R Ω``).
        Outputs are floats and float 3-tuples (:class:`LawOutput`). Raises
        :class:`InvalidStateError` on a non-finite input, ``|‖n‖ − 1| > 1e-6`` or ``ξ ≥ ε``.
        """
        # the checked values go to the kernel as they are (it unpacks seven 3-vectors)
        r = self._kernel(_checked_values(p, v, n, omega, g, g_dot, g_ddot))  # type: ignore[arg-type]
        xi = r[5]  # .xi
        if not xi < self.v_theta.eps:  # also false for NaN
            self._check_result(xi, math.isfinite(xi))
        return r

    def evaluate_unchecked(self, x: LawInput) -> LawOutput:
        """The law at one state **without validating the inputs**: for a caller that guarantees
        them (finite float 3-tuples, ``‖n‖ = 1``, ``g ≠ 0``), such as an integrator that keeps
        ``n`` on the sphere. Same :class:`LawOutput` as :meth:`evaluate`.

        Still raises :class:`InvalidStateError` when ``ξ ≥ ε`` (22) or ``‖g + u‖ = 0``: outside
        the admissible set there is no law to evaluate. Inputs that break the guarantee give
        meaningless numbers (or NaN), not an error: use :meth:`evaluate` for anything untrusted.
        """
        r = self._kernel(x)
        xi = r.xi
        if not xi < self.v_theta.eps:
            self._check_result(xi, math.isfinite(xi))
        return r

    def evaluate_batch(
        self,
        p: ArrayLike,
        v: ArrayLike,
        n: ArrayLike,
        omega: ArrayLike,
        g: ArrayLike,
        g_dot: ArrayLike,
        g_ddot: ArrayLike,
        *,
        invalid: Literal["raise", "mask"] = "raise",
    ) -> LawOutputBatch:
        """Vectorised :meth:`evaluate` over N states: (N, 3) arrays in, (N,)/(N, 3) out.

        Same numbers as :meth:`evaluate` row by row. With ``invalid="mask"`` an invalid row gives
        NaN outputs and ``valid[i] = False`` instead of raising (log replay keeps what it can).

        With numba installed (the extra ``fast``) the saturated PD with a linear or barrier
        ``V_θ`` runs compiled (:mod:`vt_offboard.control.batch_compiled`, the same numbers to
        rounding) for 100 000 states or more, or once numba is loaded; otherwise, and for any
        other law, numpy runs the kernel block by block.
        """
        cols = [
            _as_n3(name, x)
            for name, x in zip(_INPUTS, (p, v, n, omega, g, g_dot, g_ddot), strict=True)
        ]
        N = {c.shape[0] for c in cols}
        if len(N) != 1:
            raise InvalidStateError(f"batch inputs have different lengths: {sorted(N)}")
        count = N.pop()
        compiled = self._batch_compiled(cols, count, invalid)
        if compiled is not None:
            return compiled
        # Block by block, start to end: each block's inputs are gathered component-major into
        # one (21, B) buffer that stays in cache (each component a contiguous row for the
        # kernel; strided views cost it ~10 %), and its outputs go straight to their rows of
        # one (28, N) array. Transposing whole (N, 3) inputs first cost as much as the kernel.
        O = np.empty((_OUT_ROWS, count))
        ok = np.empty(count, dtype=bool)
        X = np.empty((21, min(_BLOCK, count)))
        safe = np.concatenate(_safe_inputs(self.g))[:, None]
        eps = self.v_theta.eps
        xi_row = _OUT_SLICES[_FIELDS.index("xi")][0]
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            for lo in range(0, count, _BLOCK):
                hi = min(lo + _BLOCK, count)
                B = X[:, : hi - lo]
                for i, c in enumerate(cols):
                    B[3 * i : 3 * i + 3] = c[lo:hi].T
                good = np.isfinite(B).all(axis=0)
                nx, ny, nz, gx, gy, gz = B[6], B[7], B[8], B[12], B[13], B[14]
                good &= np.abs(np.sqrt(nx * nx + ny * ny + nz * nz) - 1.0) <= UNIT_TOL
                good &= gx * gx + gy * gy + gz * gz > 0.0
                if not good.all():
                    if invalid == "raise":
                        i = lo + int(np.flatnonzero(~good)[0])
                        raise InvalidStateError(
                            f"state {i} is invalid (non-finite input, |n| ≠ 1 or g = 0)"
                        )
                    B[:, ~good] = safe  # a harmless state in the invalid rows (B is a copy)
                res = self._kernel(LawInput(*((B[k], B[k + 1], B[k + 2]) for k in range(0, 21, 3))))
                for (r0, r1), val in zip(_OUT_SLICES, res, strict=True):
                    if r1 - r0 == 1:
                        O[r0, lo:hi] = val
                    else:
                        O[r0, lo:hi], O[r0 + 1, lo:hi], O[r0 + 2, lo:hi] = val
                xi = O[xi_row, lo:hi]
                inside = xi < eps  # false for NaN
                if invalid == "raise" and not inside.all():
                    i = int(np.flatnonzero(~inside)[0])
                    self._check_result(float(xi[i]), bool(np.isfinite(xi[i])))
                ok[lo:hi] = good & inside
        if not ok.all():
            O[:, ~ok] = np.nan
        out = {
            name: O[r0] if r1 - r0 == 1 else O[r0:r1].T
            for name, (r0, r1) in zip(_FIELDS, _OUT_SLICES, strict=True)
        }
        return LawOutputBatch(**out, valid=ok)

    def _batch_compiled(
        self, cols: list[Array], count: int, invalid: Literal["raise", "mask"]
    ) -> LawOutputBatch | None:
        """:meth:`evaluate_batch` by the compiled kernel; None when numba is absent (or
        ``VT_PURE=1``), the law is one the scalar kernel does not cover, or the batch is small
        and numba not loaded yet (importing it and loading the kernel, ~1 s, costs more than
        numpy takes for :data:`_COMPILED_MIN_ROWS` states: a replay of a short log)."""
        if count < _COMPILED_MIN_ROWS and "numba" not in sys.modules:
            return None
        from vt_offboard._jit import ENABLED  # noqa: PLC0415 (numba loads on first use)

        lp = self._lp
        if not ENABLED or lp is None:
            return None
        from vt_offboard.control import batch_compiled as bc  # noqa: PLC0415

        O = np.empty((_OUT_ROWS, count))
        status = np.empty(count, dtype=np.int8)
        # one array type for the compiled loop (C order, writable: a read-only view, such as a
        # broadcast, is copied), so it is compiled once, not once per kind of input
        c = [np.require(x, dtype=np.float64, requirements=["C", "W"]) for x in cols]
        cp, cv, cn, cw, cg, cgd, cgdd = c
        bc.law_rows(cp, cv, cn, cw, cg, cgd, cgdd, lp, UNIT_TOL, O, status)
        ok = status == bc.ROW_OK
        if invalid == "raise" and not ok.all():
            i = int(np.flatnonzero(~ok)[0])
            if status[i] == bc.ROW_BAD_INPUT:
                raise InvalidStateError(
                    f"state {i} is invalid (non-finite input, |n| ≠ 1 or g = 0)"
                )
            self.evaluate(*(x[i] for x in c))  # raises with this state's ξ (22)
            raise InvalidStateError(f"state {i} is outside the admissible set (22)")
        out = {
            name: O[r0] if r1 - r0 == 1 else O[r0:r1].T
            for name, (r0, r1) in zip(_FIELDS, _OUT_SLICES, strict=True)
        }
        return LawOutputBatch(**out, valid=ok)


_INPUTS = LawInput._fields
_F64 = np.dtype(np.float64)
_SHAPE3 = (3,)
_SCALARS = frozenset({"thrust", "V", "W", "xi"})


def _out_slices() -> tuple[tuple[int, int], ...]:
    """Rows ``[r0, r1)`` of each LawOutput field in the batch path's (28, N) output array."""
    rows, r = [], 0
    for name in _FIELDS:
        w = 1 if name in _SCALARS else 3
        rows.append((r, r + w))
        r += w
    return tuple(rows)


_OUT_SLICES = _out_slices()
_OUT_ROWS = _OUT_SLICES[-1][1]


def _safe_inputs(g: float) -> tuple[tuple[float, float, float], ...]:
    """A harmless state (hover at the origin) that stands in for masked rows."""
    z = (0.0, 0.0, 0.0)
    return (z, z, (0.0, 0.0, 1.0), z, (0.0, 0.0, g), z, z)


def _as3(name: str, x: ArrayLike) -> Vec:
    """A (3,) input as three floats, or a clear error."""
    if type(x) is np.ndarray and x.shape == (3,) and x.dtype == np.float64:
        return tuple(x.tolist())
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidStateError(f"{name} must be a 3-vector of numbers: {exc}") from exc
    if arr.shape != (3,):
        raise InvalidStateError(f"{name} must have shape (3,), got {arr.shape}")
    return tuple(arr.tolist())


def _validated(*args: ArrayLike) -> LawInput:
    """The seven inputs of :meth:`VectorThrustController.evaluate` as float 3-vectors, checked
    (:func:`_checked_values` as a :class:`LawInput`)."""
    return _new_input(_checked_values(*args))


def _checked_values(*args: ArrayLike) -> list[Any]:
    """The seven inputs as float 3-vectors (lists or tuples), checked: the list of them.

    The per-cycle case first: (3,) float arrays (as lists) or float 3-tuples/lists, read
    without numpy; anything else (or anything wrong) goes through :func:`_as3`, which converts
    or names the fault."""
    vals: list[Any]
    first: Any = args[0]
    if type(first) is tuple:  # the bridge's cycle passes float 3-tuples: taken as they are
        vals = list(args)
    else:
        try:  # all arrays (the common case): one tolist each, no type test
            vals = [x.tolist() for x in args]  # type: ignore[union-attr]
        except AttributeError:
            vals = [x.tolist() if type(x) is np.ndarray else x for x in args]
    try:
        # unpacking checks the lengths, and one sum the rest: it is a float only when every
        # component is a number (a nested list or an array component is not), and it catches
        # any NaN or inf (they propagate)
        (
            (p0, p1, p2),
            (v0, v1, v2),
            (n0, n1, n2),
            (w0, w1, w2),
            (g0, g1, g2),
            (d0, d1, d2),
            (e0, e1, e2),
        ) = vals
        total = (
            p0 + p1 + p2 + v0 + v1 + v2 + n0 + n1 + n2 + w0 + w1 + w2
            + g0 + g1 + g2 + d0 + d1 + d2 + e0 + e1 + e2
        )  # fmt: skip
        if type(total) is not float:
            raise TypeError  # ints, numpy scalars or worse: the careful path converts them
    except (TypeError, ValueError):
        vals = [_as3(name, x) for name, x in zip(_INPUTS, args, strict=True)]
        total = sum(sum(x) for x in vals)
    finite = math.isfinite(total)
    n, g = vals[2], vals[4]
    if not finite:  # the slow path only names the culprit
        bad = [n for n, x in zip(_INPUTS, vals, strict=True) if not all(map(math.isfinite, x))]
        raise InvalidStateError(f"non-finite input to the law: {', '.join(bad) or 'overflow'}")
    nn = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]) ** 0.5
    if not -UNIT_TOL <= nn - 1.0 <= UNIT_TOL:
        raise InvalidStateError(
            f"n must be a unit vector (|‖n‖ − 1| ≤ {UNIT_TOL:g}), got ‖n‖ = {nn!r}"
        )
    if g[0] * g[0] + g[1] * g[1] + g[2] * g[2] == 0.0:  # also an underflowing ‖g‖
        raise InvalidStateError("g(t) is zero: no reference gravity")
    return vals


_new_input = functools.partial(tuple.__new__, LawInput)


def _as_n3(name: str, x: ArrayLike) -> Array:
    """An (N, 3) input as a float array (not copied when it is one), or a clear error."""
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidStateError(f"{name} must be an (N, 3) array of numbers: {exc}") from exc
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise InvalidStateError(f"{name} must have shape (N, 3), got {arr.shape}")
    return arr


def paper_controller(
    *,
    lyapunov: Literal["A", "B"] = "A",
    g: float = G_STANDARD,
) -> VectorThrustController:
    """The controller of the paper's Section V.

    Saturated PD with ``k_p = k_v = σ_p = σ_v = 0.5`` on every axis (version A by default),
    ``V_θ(s) = 5 s``, ``k_θ = 2``, ``v_ω = 10``, ``k_ω = 2``, gravity box ``r = [2.5, 2.5, 0]``.
    """
    return VectorThrustController(
        law=SaturatedPD(lyapunov=lyapunov),
        v_theta=LinearVTheta(k=5.0),
        k_theta=2.0,
        v_omega=10.0,
        k_omega=2.0,
        g=g,
        g_box=(2.5, 0.0),
    )


__all__ = [
    "G_STANDARD",
    "BarrierVTheta",
    "LawInput",
    "LawOutput",
    "LawOutputBatch",
    "LinearVTheta",
    "VectorThrustController",
    "paper_controller",
]
