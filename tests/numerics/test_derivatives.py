"""Every closed-form derivative against numerical differentiation, one generic test per kind.

Run over every double-integrator law (both Lyapunov versions, several gain sets), both V_θ
families and every trajectory, at random states including near-singular ones (near saturation
corners, near the barrier).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tests.helpers import assert_close, central_diff, central_diff2
from vt_offboard.control import (
    AxisGains,
    BarrierVTheta,
    LinearVTheta,
    SaturatedPD,
    W_di,
    jacobians,
)
from vt_offboard.trajectory import (
    Setpoint,
    WaypointRoute,
    circle,
    lissajous,
    paper_trajectory,
)

LAWS = {
    "A-paper": SaturatedPD(),
    "B-paper": SaturatedPD(lyapunov="B"),
    "A-mixed": SaturatedPD(xy=AxisGains(1.2, 1.5, 0.8, 0.4), z=AxisGains(2.0, 1.0, 0.3, 0.9)),
    "B-mixed": SaturatedPD(
        xy=AxisGains(1.2, 1.5, 0.8, 0.4),
        z=AxisGains(2.0, 1.0, 0.3, 0.9),
        lyapunov="B",
        beta_B=(0.3, 0.2),
    ),
}
VTHETAS = {
    "linear": LinearVTheta(k=5.0),
    "barrier-eps1-a1": BarrierVTheta(k=1.0, eps=1.0, alpha=1.0),
    "barrier-eps2-a2.5": BarrierVTheta(k=0.7, eps=2.0, alpha=2.5),
    "barrier-eps0.3-a1": BarrierVTheta(k=2.0, eps=0.3, alpha=1.0),
}
TRAJECTORIES = {
    "paper": paper_trajectory(),
    "circle": circle(radius_m=1.5, period_s=7.0),
    "lissajous": lissajous(),
    "hover": Setpoint((0.3, -0.2, 1.5)),
    "waypoints": WaypointRoute([[0, 0, 1], [1, 0, 1.5], [1, 2, 1], [0, 0, 1]], speed_m_s=0.8),
}


def _fresh(name: str) -> SaturatedPD:
    """A new instance of ``LAWS[name]``: a law caches its axis constants at its first jet, so
    each test computes them itself (a planted change in them reaches every test that checks
    them; mutation testing picks the tests to run by the functions each one calls)."""
    return dataclasses.replace(LAWS[name])


def _states(seed: int, count: int = 12) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    out = [
        (rng.normal(scale=s, size=3), rng.normal(scale=s, size=3))
        for s in (0.05, 0.5, 3.0)
        for _ in range(count // 3)
    ]
    out.append((np.zeros(3), np.zeros(3)))
    out.append((np.array([40.0, -25.0, 10.0]), np.array([-30.0, 12.0, 50.0])))  # deep saturation
    return out


def _vec(x: object) -> np.ndarray:
    return np.array(x, dtype=float)


@pytest.mark.parametrize("name", LAWS)
def test_eq8_law_first_derivatives_match_numerical(name: str) -> None:
    law = _fresh(name)
    rng = np.random.default_rng(1)
    for p, v in _states(2):
        jet = law.jet(tuple(p), tuple(v))
        dp, dv = rng.normal(size=3), rng.normal(size=3)
        num = central_diff(lambda h: _vec(law.jet(tuple(p + h * dp), tuple(v + h * dv)).u))
        assert_close(jet.du(tuple(dp), tuple(dv)), num, 1e-7, 1e-9, f"{name}: J u · d at {p}, {v}")
        Jp, Jv = jacobians(jet)
        assert_close(Jp @ dp + Jv @ dv, num, 1e-7, 1e-9, f"{name}: Jacobian matrices")


@pytest.mark.parametrize("name", LAWS)
def test_eq8_law_second_derivative_matches_numerical(name: str) -> None:
    law = _fresh(name)
    rng = np.random.default_rng(3)
    for p, v in _states(4):
        dp, dv = rng.normal(size=3), rng.normal(size=3)
        jet = law.jet(tuple(p), tuple(v))
        num = central_diff2(lambda h: _vec(law.jet(tuple(p + h * dp), tuple(v + h * dv)).u))
        assert_close(jet.d2u(tuple(dp), tuple(dv)), num, 1e-5, 1e-7, f"{name}: D²u at {p}, {v}")


@pytest.mark.parametrize("name", LAWS)
def test_eq12_lyapunov_gradient_and_hessian_match_numerical(name: str) -> None:
    law = _fresh(name)
    rng = np.random.default_rng(5)
    for p, v in _states(6):
        jet = law.jet(tuple(p), tuple(v))
        for i in range(3):
            e = np.eye(3)[i]
            gp = central_diff(lambda h, e=e: np.array(law.jet(tuple(p + h * e), tuple(v)).V))
            gv = central_diff(lambda h, e=e: np.array(law.jet(tuple(p), tuple(v + h * e)).V))
            scale = 1.0 + abs(jet.V)
            assert_close(jet.grad_p[i], gp, 1e-7, 1e-9 * scale, f"{name}: ∂V/∂p_{i}")
            assert_close(jet.grad_v[i], gv, 1e-7, 1e-9 * scale, f"{name}: ∂V/∂v_{i}")
        dp, dv = rng.normal(size=3), rng.normal(size=3)
        num = central_diff(lambda h: _vec(law.jet(tuple(p + h * dp), tuple(v + h * dv)).grad_v))
        assert_close(jet.dgrad_v(tuple(dp), tuple(dv)), num, 1e-7, 1e-8, f"{name}: D(∂V/∂v)")


@pytest.mark.parametrize("name", LAWS)
def test_eq12_lyapunov_pair_is_positive_definite_and_u_bounded(name: str) -> None:
    law = _fresh(name)
    u_xy, u_z = law.u_inf
    for p, v in _states(7, count=60):
        jet = law.jet(tuple(p), tuple(v))
        u = np.array(jet.u)
        assert abs(u[0]) < u_xy and abs(u[1]) < u_xy and abs(u[2]) < u_z
        if np.any(p != 0) or np.any(v != 0):
            assert jet.V > 0, f"{name}: V_di not positive at {p}, {v}"
            assert W_di(jet, tuple(v)) > 0, f"{name}: W_di not positive at {p}, {v}"
        # (12): W_di is −dV_di/dt along the double integrator ṗ = v, v̇ = u (numerically)
        u_ = np.array(jet.u)
        dV = central_diff(
            lambda h, p=p, v=v, u_=u_: np.array(law.jet(tuple(p + h * v), tuple(v + h * u_)).V)
        )
        scale = 1.0 + abs(jet.V)
        assert_close(W_di(jet, tuple(v)), -dV, 1e-7, 1e-9 * scale, f"{name}: W_di = −V̇_di (12)")
    zero = law.jet((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert zero.V == 0.0
    assert W_di(zero, (0.0, 0.0, 0.0)) == 0.0


@pytest.mark.parametrize("name", VTHETAS)
def test_eq21_vtheta_derivatives_match_numerical(name: str) -> None:
    vt = VTHETAS[name]
    top = min(vt.eps, 2.0)
    for s in np.concatenate([np.linspace(0.0, 0.999 * top, 9), [0.9999 * top]]):
        h = 1e-6 * max(top - s, 1e-3) if np.isfinite(vt.eps) else 1e-5
        _, V1, V2 = vt.eval(float(s))
        if s > 2 * h:
            num1 = central_diff(lambda d, s=s: np.array(vt.eval(float(s + d))[0]), h)
            num2 = central_diff(lambda d, s=s: np.array(vt.eval(float(s + d))[1]), h)
            assert_close(V1, num1, 1e-6, 1e-9, f"{name}: V_θ' at {s}")
            assert_close(V2, num2, 1e-5, 1e-8, f"{name}: V_θ'' at {s}")
        assert V1 > 0
    assert vt.eval(0.0)[0] == 0.0


def test_eq21_vtheta_hand_values() -> None:
    """(21) by hand: linear k s; barrier k s (ε^α − s^α)^(−1/α)."""
    assert LinearVTheta(k=5.0).eval(0.3)[0] == pytest.approx(1.5)  # 5 · 0.3
    # k = 1, ε = 1, α = 1, s = 0.5: 0.5 / (1 − 0.5) = 1; V' = k ε^α D^(−2) = 1/0.25 = 4
    V, V1, V2 = BarrierVTheta(k=1.0, eps=1.0, alpha=1.0).eval(0.5)
    assert (pytest.approx(1.0), pytest.approx(4.0)) == (V, V1)
    # V'' = k ε^α (1 + α) s^(α−1) D^(−1/α − 2) = 2 · 0.5^(−3) = 16
    assert pytest.approx(16.0) == V2
    # k = 0.7, ε = 2, α = 2, s = 1: 0.7 · 1 · (4 − 1)^(−1/2) = 0.7/√3 = 0.4041452
    assert BarrierVTheta(k=0.7, eps=2.0, alpha=2.0).eval(1.0)[0] == pytest.approx(
        0.4041452, abs=1e-7
    )


def test_eq8_saturated_pd_hand_values() -> None:
    """u and V_di (version A) of the paper's gains at p = (1, 0, −2), v = (0, 0.5, 0), by hand.

    σ(x; 0.5) = 0.5 x / √(0.25 + x²): σ(1) = 0.5/√1.25 = 0.4472136, σ(−2) = −1/√4.25
    = −0.4850713, σ(0.5) = 0.25/√0.5 = 0.3535534. u_i = −0.5 σ(p_i) − 0.5 σ(v_i):
    u = (−0.2236068, −0.1767767, 0.2425356).
    Version A, β = 1: per axis V = 1.25 H1 + h1 h2 + v²/2 + (k_v² v² − h2²)/2 with
    H1 = 0.25 (√(0.25 + p²) − 0.5), h1 = 0.5 σ(p), h2 = 0.5 σ(v):
    x: 1.25 · 0.25 (1.1180340 − 0.5) = 0.1931356 (v = 0)
    y: p = 0, so H1 = h1 = 0: 0.125 + (0.0625 − 0.03125)/2 = 0.125 + 0.015625 = 0.140625
    z: 1.25 · 0.25 (2.0615528 − 0.5) = 0.4879852
    """
    jet = SaturatedPD().jet((1.0, 0.0, -2.0), (0.0, 0.5, 0.0))
    assert_close(jet.u, [-0.2236068, -0.1767767, 0.2425356], 0, 1e-7, "u")
    assert pytest.approx(0.1931356 + 0.140625 + 0.4879852, abs=1e-7) == jet.V


def test_eq21_barrier_blows_up_at_eps() -> None:
    vt = BarrierVTheta(k=1.0, eps=1.5, alpha=2.0)
    assert vt.eval(1.5 - 1e-9)[0] > 1e3


@pytest.mark.parametrize("name", TRAJECTORIES)
def test_trajectory_derivatives_to_4th_match_numerical(name: str) -> None:
    traj = TRAJECTORIES[name]
    times = np.array([0.0, 0.37, 1.0, 2.5, 4.1, 7.3, 9.9])
    ref = traj.sample(times)
    for k, field in enumerate(("velocity", "acceleration", "jerk", "snap")):
        prev = ("position", "velocity", "acceleration", "jerk")[k]
        for i, t in enumerate(times):
            if name == "waypoints" and np.any(np.abs(traj.times_s - t) < 1e-3):  # type: ignore[attr-defined]
                continue
            num = central_diff(lambda h, t=t, prev=prev: getattr(traj.sample(t + h), prev), 1e-4)
            assert_close(getattr(ref, field)[i], num, 1e-6, 1e-6, f"{name}: {field} at t={t}")


def test_waypoint_route_is_c4_at_knots_and_ends() -> None:
    route = TRAJECTORIES["waypoints"]
    assert isinstance(route, WaypointRoute)
    knots = route.times_s
    pts = route.sample(knots).position
    assert_close(pts, np.array(route.waypoints, dtype=float), 0, 1e-9, "passes every waypoint")
    d = 1e-7
    left, right = route.sample(knots - d), route.sample(knots + d)
    for f in ("position", "velocity", "acceleration", "jerk", "snap"):
        assert_close(getattr(left, f), getattr(right, f), 0, 1e-4, f"{f} continuous at knots/ends")
    end = route.sample(np.array([knots[0], knots[-1]]))
    for f in ("velocity", "acceleration", "jerk", "snap"):
        assert_close(getattr(end, f), np.zeros((2, 3)), 0, 1e-9, f"{f} zero at the ends")


def test_paper_trajectory_reference_values() -> None:
    """equations.md, 'Reference values'."""
    pi = np.pi
    r = paper_trajectory().sample(0.0)
    assert_close(r.position, [0, 0, 1], 0, 1e-15, "p_d(0)")
    assert_close(r.velocity, [2, 0, 0], 0, 1e-15, "ṗ_d(0)")
    assert_close(r.acceleration, [-2, pi / 4, 0], 0, 1e-14, "p̈_d(0)")
    assert_close(r.jerk, [2 - 3 * pi**2 / 8, -3 * pi / 8, 0], 0, 1e-14, "p_d⁽³⁾(0)")
    assert_close(r.snap, [-2 + 3 * pi**2 / 4, pi * (16 - pi**2) / 32, 0], 0, 1e-13, "p_d⁽⁴⁾(0)")
