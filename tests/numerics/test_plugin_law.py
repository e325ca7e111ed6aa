"""Any bounded double-integrator law with a Lyapunov pair plugs in: a non-separable one here.

The law couples the axes through a radial saturation, ``u = −k_p σ(p) − k_v σ(v)`` with
``σ(x) = s x / sqrt(s² + ‖x‖²)`` (bounded by ``(k_p + k_v) s``), and its jet carries full 3×3
Jacobians, not the diagonal ones of :class:`SeparableJet`. Its pair is
``V = k_p s (sqrt(s² + ‖p‖²) − s) + ½‖v‖²``; the identities (30) and (32) hold for any pair,
which is what this checks through the controller.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tests.helpers import (
    assert_close,
    central_diff,
    random_g_in_box,
    random_tangent,
    random_unit_in_cone,
)
from tests.numerics import reference_law as ref
from vt_offboard.control import LinearVTheta, VectorThrustController
from vt_offboard.control.geometry import Vec


def _sat(x: np.ndarray, s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """σ(x), its Jacobian and its second derivative tensor (i, j, k) for one state."""
    q = s * s + x @ x
    r = np.sqrt(q)
    sig = s * x / r
    J = s / r * (np.eye(3) - np.outer(x, x) / q)
    # ∂J_ij/∂x_k
    H = np.zeros((3, 3, 3))
    for k in range(3):
        dq = 2 * x[k]
        e = np.eye(3)[k]
        H[:, :, k] = (-s * dq / (2 * q * r)) * (np.eye(3) - np.outer(x, x) / q) + s / r * (
            -(np.outer(e, x) + np.outer(x, e)) / q + np.outer(x, x) * dq / q**2
        )
    return sig, J, H


@dataclass(frozen=True)
class RadialJet:
    u: Vec
    V: float
    grad_p: Vec
    grad_v: Vec
    Jp: np.ndarray
    Jv: np.ndarray
    Hp: np.ndarray
    Hv: np.ndarray

    def du(self, dp: Vec, dv: Vec) -> Vec:
        return tuple(self.Jp @ np.asarray(dp) + self.Jv @ np.asarray(dv))  # type: ignore[return-value]

    def d2u(self, dp: Vec, dv: Vec) -> Vec:
        a, b = np.asarray(dp), np.asarray(dv)
        return tuple(
            np.einsum("ijk,j,k->i", self.Hp, a, a) + np.einsum("ijk,j,k->i", self.Hv, b, b)
        )  # type: ignore[return-value]

    def dgrad_v(self, dp: Vec, dv: Vec) -> Vec:  # noqa: ARG002 (∂V/∂v = v does not depend on p)
        return tuple(np.asarray(dv, dtype=float))


@dataclass(frozen=True)
class RadialPD:
    k_p: float = 0.3
    k_v: float = 0.4
    s: float = 0.6

    @property
    def u_inf(self) -> tuple[float, float]:
        b = (self.k_p + self.k_v) * self.s
        return b, b

    def jet(self, p: Vec, v: Vec) -> RadialJet:
        P, W = np.asarray(p, float), np.asarray(v, float)
        sp, Jp, Hp = _sat(P, self.s)
        sv, Jv, Hv = _sat(W, self.s)
        u = -self.k_p * sp - self.k_v * sv
        V = self.k_p * self.s * (np.sqrt(self.s**2 + P @ P) - self.s) + 0.5 * W @ W
        return RadialJet(
            tuple(u),
            float(V),
            tuple(self.k_p * sp),
            tuple(W),
            -self.k_p * Jp,
            -self.k_v * Jv,
            -self.k_p * Hp,
            -self.k_v * Hv,
        )


def test_a_non_separable_law_plugs_in_and_the_identities_hold() -> None:
    law = RadialPD()
    ctrl = VectorThrustController(law=law, v_theta=LinearVTheta(k=3.0))
    rng = np.random.default_rng(21)
    for _ in range(15):
        p, v = rng.normal(size=3), rng.normal(size=3)
        n = random_unit_in_cone(rng, 0.8)
        w = random_tangent(rng, n)
        g = random_g_in_box(rng, ctrl.g, *ctrl.g_box)
        gd, gdd = rng.normal(size=3), rng.normal(size=3)
        out = ctrl.evaluate(p, v, n, w, g, gd, gdd)

        state = (p, v, n, w, g, gd, gdd)
        num_w = ref.tau_omega_cl(ctrl, state)  # the reference ω^cl (25), differentiated
        assert_close(out.tau_omega_cl, num_w, 1e-6, 1e-7, "τ_ω_cl (30) with a non-separable law")
        r = ref.reference(ctrl, p, v, n, w, g, gd)
        assert_close(out.omega_cl, r.omega_cl, 1e-10, 1e-12, "ω^cl (25), full Jacobians in (17)")
        at = ref.flow(ctrl, state, tau=out.tau)
        num_V = ref.central(lambda h, at=at: ref.reference(ctrl, *at(h)).V)
        assert r.W >= 0
        assert_close(num_V, -r.W, 1e-6, 1e-8, "dV_x/dt = −W_x (32) with a non-separable law")


def test_the_radial_law_jacobians_are_right() -> None:
    law = RadialPD()
    rng = np.random.default_rng(3)
    for _ in range(10):
        p, v, dp, dv = (rng.normal(size=3) for _ in range(4))
        jet = law.jet(tuple(p), tuple(v))
        num = central_diff(lambda h: np.array(law.jet(tuple(p + h * dp), tuple(v + h * dv)).u))
        assert_close(jet.du(tuple(dp), tuple(dv)), num, 1e-7, 1e-9, "du")
        num2 = central_diff(
            lambda h: np.array(
                law.jet(tuple(p + h * dp), tuple(v + h * dv)).du(tuple(dp), tuple(dv))
            )
        )
        assert_close(jet.d2u(tuple(dp), tuple(dv)), num2, 1e-6, 1e-8, "d2u")
        for i in range(3):  # the pair: ∂V/∂p, ∂V/∂v against numerical gradients of V
            e = np.eye(3)[i]
            gp = central_diff(lambda h, e=e: np.array(law.jet(tuple(p + h * e), tuple(v)).V))
            gv = central_diff(lambda h, e=e: np.array(law.jet(tuple(p), tuple(v + h * e)).V))
            assert_close(jet.grad_p[i], gp, 1e-7, 1e-9, f"∂V/∂p_{i}")
            assert_close(jet.grad_v[i], gv, 1e-7, 1e-9, f"∂V/∂v_{i}")
        num_gv = central_diff(
            lambda h: np.array(law.jet(tuple(p + h * dp), tuple(v + h * dv)).grad_v)
        )
        assert_close(jet.dgrad_v(tuple(dp), tuple(dv)), num_gv, 1e-7, 1e-9, "D(∂V/∂v)")
