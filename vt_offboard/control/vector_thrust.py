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

import math
from dataclasses import dataclass, field
from typing import Literal, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vt_offboard.control.barrier import BarrierVTheta, LinearVTheta, VTheta
from vt_offboard.control.double_integrator import DoubleIntegratorLaw, SaturatedPD, W_di
from vt_offboard.control.geometry import Vec, add, axpy, cross, dot, norm, proj, scale, sub
from vt_offboard.errors import ConfigError, InvalidStateError

#: Standard gravity (m/s²), the paper's ``g``.
G_STANDARD = 9.81
#: Tolerance on ``|‖n‖ − 1|`` for a state to be accepted.
UNIT_TOL = 1e-6
#: Rows per block in the vectorised evaluation: keeps each temporary inside the CPU cache.
_BLOCK = 4096

Array = NDArray[np.float64]


class LawOutput(NamedTuple):
    """The law at one state, paper frame (z-up).

    ``thrust`` is ``T^cl`` (19) in m/s²; ``omega_cl`` is ``ω^cl`` (25) and ``tau`` is ``τ^cl`` (31);
    ``V``/``W`` are ``V_x``/``W_x`` (32); ``xi`` is ``ξ`` (22); ``n_cl`` (14), ``n_star`` (15),
    ``omega_star`` (18), ``omega_n_cl`` (17), ``e_omega`` (28), ``tau_omega_cl`` (30).
    Immutable (a NamedTuple: built on every control cycle, it must be cheap).
    """

    thrust: float
    omega_cl: Array
    tau: Array
    V: float
    W: float
    xi: float
    n_cl: Array
    n_star: Array
    omega_star: Array
    omega_n_cl: Array
    e_omega: Array
    tau_omega_cl: Array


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

    @property
    def alpha_star(self) -> float:
        """Cone angle ``α⋆`` of Proposition 2 (rad): ``e3ᵀ n_cl ≥ cos α⋆`` for g in the box."""
        r_xy, r_z = self.g_box
        u_xy, u_z = self.law.u_inf
        a = self.g - r_z - u_z
        b = r_xy + u_xy
        return math.acos(a / math.sqrt(a * a + 2.0 * b * b))

    # ------------------------------------------------------------------------------------------
    def _kernel(
        self, p: Vec, v: Vec, n: Vec, w: Vec, g: Vec, gd: Vec, gdd: Vec
    ) -> tuple[object, ...]:
        """The whole law on components (floats or arrays); returns the fields of LawOutput."""
        k_theta, k_omega, v_omega = self.k_theta, self.k_omega, self.v_omega
        jet = self.law.jet(p, v)
        u = jet.u
        Tc = (g[0] + u[0], g[1] + u[1], g[2] + u[2])  # (13)
        N = norm(Tc)
        iN = 1.0 / N
        ncl = scale(iN, Tc)  # (14)
        T = dot(n, Tc)  # (19)
        a = sub(scale(T, n), g)  # v̇ = T^cl n − g along (1)
        Tc_d = add(gd, jet.du(v, a))  # d/dt Tcl
        om_n = scale(iN, cross(ncl, Tc_d))  # (17)
        xi = 1.0 - dot(n, ncl)  # (22)
        Vth, Vth1, Vth2 = self.v_theta.eval(xi)
        c = N / Vth1
        Sn_gv = cross(n, jet.grad_v)
        ncl_x_n = cross(ncl, n)
        omega_cl = sub(sub(om_n, scale(k_theta, ncl_x_n)), scale(c, Sn_gv))  # (25)

        # (30): d/dt ω^cl along ṗ = v, v̇ = a, ṅ = S(ω) n with the actual ω.
        n_d = cross(w, n)
        T_d = dot(n_d, Tc) + dot(n, Tc_d)
        a_d = sub(axpy(T_d, n, scale(T, n_d)), gd)
        Tc_dd = add(gdd, add(jet.du(a, a_d), jet.d2u(v, a)))
        N_d = dot(ncl, Tc_d)
        ncl_d = scale(iN, axpy(-N_d, ncl, Tc_d))
        om_n_d = scale(iN, sub(add(cross(ncl_d, Tc_d), cross(ncl, Tc_dd)), scale(N_d, om_n)))
        xi_d = -dot(n_d, ncl) - dot(n, ncl_d)
        c_d = (N_d - c * Vth2 * xi_d) / Vth1
        Sn_gv_d = add(cross(n_d, jet.grad_v), cross(n, jet.dgrad_v(v, a)))
        ncl_x_n_d = add(cross(ncl_d, n), cross(ncl, n_d))
        tau_w = sub(
            sub(om_n_d, scale(k_theta, ncl_x_n_d)),
            axpy(c_d, Sn_gv, scale(c, Sn_gv_d)),
        )

        e_w = cross(n, sub(w, omega_cl))  # (28)
        n_x_ncl = scale(-1.0, ncl_x_n)
        tau = axpy(  # (31)
            1.0,
            proj(n, tau_w),
            axpy(
                dot(n, omega_cl),
                cross(n, omega_cl),
                axpy(k_omega, cross(n, e_w), scale(Vth1 / v_omega, n_x_ncl)),
            ),
        )
        e2 = dot(e_w, e_w)
        V = jet.V + Vth + 0.5 * v_omega * e2  # (23), (32)
        W = (
            W_di(jet, v) + k_theta * Vth1 * dot(n_x_ncl, n_x_ncl) + k_omega * v_omega * e2
        )  # (24), (32)

        ig = 1.0 / norm(g)
        n_star = scale(ig, g)  # (15)
        omega_star = scale(ig, cross(n_star, gd))  # (18)
        return (T, omega_cl, tau, V, W, xi, ncl, n_star, omega_star, om_n, e_w, tau_w)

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

        ``ω`` is used as given (the paper's state has ``nᵀω = 0``; the bridge passes ``Π(n) R Ω``).
        Raises :class:`InvalidStateError` on a non-finite input, ``|‖n‖ − 1| > 1e-6`` or ``ξ ≥ ε``.
        """
        vals = _validated(p, v, n, omega, g, g_dot, g_ddot)
        r = self._kernel(*vals)
        xi = float(r[5])  # type: ignore[arg-type]
        if not xi < self.v_theta.eps:  # also false for NaN
            self._check_result(xi, math.isfinite(xi))
        m = np.array((*r[6:], r[1], r[2]))  # one allocation; the fields are row views
        return LawOutput(
            float(r[0]),  # type: ignore[arg-type]
            m[6],
            m[7],
            float(r[3]),  # type: ignore[arg-type]
            float(r[4]),  # type: ignore[arg-type]
            xi,
            m[0],
            m[1],
            m[2],
            m[3],
            m[4],
            m[5],
        )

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
        """
        cols = [
            _as_n3(name, x)
            for name, x in zip(_INPUTS, (p, v, n, omega, g, g_dot, g_ddot), strict=True)
        ]
        N = {c.shape[0] for c in cols}
        if len(N) != 1:
            raise InvalidStateError(f"batch inputs have different lengths: {sorted(N)}")
        count = N.pop()
        ok = np.all(np.isfinite(np.concatenate(cols, axis=1)), axis=1)
        with np.errstate(invalid="ignore", over="ignore"):
            nn = np.sqrt(np.einsum("ij,ij->i", cols[2], cols[2]))
            ok &= np.abs(nn - 1.0) <= UNIT_TOL
            ok &= np.einsum("ij,ij->i", cols[4], cols[4]) > 0.0
        if invalid == "raise" and not ok.all():
            i = int(np.flatnonzero(~ok)[0])
            raise InvalidStateError(f"state {i} is invalid (non-finite input, |n| ≠ 1 or g = 0)")
        safe = _safe_inputs(self.g)
        for col, s in zip(cols, safe, strict=True):
            col[~ok] = s
        rows = [np.ascontiguousarray(c.T) for c in cols]  # (3, N): each component contiguous
        out = {name: np.empty(count if name in _SCALARS else (3, count)) for name in _FIELDS}
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            for lo in range(0, count, _BLOCK):
                hi = min(lo + _BLOCK, count)
                vecs = [(r[0, lo:hi], r[1, lo:hi], r[2, lo:hi]) for r in rows]
                res = self._kernel(*vecs)
                for name, val in zip(_FIELDS, res, strict=True):
                    dst = out[name]
                    if name in _SCALARS:
                        dst[lo:hi] = val
                    else:
                        dst[0, lo:hi], dst[1, lo:hi], dst[2, lo:hi] = val  # type: ignore[misc]
        for name in _FIELDS:
            if name not in _SCALARS:
                out[name] = out[name].T
        xi = out["xi"]
        inside = np.isfinite(xi) & (xi < self.v_theta.eps)
        if invalid == "raise" and not inside.all():
            i = int(np.flatnonzero(~inside)[0])
            self._check_result(float(xi[i]), bool(np.isfinite(xi[i])))
        ok &= inside
        for val in out.values():
            val[~ok] = np.nan
        return LawOutputBatch(**out, valid=ok)


_INPUTS = ("p", "v", "n", "omega", "g", "g_dot", "g_ddot")
_F64 = np.dtype(np.float64)
_SCALARS = frozenset({"thrust", "V", "W", "xi"})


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


def _validated(*args: ArrayLike) -> list[Vec]:
    """The seven inputs of :meth:`VectorThrustController.evaluate` as float 3-tuples, checked."""
    try:  # the common case: float64 arrays of shape (3,)
        # lists index like the tuples the kernel is typed for, and skip a copy
        vals = [x.tolist() for x in args if x.shape == (3,) and x.dtype == _F64]  # type: ignore[union-attr]
    except AttributeError:
        vals = []
    if len(vals) != 7:
        vals = [_as3(name, x) for name, x in zip(_INPUTS, args, strict=True)]
    # One sum catches any NaN or inf (they propagate); the slow path only names the culprit.
    if not math.isfinite(sum(map(sum, vals))):
        bad = [n for n, x in zip(_INPUTS, vals, strict=True) if not all(map(math.isfinite, x))]
        raise InvalidStateError(f"non-finite input to the law: {', '.join(bad) or 'overflow'}")
    nn = math.sqrt(dot(vals[2], vals[2]))
    if abs(nn - 1.0) > UNIT_TOL:
        raise InvalidStateError(
            f"n must be a unit vector (|‖n‖ − 1| ≤ {UNIT_TOL:g}), got ‖n‖ = {nn!r}"
        )
    if dot(vals[4], vals[4]) == 0.0:
        raise InvalidStateError("g(t) is zero: no reference gravity")
    return vals


def _as_n3(name: str, x: ArrayLike) -> Array:
    """An (N, 3) input as a float copy, or a clear error."""
    try:
        arr = np.array(x, dtype=float)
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
    "LawOutput",
    "LawOutputBatch",
    "LinearVTheta",
    "VectorThrustController",
    "paper_controller",
]
