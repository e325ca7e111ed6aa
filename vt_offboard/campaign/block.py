"""The numpy path of :func:`~vt_offboard.campaign.sim.simulate_batch`: one block of runs at once.

Frame: the paper's z-up inertial frame, SI. The state of the runs still flying is a (12, M)
array (each component a contiguous (M,) row); the law is
:meth:`~vt_offboard.control.vector_thrust.VectorThrustController.evaluate_batch` with
``invalid="mask"`` (a run leaving the admissible set ``ξ < ε`` (22) gets NaN and stops), the
vehicle :class:`~vt_offboard.campaign.vehicle.Vehicle`; fixed-step RK4 with the law at each
stage (continuous) or held over the step (sampled), and each run's stop. Stopped runs are
removed from the arrays (:class:`_Live`), so the work per step is proportional to the runs
still flying. The specification is :mod:`vt_offboard.campaign.sim`'s docstring.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vt_offboard.campaign.flown import FlownLaws
from vt_offboard.campaign.runs import (
    CONVERGED,
    DIVERGED,
    INADMISSIBLE,
    SETTLED,
    TIMEOUT,
    Outcome,
    Runs,
    SimSettings,
    initial_state,
)
from vt_offboard.campaign.vehicle import Vehicle, normalise
from vt_offboard.control.vector_thrust import VectorThrustController
from vt_offboard.errors import ConfigError
from vt_offboard.flight import FlightConfig
from vt_offboard.model import S_N, S_P, S_V, S_W, X_N, X_P, X_V, X_W
from vt_offboard.trajectory import Trajectory, gravity

Array = NDArray[np.float64]


# Rows of _Live.acc: per-run statistics kept beside the live state (compacted with it) and
# written to the Outcome once, when the run stops: no gather/scatter through the run index
# at every step. (time to 5 cm, min e3ᵀn, max ‖ω‖², V at the start, max T^cl, max ξ, V at the
# previous step, min V so far, min V and position at the settle window's start)
_A_NEAR, _A_MINNZ, _A_MAXWW, _A_V0, _A_MAXT, _A_MAXXI, _A_VPREV, _A_VMIN, _A_VREF = range(9)
_A_PREF = 9  # rows 9..11
_ACC_INIT = (math.nan, 2.0, 0.0, math.nan, -math.inf, 0.0, math.inf, math.inf, math.inf, 0, 0, 0)


@dataclass(slots=True)
class _Live:
    """The arrays of the runs still flying (compacted together when runs stop)."""

    idx: NDArray[np.intp]
    x: Array  # (12, M)
    par: dict[str, Array]  # (M,) or (3, M)
    seed: NDArray[np.uint64]
    acc: Array  # (len(_ACC_INIT), M)
    rose: NDArray[np.bool_]
    history: list[Array]

    def keep(self, mask: NDArray[np.bool_]) -> None:
        self.idx = self.idx[mask]
        self.seed = self.seed[mask]
        self.x = self.x[:, mask]
        self.par = {k: v[..., mask] for k, v in self.par.items()}
        self.acc = self.acc[:, mask]
        self.rose = self.rose[mask]
        self.history = [h[:, mask] for h in self.history]


def simulate_block(
    controller: VectorThrustController,
    runs: Runs,
    settings: SimSettings,
    trajectory: Trajectory | None,
    flight: FlightConfig | None = None,
) -> Outcome:
    """:func:`~vt_offboard.campaign.sim.simulate_batch` on one block of runs, all at once;
    with ``flight``, each run flown by its own :class:`~vt_offboard.flight.FlightLaw`
    (:mod:`~vt_offboard.campaign.flown`) instead of the law's batch path."""
    N, h, steps = runs.count, settings.dt_s, settings.steps
    g0 = controller.g
    eps = controller.v_theta.eps
    veh = Vehicle(runs, g0)
    if veh.noisy and settings.control != "sampled":
        raise ConfigError("estimate noise needs sampled control")
    flown: FlownLaws | None = None
    if flight is not None:
        if settings.control != "sampled" or not veh.rate_mode or trajectory is not None:
            raise ConfigError(
                "FlightLaw flies a sampled vehicle with a rate loop (control = sampled, "
                "rate_lag_s > 0), about a hover at the origin"
            )
        flown = FlownLaws(controller, flight, N)
    # the reference's g, ġ, g̈ and velocity at every RK4 stage; None: hover at the origin
    stages: tuple[Array, Array, Array, Array] | None = None
    if trajectory is None:
        g_const = np.array([[0.0], [0.0], [g0]])
        gz = np.zeros((3, 1))
    else:
        t_stage = np.arange(2 * steps + 1) * (h / 2.0)
        G_all, Gd_all, Gdd_all = gravity(trajectory, t_stage, g0)
        vref_all = trajectory.sample(t_stage).velocity
        if not all(np.isfinite(a).all() for a in (G_all, Gd_all, Gdd_all, vref_all)):
            raise ConfigError("the trajectory gives a non-finite g(t), ġ or g̈ (assumption (2))")
        g_const = gz = np.zeros((3, 1))
        stages = (G_all, Gd_all, Gdd_all, vref_all)

    def refs(i: int) -> tuple[Array, Array, Array, Array | None]:
        if stages is None:
            return g_const, gz, gz, None
        G, Gd, Gdd, vref = stages
        return G[i][:, None], Gd[i][:, None], Gdd[i][:, None], vref[i][:, None]

    x = initial_state(runs, trajectory)

    out = Outcome(
        status=np.zeros(N, np.int8),
        t_end_s=np.full(N, steps * h),
        t_near_s=np.full(N, np.nan),
        max_tilt_rad=np.zeros(N),
        max_thrust_m_s2=np.full(N, -np.inf),
        max_rate_rad_s=np.zeros(N),
        max_xi=np.zeros(N),
        V0=np.full(N, np.nan),
        V_rose=np.zeros(N, bool),
        p=np.full((N, 3), np.nan),
        v=np.full((N, 3), np.nan),
        n=np.full((N, 3), np.nan),
        omega=np.full((N, 3), np.nan),
    )
    par = dict(veh.par)
    if veh.noisy:
        par |= veh.noise
    veh.start_gusts(par, h)
    acc0 = np.empty((len(_ACC_INIT), N))
    acc0[:] = np.array(_ACC_INIT)[:, None]  # tilt tracked through e3ᵀn (arccos at the end)
    seeds = runs.seed.astype(np.uint64)
    live = _Live(np.arange(N), x, par, seeds, acc0, np.zeros(N, bool), [])
    s = settings
    settle_k = round(s.settle_window_s / h) if (s.settle_window_s and s.stop) else 0
    sampled = s.control == "sampled"
    law = controller.evaluate_batch

    def evaluate(xs: Array, i: int) -> tuple[Array, Array, Array, Array, Array, NDArray[np.bool_]]:
        G, Gd, Gdd, _ = refs(i)
        M = xs.shape[1]
        nn = xs[S_N] * (
            1.0 / np.sqrt(xs[X_N] * xs[X_N] + xs[X_N + 1] * xs[X_N + 1] + xs[X_N + 2] * xs[X_N + 2])
        )
        r = law(
            xs[S_P].T,
            xs[S_V].T,
            nn.T,
            xs[S_W].T,
            np.broadcast_to(G, (3, M)).T,
            np.broadcast_to(Gd, (3, M)).T,
            np.broadcast_to(Gdd, (3, M)).T,
            invalid="mask",
        )
        return r.thrust, r.tau.T, r.omega_cl.T, r.V, r.xi, r.valid

    def finish(mask: NDArray[np.bool_], code: int, t_s: float) -> None:
        i = live.idx[mask]
        out.status[i] = code
        out.t_end_s[i] = t_s
        xs = live.x[:, mask]
        out.p[i], out.v[i], out.n[i], out.omega[i] = xs[S_P].T, xs[S_V].T, xs[S_N].T, xs[S_W].T
        a = live.acc[:, mask]
        out.t_near_s[i], out.max_tilt_rad[i], out.max_rate_rad_s[i] = (
            a[_A_NEAR],
            a[_A_MINNZ],
            a[_A_MAXWW],
        )
        out.V0[i], out.max_thrust_m_s2[i], out.max_xi[i] = a[_A_V0], a[_A_MAXT], a[_A_MAXXI]
        out.V_rose[i] = live.rose[mask]

    for k in range(steps + 1):
        t = k * h
        xs = live.x
        idx = live.idx
        acc = live.acc
        pp = xs[X_P] * xs[X_P] + xs[X_P + 1] * xs[X_P + 1] + xs[X_P + 2] * xs[X_P + 2]
        ww = xs[X_W] * xs[X_W] + xs[X_W + 1] * xs[X_W + 1] + xs[X_W + 2] * xs[X_W + 2]
        near = pp <= s.near_m * s.near_m
        np.copyto(acc[_A_NEAR], t, where=near & np.isnan(acc[_A_NEAR]))
        np.minimum(acc[_A_MINNZ], xs[X_N + 2], out=acc[_A_MINNZ])
        np.maximum(acc[_A_MAXWW], ww, out=acc[_A_MAXWW])
        if s.stop or k == steps:
            vv = xs[X_V] * xs[X_V] + xs[X_V + 1] * xs[X_V + 1] + xs[X_V + 2] * xs[X_V + 2]
            G, _, _, vr = refs(2 * k if k < steps else 2 * steps)
            G = veh.hover_g(G, vr, live.par)  # the converged attitude's thrust, model.hover_g
            gn = 1.0 / np.sqrt(G[0] * G[0] + G[1] * G[1] + G[2] * G[2])
            xi_star = 1.0 - gn * (
                xs[X_N] * G[0] + xs[X_N + 1] * G[1] + xs[X_N + 2] * G[2]
            )  # 1 − nᵀn⋆
            bad = ~(np.isfinite(xs).all(axis=0))
            bad |= pp > s.div_position_m**2
            bad |= vv > s.div_velocity_m_s**2
            bad |= ww > s.div_rate_rad_s**2
            conv = ~bad & near & (vv <= s.conv_velocity_m_s**2) & (ww <= s.conv_rate_rad_s**2)
            conv &= xi_star <= s.conv_xi
            if k == steps:
                if s.stop:
                    finish(conv, CONVERGED, t)
                    finish(bad, DIVERGED, t)
                    finish(~(conv | bad), TIMEOUT, t)
                else:
                    finish(np.ones(idx.shape[0], bool), TIMEOUT, t)
                    finish(conv, CONVERGED, t)
                break
            stop = conv | bad
            if stop.any():
                finish(conv, CONVERGED, t)
                finish(bad, DIVERGED, t)
                live.keep(~stop)
                xs, idx = live.x, live.idx
                if idx.shape[0] == 0:
                    break
        # the law at the step's start: on the true state, or on the (delayed, noisy) estimate
        if sampled:
            hist = live.history
            hist.append(xs.copy())
            # the delayed state and, for FlightLaw's IMU, the one a step before it
            if len(hist) > s.delay_steps + (2 if flown is not None else 1):
                hist.pop(0)
            at = max(0, len(hist) - 1 - s.delay_steps)
            xh = hist[at]
            if veh.noisy:
                xh = veh.estimate(xh, live.seed, live.par, k)
            if flown is not None:
                prev = hist[at - 1] if at > 0 else None
                T1, tau1, wcl1, V1, xi1, ok1 = flown.evaluate(xh, prev, hist[at], live.idx, t, h)
            else:
                T1, tau1, wcl1, V1, xi1, ok1 = evaluate(xh, 2 * k)
        else:
            T1, tau1, wcl1, V1, xi1, ok1 = evaluate(xs, 2 * k)
        acc = live.acc
        if k == 0:
            acc[_A_V0] = V1
            acc[_A_VREF] = V1
            acc[_A_PREF : _A_PREF + 3] = xs[S_P]
        # fmax/fmin: a row the law rejected (NaN) keeps its extrema so far
        np.fmax(acc[_A_MAXT], T1, out=acc[_A_MAXT])
        np.fmax(acc[_A_MAXXI], xi1, out=acc[_A_MAXXI])
        tol = 1e-9 * np.maximum(1.0, acc[_A_V0])
        live.rose |= acc[_A_VPREV] + tol < V1
        acc[_A_VPREV] = V1
        if settle_k:
            np.fmin(acc[_A_VMIN], V1, out=acc[_A_VMIN])
        if not ok1.all():
            if not s.stop:
                raise ConfigError(f"run {int(idx[~ok1][0])} left the admissible set ξ < ε = {eps}")
            acc[_A_MAXXI, ~ok1] = np.maximum(acc[_A_MAXXI, ~ok1], xi1[~ok1])
            finish(~ok1, INADMISSIBLE, t)
            live.keep(ok1)
            xs, idx = live.x, live.idx
            T1, tau1, wcl1, xi1 = T1[ok1], tau1[:, ok1], wcl1[:, ok1], xi1[ok1]
            if idx.shape[0] == 0:
                break
        if settle_k and k and k % settle_k == 0:
            acc = live.acc
            settled = acc[_A_VMIN] > (1.0 - s.settle_drop) * acc[_A_VREF]
            settled &= xi1 <= s.settle_xi
            dp = xs[S_P] - acc[_A_PREF : _A_PREF + 3]
            settled &= (dp * dp).sum(axis=0) <= s.settle_position_m**2
            vv = xs[X_V] * xs[X_V] + xs[X_V + 1] * xs[X_V + 1] + xs[X_V + 2] * xs[X_V + 2]
            ww = xs[X_W] * xs[X_W] + xs[X_W + 1] * xs[X_W + 1] + xs[X_W + 2] * xs[X_W + 2]
            settled &= (vv <= s.conv_velocity_m_s**2) & (ww <= s.conv_rate_rad_s**2)
            acc[_A_VREF] = acc[_A_VMIN]
            acc[_A_PREF : _A_PREF + 3] = xs[S_P]
            if settled.any():
                finish(settled, SETTLED, t)
                keep = ~settled
                live.keep(keep)
                xs, idx = live.x, live.idx
                T1, tau1, wcl1 = T1[keep], tau1[:, keep], wcl1[:, keep]
                if idx.shape[0] == 0:
                    break
        par = live.par
        G1, _, _, r1 = refs(2 * k)
        Gm, _, _, rm = refs(2 * k + 1)
        G2, _, _, r2 = refs(2 * k + 2)
        if sampled:
            k1 = veh.rhs(xs, par, T1, tau1, wcl1, G1, r1, t)
            k2 = veh.rhs(xs + (0.5 * h) * k1, par, T1, tau1, wcl1, Gm, rm, t + 0.5 * h)
            k3 = veh.rhs(xs + (0.5 * h) * k2, par, T1, tau1, wcl1, Gm, rm, t + 0.5 * h)
            k4 = veh.rhs(xs + h * k3, par, T1, tau1, wcl1, G2, r2, t + h)
            stage_ok = None
        else:
            k1 = veh.rhs(xs, par, T1, tau1, wcl1, G1, r1, t)
            s2 = xs + (0.5 * h) * k1
            T, tau, wcl, _, _, ok2 = evaluate(s2, 2 * k + 1)
            k2 = veh.rhs(s2, par, T, tau, wcl, Gm, rm, t + 0.5 * h)
            s3 = xs + (0.5 * h) * k2
            T, tau, wcl, _, _, ok3 = evaluate(s3, 2 * k + 1)
            k3 = veh.rhs(s3, par, T, tau, wcl, Gm, rm, t + 0.5 * h)
            s4 = xs + h * k3
            T, tau, wcl, _, _, ok4 = evaluate(s4, 2 * k + 2)
            k4 = veh.rhs(s4, par, T, tau, wcl, G2, r2, t + h)
            stage_ok = ok2 & ok3 & ok4
        xn = xs + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        normalise(xn)
        live.x = xn
        if stage_ok is not None and not stage_ok.all():
            # a stage left the admissible set: the scalar simulate raises here; the run stops
            if not s.stop:
                i = int(idx[~stage_ok][0])
                raise ConfigError(f"run {i} left the admissible set ξ < ε = {eps}")
            live.x[:, ~stage_ok] = xs[:, ~stage_ok]
            live.acc[_A_MAXXI, ~stage_ok] = np.maximum(live.acc[_A_MAXXI, ~stage_ok], eps)
            finish(~stage_ok, INADMISSIBLE, t)
            live.keep(stage_ok)
            if live.idx.shape[0] == 0:
                break

    out.max_tilt_rad = np.arccos(np.clip(out.max_tilt_rad, -1.0, 1.0))  # from min e3ᵀn
    out.max_rate_rad_s = np.sqrt(out.max_rate_rad_s)
    return out


__all__ = ["simulate_block"]
