"""In-process closed loop of system (1) under the law: the paper's Section V simulation.

Frame: the paper's z-up inertial frame. The integrated state is the tracking error
``x = (p, v, n, ω)`` with ``p = p_Q − p_d``, ``v = v_Q − ṗ_d`` (Section V) and
``g(t) = g e3 + p̈_d(t)``; the vehicle's own position is ``p_Q = p + p_d``.

Integration: fixed-step classical RK4 on R³ × R³ × R³ × R³; after each step ``n`` is
re-normalised and ``ω`` re-projected onto ``nᵀω = 0`` (both are invariants of (1)). The law is
evaluated at each stage with ``n/‖n‖`` through
:meth:`~vt_offboard.control.vector_thrust.VectorThrustController.evaluate_unchecked` (floats, no
numpy): the inputs are guaranteed here (``n`` renormalised, the reference checked finite once),
and ``ξ < ε`` is still checked at every stage. The reference is sampled once, vectorised, at
every stage time before the loop starts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vt_offboard import model
from vt_offboard.control.geometry import Vec
from vt_offboard.control.vector_thrust import LawInput, VectorThrustController
from vt_offboard.errors import ConfigError
from vt_offboard.trajectory import Trajectory, gravity

Array = NDArray[np.float64]
#: ``ṗ_d`` as :func:`vt_offboard.model.rhs` reads it: the state is already the tracking error.
_ZERO3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class InitialState:
    """Vehicle state at ``t = 0`` in the z-up inertial frame: ``p_Q`` (m), ``v_Q`` (m/s), thrust
    axis ``n`` (unit) and angular velocity ``ω`` (rad/s, projected onto ``nᵀω = 0``)."""

    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    n: tuple[float, float, float] = (0.0, 0.0, 1.0)
    omega: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        for name in ("position", "velocity", "n", "omega"):
            val = getattr(self, name)
            if len(val) != 3 or not all(math.isfinite(x) for x in val):
                raise ConfigError(f"initial {name} must be 3 finite numbers, got {val!r}")
        if abs(math.hypot(*self.n) - 1.0) > 1e-6:
            raise ConfigError(f"initial n must be a unit vector, got {self.n!r}")


@dataclass(frozen=True, slots=True)
class SimResult:
    """Columns of a simulated run, one row per output sample (paper frame, SI).

    ``p, v`` are the tracking errors; ``p_ref`` is ``p_d``; ``T`` is ``T^cl`` (m/s²), ``tau`` is
    ``τ^cl``; ``V, W, xi`` are ``V_x``, ``W_x`` (32) and ``ξ`` (22); ``n_star``/``omega_star`` are
    (15)/(18).
    """

    t: Array
    p: Array
    v: Array
    n: Array
    omega: Array
    T: Array
    tau: Array
    V: Array
    W: Array
    xi: Array
    p_ref: Array
    n_star: Array
    omega_star: Array
    omega_cl: Array
    g: Array
    g_dot: Array
    g_ddot: Array

    @property
    def position(self) -> Array:
        """The vehicle's position ``p_Q = p + p_d`` (m)."""
        return self.p + self.p_ref


