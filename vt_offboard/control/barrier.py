"""The ``V_θ`` families of (21): ``V_θ ∈ C²([0, ε))``, ``V_θ(0) = 0``, ``V_θ' > 0``.

``ξ = 1 − nᵀ n_cl ∈ [0, 2]`` (22) is dimensionless, and so are ``V_θ`` and its derivatives here
(``k`` carries the units of the Lyapunov function). Components are floats or (N,) arrays.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

from vt_offboard.control.geometry import Scalar
from vt_offboard.errors import ConfigError


class VTheta(Protocol):
    """A ``V_θ`` of (21) on ``[0, ε)``."""

    @property
    def eps(self) -> float:
        """``ε``: the law is defined for ``ξ < ε`` (``inf`` for no barrier)."""
        ...

    def eval(self, s: Scalar) -> tuple[Scalar, Scalar, Scalar]:
        """``(V_θ(s), V_θ'(s), V_θ''(s))``."""
        ...


def _positive(name: str, value: float) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
        raise ConfigError(f"{name} must be a finite number > 0, got {value!r}")


@dataclass(frozen=True, slots=True)
class LinearVTheta:
    """``V_θ(s) = k s`` with ``ε > 2`` (21): no barrier, every ``n`` is admissible."""

    k: float = 5.0
    eps: float = math.inf

    def __post_init__(self) -> None:
        _positive("V_θ slope k", self.k)
        if not self.eps > 2.0:
            raise ConfigError(f"linear V_θ needs ε > 2 (21), got ε = {self.eps!r}")

    def eval(self, s: Scalar) -> tuple[Scalar, Scalar, Scalar]:
        """``(k s, k, 0)`` (:func:`linear_terms`)."""
        return linear_terms(s, self.k)


@dataclass(frozen=True, slots=True)
class BarrierVTheta:
    """``V_θ(s) = k s (ε^α − s^α)^(−1/α)`` with ``ε ≤ 2``, ``α ≥ 1`` (21): ``V_θ → ∞`` as ``s → ε``.

    With ``D = ε^α − s^α``: ``V_θ' = k ε^α D^(−1/α − 1)`` and
    ``V_θ'' = k ε^α (1 + α) s^(α−1) D^(−1/α − 2)``.
    """

    k: float = 1.0
    eps: float = 1.0
    alpha: float = 1.0

    def __post_init__(self) -> None:
        _positive("V_θ gain k", self.k)
        _positive("barrier ε", self.eps)
        if self.eps > 2.0:
            raise ConfigError(
                f"the barrier V_θ is for ε ≤ 2 (21), got ε = {self.eps!r}; use LinearVTheta"
            )
        if not (math.isfinite(self.alpha) and self.alpha >= 1.0):
            raise ConfigError(f"barrier exponent α must be ≥ 1 (21), got {self.alpha!r}")

    def eval(self, s: Scalar) -> tuple[Scalar, Scalar, Scalar]:
        """``(V_θ, V_θ', V_θ'')`` at ``s ∈ [0, ε)`` (:func:`barrier_terms`)."""
        return barrier_terms(s, self.k, self.eps, self.alpha)


def linear_terms(s: Scalar, k: float) -> tuple[Scalar, Scalar, Scalar]:
    """``(V_θ, V_θ', V_θ'') = (k s, k, 0)`` of the linear ``V_θ`` (21) at ``s``: the one
    formula of it, plain Python on a float or an (N,) array (``V_θ'`` and ``V_θ''`` are floats
    either way: they broadcast), and inlined into the compiled kernel
    (:mod:`vt_offboard.control.kernel_scalar`)."""
    return k * s, k, 0.0


def barrier_terms(s: Scalar, k: float, eps: float, alpha: float) -> tuple[Scalar, Scalar, Scalar]:
    """``(V_θ, V_θ', V_θ'')`` of the barrier ``k s (ε^α − s^α)^(−1/α)`` (21) at ``s ∈ [0, ε)``.

    With ``D = ε^α − s^α``: ``V_θ' = k ε^α D^(−1/α − 1)`` and
    ``V_θ'' = k ε^α (1 + α) s^(α−1) D^(−1/α − 2)``. The one formula of the barrier: plain
    Python on a float or an (N,) array, and inlined into the compiled kernel
    (:mod:`vt_offboard.control.kernel_scalar`).
    """
    if alpha == 1.0:  # D = ε − s: one division, no powers
        Dm = 1.0 / (eps - s)
        return k * s * Dm, k * eps * Dm * Dm, k * eps * 2.0 * Dm * Dm * Dm
    ea = eps**alpha
    sa1 = s ** (alpha - 1.0)
    D = ea - s * sa1
    Dm = D ** (-1.0 / alpha)
    return k * s * Dm, k * ea * Dm / D, k * ea * (1.0 + alpha) * sa1 * Dm / (D * D)
