"""The vector-thrust controller of the paper: (13)–(32).

Frame: the paper's inertial frame, **z-up** (``e3 = [0, 0, 1]``, gravity along −e3); ``n`` is the
unit thrust axis in that frame. Units: ``p`` m, ``v`` m/s, ``ω`` rad/s, ``g``/``T`` m/s²,
``ġ`` m/s³, ``g̈`` m/s⁴, ``τ`` rad/s². ``T^cl`` is an acceleration (thrust force / mass).

The law is pure: the state ``(p, v, n, ω)`` and the reference ``(g, ġ, g̈)`` at the instant come in
as arguments; there is no clock, no I/O and no global state. Every derivative is in closed form:
``τ_ω_cl`` (30) is the exact time derivative of ``ω^cl`` (25) along the flow of system (1) with
``T = T^cl``, the actual ``ω`` entering through ``ṅ = S(ω) n``.

Rooms: this module is the controller (its settings, checks and per-state kernel); the law's
inputs and outputs and their checks are :mod:`vt_offboard.control.law_types`, the batch paths
:mod:`vt_offboard.control.batch`, the general form for laws the kernel does not cover
:mod:`vt_offboard.control.law_general`. Their public names are importable from here too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Final, Literal

from numpy.typing import ArrayLike

from vt_offboard.control.barrier import BarrierVTheta, LinearVTheta, VTheta
from vt_offboard.control.batch import BLOCK as _BLOCK
from vt_offboard.control.batch import COMPILED_MIN_ROWS as _COMPILED_MIN_ROWS
from vt_offboard.control.batch import law_batch
from vt_offboard.control.double_integrator import DoubleIntegratorLaw, SaturatedPD
from vt_offboard.control.law_core import NAN_OUTPUT, LawParams, law_params, law_terms
from vt_offboard.control.law_general import law_general
from vt_offboard.control.law_types import (
    UNIT_TOL,
    LawInput,
    LawOutput,
    LawOutputBatch,
    check_admissible,
    checked_values,
    new_output,
)
from vt_offboard.errors import ConfigError

#: Standard gravity (m/s²), the paper's ``g``.
G_STANDARD = 9.81
#: The index of ``xi`` (22) in a :class:`LawOutput`.
_XI: Final = 5
if LawOutput._fields[_XI] != "xi":  # pragma: no cover (a field added before it)
    raise ImportError("LawOutput's fields changed: update vector_thrust._XI")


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
        (:attr:`_lp` set) this is :func:`~vt_offboard.control.law_core.law_terms` (also what
        the compiled paths run); any other law goes through :meth:`_kernel_general`. Both run
        the law's one arithmetic, :mod:`~vt_offboard.control.law_core`'s three stages. A
        single state outside the admissible set (the kernel's NaN) is evaluated by
        :meth:`_kernel_general` too, for its ``ξ`` (22), which the callers name in their error.
        """
        lp = self._lp
        if lp is None:
            return self._kernel_general(x)
        p, v, n, w, g, gd, gdd = x
        try:
            out = law_terms(p, v, n, w, g, gd, gdd, lp)
            if out is NAN_OUTPUT:  # a single state outside the admissible set (22)
                return self._kernel_general(x)
        except ZeroDivisionError:
            # exactly on the boundary, where the law divides by zero: ‖g + u‖ = 0 (no thrust
            # direction) or ξ = ε (V_θ's barrier); named for the caller
            self._boundary_error(x)
            raise
        return new_output(out)  # LawOutput(...) without its Python-level __new__

    def _boundary_error(self, x: LawInput) -> None:
        """Raise the :class:`InvalidStateError` for a state exactly on the admissible set's
        boundary: ``‖g + u‖ = 0`` (2), else ``ξ = ε`` (22)."""
        p, v, _, _, g, _, _ = x
        u = self.law.jet(p, v).u
        N = math.hypot(g[0] + u[0], g[1] + u[1], g[2] + u[2])
        self._check_result(self.v_theta.eps, N > 0.0)

    def _kernel_general(self, x: LawInput) -> LawOutput:
        """The law through the law's and ``V_θ``'s objects
        (:func:`~vt_offboard.control.law_general.law_general`): for a law or ``V_θ`` the
        kernel does not cover, and for the ``ξ`` of a state outside the admissible set."""
        return law_general(self.law, self.v_theta, self.k_theta, self.v_omega, self.k_omega, x)

    def _check_result(self, xi: float, N_ok: bool) -> None:
        check_admissible(xi, N_ok, self.v_theta.eps)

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
        r = self._kernel(checked_values(p, v, n, omega, g, g_dot, g_ddot))  # type: ignore[arg-type]
        xi = r[_XI]  # r.xi without the attribute lookup (this path is timed per cycle)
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
        other law, numpy runs the kernel block by block (both:
        :func:`vt_offboard.control.batch.law_batch`).
        """
        return law_batch(
            self._kernel,
            self._lp,
            self.g,
            self.v_theta.eps,
            self.evaluate,
            (p, v, n, omega, g, g_dot, g_ddot),
            invalid,
        )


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
    "UNIT_TOL",
    "_BLOCK",
    "_COMPILED_MIN_ROWS",
    "BarrierVTheta",
    "LawInput",
    "LawOutput",
    "LawOutputBatch",
    "LinearVTheta",
    "VTheta",
    "VectorThrustController",
    "paper_controller",
]