def simulate(
    controller: VectorThrustController,
    trajectory: Trajectory,
    duration_s: float = 20.0,
    *,
    dt_s: float = 0.005,
    output_dt_s: float = 0.01,
    initial: InitialState | None = None,
) -> SimResult:
    """Integrate system (1) with ``T = T^cl`` (19) and ``τ = τ^cl`` (31) from ``initial``.

    ``output_dt_s`` must be a whole multiple of ``dt_s``. Raises the law's
    :class:`~vt_offboard.errors.InvalidStateError` if the state leaves the admissible set.
    """
    if not (duration_s > 0 and dt_s > 0 and output_dt_s > 0):
        raise ConfigError("duration, step and output step must be > 0 s")
    every = round(output_dt_s / dt_s)
    if every < 1 or abs(every * dt_s - output_dt_s) > 1e-9 * output_dt_s:
        raise ConfigError(
            f"output step {output_dt_s} s must be a whole multiple of the step {dt_s} s"
        )
    steps = round(duration_s / dt_s)
    init = initial or InitialState()
    g0 = controller.g

    # Every stage time of every step: t_k, t_k + h/2, t_k + h.
    t_stage = np.arange(2 * steps + 1) * (dt_s / 2.0)
    refs = gravity(trajectory, t_stage, g0)
    if not all(np.isfinite(x).all() for x in refs):
        raise ConfigError("the trajectory gives a non-finite g(t), ġ or g̈ (assumption (2))")
    G, Gd, Gdd = (x.tolist() for x in refs)
    ref0 = trajectory.sample(0.0)

    n0 = init.n
    w0 = _proj_list(n0, init.omega)
    x = [
        *(a - b for a, b in zip(init.position, ref0.position.tolist(), strict=True)),
        *(a - b for a, b in zip(init.velocity, ref0.velocity.tolist(), strict=True)),
        *n0,
        *w0,
    ]
    # the unchecked path: n is renormalised here, the inputs are floats from finite arithmetic
    # and the references' g; the admissible set (ξ < ε) is still checked at every stage
    law = controller.evaluate_unchecked

    def rhs(s: list[float], i: int) -> tuple[float, ...]:
        k = 1.0 / math.sqrt(s[6] * s[6] + s[7] * s[7] + s[8] * s[8])
        nu: Vec = (s[6] * k, s[7] * k, s[8] * k)
        g = G[i]
        r = law(
            LawInput(
                (s[0], s[1], s[2]), (s[3], s[4], s[5]), nu, (s[9], s[10], s[11]), g, Gd[i], Gdd[i]
            )
        )
        tau = r.tau
        # system (1) with T = T^cl (19), τ = τ^cl (31): the closed loop's one right-hand side
        return model.rhs(s, (r.thrust, tau[0], tau[1], tau[2]), g, _ZERO3, None, (), model.NOMINAL)  # type: ignore[no-any-return]

    rows_x = [x]
    h = dt_s
    for k in range(steps):
        i = 2 * k
        k1 = rhs(x, i)
        k2 = rhs([a + 0.5 * h * b for a, b in zip(x, k1, strict=True)], i + 1)
        k3 = rhs([a + 0.5 * h * b for a, b in zip(x, k2, strict=True)], i + 1)
        k4 = rhs([a + h * b for a, b in zip(x, k3, strict=True)], i + 2)
        x = [
            a + h / 6.0 * (b + 2.0 * c + 2.0 * d + e)
            for a, b, c, d, e in zip(x, k1, k2, k3, k4, strict=True)
        ]
        nrm = math.sqrt(x[6] * x[6] + x[7] * x[7] + x[8] * x[8])
        nn = (x[6] / nrm, x[7] / nrm, x[8] / nrm)
        x[6:9] = nn
        x[9:12] = _proj_list(nn, (x[9], x[10], x[11]))
        if (k + 1) % every == 0:
            rows_x.append(x)

    X = np.array(rows_x)
    t = np.arange(X.shape[0], dtype=np.float64) * (every * dt_s)
    gs, gds, gdds = gravity(trajectory, t, g0)
    out = controller.evaluate_batch(X[:, 0:3], X[:, 3:6], X[:, 6:9], X[:, 9:12], gs, gds, gdds)
    return SimResult(
        t=t,
        p=X[:, 0:3],
        v=X[:, 3:6],
        n=X[:, 6:9],
        omega=X[:, 9:12],
        T=out.thrust,
        tau=out.tau,
        V=out.V,
        W=out.W,
        xi=out.xi,
        p_ref=trajectory.sample(t).position,
        n_star=out.n_star,
        omega_star=out.omega_star,
        omega_cl=out.omega_cl,
        g=gs,
        g_dot=gds,
        g_ddot=gdds,
    )


def flight_log_columns(run: SimResult) -> dict[str, Array]:
    """The run as flight-log columns (:mod:`vt_offboard.flightlog`), so ``replay`` reads it."""
    cols: dict[str, Array] = {"t_s": run.t, "t_traj_s": run.t, "action": np.zeros_like(run.t)}
    vecs: dict[str, Array] = {name: getattr(run, name) for name in LawInput._fields}
    vecs |= {
        "omega_cl": run.omega_cl,
        "tau": run.tau,
        "p_ref": run.p_ref,
        "pos": run.position,
    }
    for name, v in vecs.items():
        for i, ax in enumerate("xyz"):
            cols[f"{name}_{ax}"] = v[:, i]
    cols.update(T=run.T, V=run.V, W=run.W, xi=run.xi)
    return cols


def _proj_list(
    n: tuple[float, float, float], w: tuple[float, float, float]
) -> tuple[float, float, float]:
    k = n[0] * w[0] + n[1] * w[1] + n[2] * w[2]
    return (w[0] - k * n[0], w[1] - k * n[1], w[2] - k * n[2])
