"""Benchmark of the control core: prints its figures (not a test; nothing here can fail).

Every figure is a ratio measured in this one process (the machine is shared: absolute times
move with its load, ratios much less), the median of interleaved rounds:

- ``evaluate`` against the **floor**: the same law (Section V's, saturated PD version A,
  ``V_θ(s) = k s``) written below as one straight-line pure-CPython function on floats, no
  numpy, no validation, no function calls but one per axis (goal ≤ 1.5×);
- ``evaluate_batch`` in states per second (goal ≥ 1e6/s), and numpy's own speed on this machine
  for scale (a fused multiply-add over the same arrays);
- one ``FlightLaw.step`` (estimate → command, hover, on the route) against ``evaluate`` (goal
  ≤ 2×), given the estimate as the bridge's telemetry holds it (tuples of floats); for scale,
  the whole decision of a cycle, ``Pilot.decide`` (the supervisor's checks, the law, the
  guards, the command), against ``evaluate`` too;
- the wall time of the 20 s Section V run, RK4 at 5 ms (goal < 1 s).

The floor is checked against ``evaluate`` before it is timed (every output to 1e-12): it is
the same formulas, not a cheaper law.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from _cli import parser  # benchmarks/_cli.py: run as a script, its folder is on the path

from vt_offboard.config import FlightSettings
from vt_offboard.control import LinearVTheta, SaturatedPD, paper_controller
from vt_offboard.control.vector_thrust import LawInput, VectorThrustController
from vt_offboard.flight import FlightLaw
from vt_offboard.mavlink.telemetry import Estimate
from vt_offboard.pilot import Pilot
from vt_offboard.simulate import simulate
from vt_offboard.supervisor import SafetyLimits, Supervisor
from vt_offboard.trajectory import paper_trajectory

F3 = tuple[float, float, float]


def _axis(p: float, v: float, kp: float, kv: float, sp: float, sv: float) -> tuple[float, ...]:
    """One axis of the saturated PD with its version-A Lyapunov pair (equations.md)."""
    beta = 0.5 / kp
    qp = sp * sp + p * p
    rp = qp**0.5
    qv = sv * sv + v * v
    rv = qv**0.5
    h1 = kp * sp * p / rp
    h1d = kp * sp * sp * sp / (qp * rp)
    h1dd = -3.0 * p * h1d / qp
    h2 = kv * sv * v / rv
    h2d = kv * sv * sv * sv / (qv * rv)
    h2dd = -3.0 * v * h2d / qv
    kv2 = kv * kv
    c = 1.0 + beta * kv2
    V = (
        c * kp * sp * (rp - sp)
        + beta * h1 * h2
        + 0.5 * v * v
        + 0.5 * beta * (kv2 * v * v - h2 * h2)
    )
    Vp = c * h1 + beta * h1d * h2
    Vv = beta * h1 * h2d + v + beta * (kv2 * v - h2 * h2d)
    gvp = beta * h1d * h2d
    gvv = beta * h1 * h2dd + 1.0 + beta * (kv2 - h2d * h2d - h2 * h2dd)
    return (-h1 - h2, V, Vp, Vv, -h1d, -h2d, -h1dd, -h2dd, gvp, gvv)


def floor_law(
    p: F3, v: F3, n: F3, w: F3, g: F3, gd: F3, gdd: F3, gains: tuple[float, ...]
) -> tuple[Any, ...]:
    """(13)–(32) for the saturated PD, version A, and ``V_θ = k s``: straight-line floats.

    ``gains = (k_p, k_v, σ_p, σ_v, k, k_θ, k_ω, v_ω)``, the same on every axis. Returns the
    fields of LawOutput in its order, vectors as tuples.
    """
    kp, kv, sp, sv, kvt, kth, kom, vom = gains
    ux, Vx, Vpx, Vvx, upx, uvx, uppx, uvvx, gpx, gvx = _axis(p[0], v[0], kp, kv, sp, sv)
    uy, Vy, Vpy, Vvy, upy, uvy, uppy, uvvy, gpy, gvy = _axis(p[1], v[1], kp, kv, sp, sv)
    uz, Vz, Vpz, Vvz, upz, uvz, uppz, uvvz, gpz, gvz = _axis(p[2], v[2], kp, kv, sp, sv)
    n0, n1, n2 = n
    w0, w1, w2 = w
    A0, A1, A2 = g[0] + ux, g[1] + uy, g[2] + uz
    N = (A0 * A0 + A1 * A1 + A2 * A2) ** 0.5
    iN = 1.0 / N
    c0, c1, c2 = A0 * iN, A1 * iN, A2 * iN
    T = n0 * A0 + n1 * A1 + n2 * A2
    a0, a1, a2 = T * n0 - g[0], T * n1 - g[1], T * n2 - g[2]
    D0 = gd[0] + upx * v[0] + uvx * a0
    D1 = gd[1] + upy * v[1] + uvy * a1
    D2 = gd[2] + upz * v[2] + uvz * a2
    o0, o1, o2 = iN * (c1 * D2 - c2 * D1), iN * (c2 * D0 - c0 * D2), iN * (c0 * D1 - c1 * D0)
    xi = 1.0 - (n0 * c0 + n1 * c1 + n2 * c2)
    Vth, Vth1 = kvt * xi, kvt
    k = N / Vth1
    s0, s1, s2 = n1 * Vvz - n2 * Vvy, n2 * Vvx - n0 * Vvz, n0 * Vvy - n1 * Vvx
    x0, x1, x2 = c1 * n2 - c2 * n1, c2 * n0 - c0 * n2, c0 * n1 - c1 * n0
    W0, W1, W2 = o0 - kth * x0 - k * s0, o1 - kth * x1 - k * s1, o2 - kth * x2 - k * s2
    m0, m1, m2 = w1 * n2 - w2 * n1, w2 * n0 - w0 * n2, w0 * n1 - w1 * n0
    Td = m0 * A0 + m1 * A1 + m2 * A2 + n0 * D0 + n1 * D1 + n2 * D2
    b0, b1, b2 = Td * n0 + T * m0 - gd[0], Td * n1 + T * m1 - gd[1], Td * n2 + T * m2 - gd[2]
    E0 = gdd[0] + upx * a0 + uvx * b0 + uppx * v[0] * v[0] + uvvx * a0 * a0
    E1 = gdd[1] + upy * a1 + uvy * b1 + uppy * v[1] * v[1] + uvvy * a1 * a1
    E2 = gdd[2] + upz * a2 + uvz * b2 + uppz * v[2] * v[2] + uvvz * a2 * a2
    Nd = c0 * D0 + c1 * D1 + c2 * D2
    e0, e1, e2 = iN * (D0 - Nd * c0), iN * (D1 - Nd * c1), iN * (D2 - Nd * c2)
    od0 = iN * (e1 * D2 - e2 * D1 + c1 * E2 - c2 * E1 - Nd * o0)
    od1 = iN * (e2 * D0 - e0 * D2 + c2 * E0 - c0 * E2 - Nd * o1)
    od2 = iN * (e0 * D1 - e1 * D0 + c0 * E1 - c1 * E0 - Nd * o2)
    xid = -(m0 * c0 + m1 * c1 + m2 * c2) - (n0 * e0 + n1 * e1 + n2 * e2)
    kd = Nd / Vth1  # V_θ'' = 0
    r0, r1, r2 = gpx * v[0] + gvx * a0, gpy * v[1] + gvy * a1, gpz * v[2] + gvz * a2
    sd0 = m1 * Vvz - m2 * Vvy + n1 * r2 - n2 * r1
    sd1 = m2 * Vvx - m0 * Vvz + n2 * r0 - n0 * r2
    sd2 = m0 * Vvy - m1 * Vvx + n0 * r1 - n1 * r0
    t0 = od0 - kth * (e1 * n2 - e2 * n1 + c1 * m2 - c2 * m1) - kd * s0 - k * sd0
    t1 = od1 - kth * (e2 * n0 - e0 * n2 + c2 * m0 - c0 * m2) - kd * s1 - k * sd1
    t2 = od2 - kth * (e0 * n1 - e1 * n0 + c0 * m1 - c1 * m0) - kd * s2 - k * sd2
    del xid  # ξ̇ enters only through V_θ'' (zero here)
    d0, d1, d2 = w0 - W0, w1 - W1, w2 - W2
    f0, f1, f2 = n1 * d2 - n2 * d1, n2 * d0 - n0 * d2, n0 * d1 - n1 * d0
    nt = n0 * t0 + n1 * t1 + n2 * t2
    nW = n0 * W0 + n1 * W1 + n2 * W2
    z = Vth1 / vom
    tau = (
        t0 - nt * n0 + nW * (n1 * W2 - n2 * W1) + kom * (n1 * f2 - n2 * f1) - z * x0,
        t1 - nt * n1 + nW * (n2 * W0 - n0 * W2) + kom * (n2 * f0 - n0 * f2) - z * x1,
        t2 - nt * n2 + nW * (n0 * W1 - n1 * W0) + kom * (n0 * f1 - n1 * f0) - z * x2,
    )
    ee = f0 * f0 + f1 * f1 + f2 * f2
    V = Vx + Vy + Vz + Vth + 0.5 * vom * ee
    Wdi = -(Vpx * v[0] + Vpy * v[1] + Vpz * v[2]) - (Vvx * ux + Vvy * uy + Vvz * uz)
    W = Wdi + kth * Vth1 * (x0 * x0 + x1 * x1 + x2 * x2) + kom * vom * ee
    ig = 1.0 / (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]) ** 0.5
    q0, q1, q2 = ig * g[0], ig * g[1], ig * g[2]
    ws = (
        ig * (q1 * gd[2] - q2 * gd[1]),
        ig * (q2 * gd[0] - q0 * gd[2]),
        ig * (q0 * gd[1] - q1 * gd[0]),
    )
    return (
        T,
        (W0, W1, W2),
        tau,
        V,
        W,
        xi,
        (c0, c1, c2),
        (q0, q1, q2),
        ws,
        (o0, o1, o2),
        (f0, f1, f2),
        (t0, t1, t2),
    )


def _gains(ctrl: VectorThrustController) -> tuple[float, ...]:
    law, vth = ctrl.law, ctrl.v_theta
    assert isinstance(law, SaturatedPD)
    assert isinstance(vth, LinearVTheta)
    assert law.lyapunov == "A"
    assert law.z == law.xy
    xy = law.xy
    return (
        xy.k_p,
        xy.k_v,
        xy.sigma_p,
        xy.sigma_v,
        vth.k,
        ctrl.k_theta,
        ctrl.k_omega,
        ctrl.v_omega,
    )


def _rounds(fns: dict[str, Callable[[], object]], reps: int, rounds: int) -> dict[str, float]:
    """Median µs per call of each function, rounds interleaved (the same load for each)."""
    per: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(rounds):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            for _ in range(reps):
                fn()
            per[name].append((time.perf_counter() - t0) / reps * 1e6)
    return {k: statistics.median(v) for k, v in per.items()}


def main() -> None:
    ctrl = paper_controller()
    rng = np.random.default_rng(0)
    args = [rng.normal(size=3) * 0.3 for _ in range(7)]
    args[2] = np.array([0.1, -0.05, 1.0]) / np.linalg.norm([0.1, -0.05, 1.0])
    args[4] = np.array([0.3, -0.2, 9.81])
    vals = LawInput.checked(*args)
    gains = _gains(ctrl)
    ref = floor_law(*vals, gains)
    out = ctrl.evaluate(*args)
    for name, a, b in zip(out._fields, out, ref, strict=True):  # positional: the floor's order
        assert np.allclose(a, b, rtol=0, atol=1e-12), (name, a, b)  # the floor is the same law

    law = FlightLaw(
        ctrl, paper_trajectory(), FlightSettings().flight_config("paper")
    )  # on the route from t = 10 s
    # the estimate as Telemetry holds it: tuples of floats (NED/FRD)
    q, rates = (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    pos, vel = (0.1, -0.2, -1.9), (0.05, 0.0, 0.1)
    law.start(0.0, (0.0, 0.0, 0.0), q)
    t_step = [10.0]

    def step() -> None:
        t_step[0] += 0.01
        law.step(t_step[0], pos, vel, q, rates)

    # the whole decision: a second law on the same route, its supervisor, a fresh estimate
    pilot_law = FlightLaw(ctrl, paper_trajectory(), FlightSettings().flight_config("paper"))
    pilot_law.start(0.0, (0.0, 0.0, 0.0), q)
    supervisor = Supervisor(SafetyLimits())
    supervisor.arm_fence((0.0, 0.0, 0.0))
    pilot = Pilot(pilot_law, supervisor)
    est = Estimate(q_wxyz=q, rates_frd=rates, position_ned=pos, velocity_ned=vel)
    t_decide = [10.0]
    in_air = 2  # MAV_LANDED_STATE_IN_AIR

    def decide() -> None:
        t = t_decide[0] = t_decide[0] + 0.01
        est.t_att_s = est.t_rates_s = est.t_pos_s = t
        pilot.decide(est, t, in_air)

    med = _rounds(
        {
            "floor": lambda: floor_law(*vals, gains),
            "evaluate": lambda: ctrl.evaluate(*args),
            "step": step,
            "decide": decide,
        },
        reps=1000,
        rounds=21,
    )
    fl, ev, st, de = med["floor"], med["evaluate"], med["step"], med["decide"]
    print(f"floor (straight-line CPython):  {fl:7.2f} µs")
    print(f"evaluate (single state):        {ev:7.2f} µs   {ev / fl:5.2f}× the floor (goal ≤ 1.5×)")
    print(f"FlightLaw.step (one cycle):     {st:7.2f} µs   {st / ev:5.2f}× evaluate (goal ≤ 2×)")
    print(f"  Pilot.decide (the decision):  {de:7.2f} µs   {de / ev:5.2f}× evaluate (for scale)")

    N = 1_000_000
    P = rng.normal(size=(N, 3))
    n = rng.normal(size=(N, 3)) * 0.1 + [0, 0, 1]
    n /= np.linalg.norm(n, axis=1)[:, None]
    G = rng.uniform(-2, 2, size=(N, 3)) * [1, 1, 0] + [0, 0, 9.81]
    from vt_offboard import _jit

    t0 = time.perf_counter()
    ctrl.evaluate_batch(P[:8], P[:8], n[:8], P[:8], G[:8], P[:8], P[:8])  # numba: compile/load
    load_s = time.perf_counter() - t0
    compiled = _jit.ENABLED
    fma: list[float] = []
    per_path: dict[str, list[float]] = {"compiled": [], "numpy": []}
    try:
        for _ in range(5):
            for path in ("compiled", "numpy") if compiled else ("numpy",):
                _jit.ENABLED = path == "compiled"  # read at each call: the numpy path on demand
                t0 = time.perf_counter()
                ctrl.evaluate_batch(P, P, n, P, G, P, P)
                per_path[path].append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            np.multiply(P, G, out=np.empty_like(P)) + n  # what one numpy op costs on (N, 3)
            fma.append(time.perf_counter() - t0)
    finally:
        _jit.ENABLED = compiled
    for path, walls in per_path.items():
        if not walls:
            print(f"evaluate_batch, {path}: not run (numba not installed, or VT_PURE=1)")
            continue
        b = statistics.median(walls)
        extra = f"; numba import and kernel load {load_s:.2f} s once" if path == "compiled" else ""
        print(
            f"evaluate_batch, {path:8s} (N = {N:,}): {N / b:10.3g} states/s   (goal ≥ 1e6/s{extra})"
        )
    print(
        f"  for scale, one numpy multiply-add over the same (N, 3) arrays: "
        f"{N / statistics.median(fma):.3g}/s"
    )

    traj = paper_trajectory()
    walls = []
    for _ in range(3):
        t0 = time.perf_counter()
        simulate(ctrl, traj, 20.0)
        walls.append(time.perf_counter() - t0)
    print(
        f"Section V run, 20 s (RK4 dt 5 ms): {statistics.median(walls):6.3f} s wall, median of 3 "
        f"(goal < 1 s; {statistics.median(walls) / (16000 * fl * 1e-6):.2f}× 16 000 floor calls)"
    )


if __name__ == "__main__":
    parser(__doc__).parse_args()
    main()
