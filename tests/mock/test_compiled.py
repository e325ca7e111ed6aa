"""The mock's compiled path (numba, :mod:`sitl_mock._jit`) against its pure path.

Each kernel compiled against the very same function run by CPython (``.py_func``) on random
inputs, to 1e-12; and a whole scripted flight (estimator, PX4's rate loop, the position cascade,
the physics, take-off and hover) in a subprocess with ``VT_PURE=1`` against the same flight
compiled here. The model's correctness is the business of the physics and estimator tests, which
run on whichever path is active.
"""

from __future__ import annotations

import json
import math
import os
import random
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from sitl_mock import _jit, dynamics, estimator, flight_control, rate_loop
from sitl_mock.endpoint import MockConfig, MockEndpoint
from sitl_mock.vehicle import VehicleParams
from sitl_mock.warm import warm_up

ROOT = Path(__file__).resolve().parents[2]

needs_numba = pytest.mark.skipif(not _jit.COMPILED, reason="the compiled path is not active")


def _close(a: Any, b: Any, tol: float = 1e-12) -> None:
    """Equal to ``tol`` (relative and absolute). numba compiles the same IEEE operations
    (no fastmath), so the two paths differ only where a libm call (exp, sin, atan2, …) rounds
    its last bit differently: 1.1e-16 seen over every kernel below; a changed operation
    differs by far more than 1e-12."""
    a, b = list(a), list(b)
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        if isinstance(x, bool):
            assert x == y
        else:
            assert math.isclose(x, y, rel_tol=tol, abs_tol=tol), (x, y)


def _unit_q(rng: random.Random) -> tuple[float, ...]:
    q = [rng.gauss(0.0, 1.0) for _ in range(4)]
    n = math.sqrt(sum(c * c for c in q))
    return tuple(c / n for c in q)


@needs_numba
def test_rk4_step_compiled_equals_python() -> None:
    rng = random.Random(1)
    quad = dynamics.Quadrotor(VehicleParams())
    py = _jit.python_of(dynamics.rk4_step)
    for k in range(300):
        z = -rng.uniform(0.0, 5.0) if k % 3 else rng.uniform(0.0, 0.01)  # ground contact too
        x = [rng.uniform(-5, 5), rng.uniform(-5, 5), z]
        x += [rng.uniform(-3, 3) for _ in range(3)] + list(_unit_q(rng))
        x += [rng.uniform(-4, 4) for _ in range(3)] + [rng.uniform(0, 1) for _ in range(4)]
        x += [0.0, 0.0, 0.0]
        u = [rng.uniform(-0.2, 1.2) for _ in range(4)] + [rng.uniform(-2, 2) for _ in range(3)]
        if k % 17 == 0:
            u[1] = math.nan  # a non-finite motor command is 0
        ground = k % 2 == 0
        n = dynamics.N_BUFFER
        out_c, out_p = _jit.buffer([0.0] * n), _jit.buffer([0.0] * n)
        xb = _jit.buffer(x)
        args = (*u, quad._consts, quad._rotors, 0.0025, ground)
        g_c = dynamics.rk4_step(xb, *args, out_c)
        g_p = py(xb, *args, out_p)
        assert g_c == g_p
        _close(out_c, out_p)


@needs_numba
def test_rate_step_and_allocator_compiled_equal_python() -> None:
    rng = random.Random(2)
    py_rate = _jit.python_of(rate_loop.rate_step)
    py_alloc = _jit.python_of(rate_loop.allocate_kernel)
    rc = rate_loop.RateController(VehicleParams())
    rc.update(0.0025, (0.0, 0.0, 0.0), 0.5, (0.0, 0.0, 0.0))  # builds the gain buffer
    st_c, st_p = _jit.buffer([0.0] * rate_loop.N_ST), _jit.buffer([0.0] * rate_loop.N_ST)
    st_c[rate_loop.ST_UNSTARTED] = st_p[rate_loop.ST_UNSTARTED] = 1.0
    for k in range(2000):
        sp = [rng.uniform(-5, 5) for _ in range(3)]
        w = [rng.uniform(-4, 4) for _ in range(3)]
        th = rng.uniform(-0.1, 1.1)
        out_c, out_p = _jit.buffer([0.0] * rate_loop.N_OUT), _jit.buffer([0.0] * rate_loop.N_OUT)
        m_c = rate_loop.rate_step(0.0025, *sp, th, *w, k % 5 != 0, st_c, rc._g, out_c)
        m_p = py_rate(0.0025, *sp, th, *w, k % 5 != 0, st_p, rc._g, out_p)
        _close(m_c, m_p)
        _close(out_c, out_p)
        _close(st_c, st_p)
        tq = [rng.uniform(-1, 1) for _ in range(3)]
        _close(rate_loop.allocate_kernel(th, *tq), py_alloc(th, *tq))


@needs_numba
def test_position_step_compiled_equals_python() -> None:
    rng = random.Random(3)
    pc = flight_control.PositionController(hover_thrust=0.49)
    py = _jit.python_of(flight_control.position_step)
    py_q = _jit.python_of(flight_control.q_from_thrust_dir)
    i_c, i_p = _jit.buffer([0.0] * 3), _jit.buffer([0.0] * 3)
    for k in range(2000):
        p = [rng.uniform(-20, 20) for _ in range(3)]
        v = [rng.uniform(-6, 6) for _ in range(3)]
        sp = [math.nan if rng.random() < 0.2 else rng.uniform(-20, 20) for _ in range(3)]
        ff = [rng.uniform(-2, 2) for _ in range(3)]
        args = (0.0025, *p, *v, *_unit_q(rng), k % 9 == 0, k % 4 != 0, *sp, *ff)
        yaw = rng.uniform(-4, 4)
        _close(
            flight_control.position_step(*args, yaw, pc._g, i_c),
            py(*args, yaw, pc._g, i_p),
        )
        _close(i_c, i_p)
        bz = _unit_q(rng)[1:]
        n = math.sqrt(sum(c * c for c in bz))
        bz = tuple(c / n for c in bz)
        _close(flight_control.q_from_thrust_dir(bz, yaw), py_q(bz, yaw))


@needs_numba
def test_estimate_kernel_compiled_equals_python() -> None:
    rng = random.Random(4)
    est = estimator.Estimator(estimator.EstimatorConfig(), 5)
    py = _jit.python_of(estimator.estimate_kernel)
    t = 0.0
    for _ in range(2000):
        t += rng.uniform(0.0, 0.05)
        est._to(t)
        truth = [rng.uniform(-10, 10) for _ in range(6)] + list(_unit_q(rng))
        truth += [rng.uniform(-3, 3) for _ in range(6)]
        args = (t, float(est._k), est._buf, est._normals, est._white_index(t), *truth)
        got, want = estimator.estimate_kernel(*args), py(*args)
        assert [len(part) for part in got] == [len(part) for part in want] == [3, 3, 4, 3, 3]
        _close([c for part in got for c in part], [c for part in want for c in part])


_SCRIPT = """
import json, sys, time
from sitl_mock import _jit
from sitl_mock.endpoint import MockConfig, MockEndpoint
ep = MockEndpoint(MockConfig(bind=("127.0.0.1", 0), target=None, initial_yaw_deg=30.0))
try:
    ep.clock.start(time.monotonic())
    for _ in range(int(1.2 * ep.grid.hz)):
        ep._step(ep.grid.dt)
    ep.ap.arm(True)
    ep.ap.takeoff(3.0)
    rows = []
    for k in range(int(4.0 * ep.grid.hz)):
        ep._step(ep.grid.dt)
        if k % 100 == 0:
            s = ep._estimated()
            t = ep.ap.state
            rows.append([*t.position_ned, *t.velocity_ned, *t.q_wxyz, *t.rates_frd,
                         *s.position_ned, *s.q_wxyz, ep.ap.mode.custom_mode])
finally:
    ep.link.close()
print(json.dumps({"compiled": _jit.COMPILED, "rows": rows}))
"""


def _flight(pure: bool) -> dict[str, Any]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop("VT_PURE", None)
    if pure:
        env["VT_PURE"] = "1"
    # a guard against a hang, not a speed check
    out = subprocess.run(
        [sys.executable, "-c", _SCRIPT],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])  # type: ignore[no-any-return]


@needs_numba
def test_a_scripted_flight_is_the_same_on_both_paths() -> None:
    pure, fast = _flight(pure=True), _flight(pure=False)
    assert pure["compiled"] is False and fast["compiled"] is True
    assert len(pure["rows"]) == len(fast["rows"]) == 16
    climbed = -pure["rows"][-1][2]
    # a sanity band, not the claim: Takeoff flown on the SIH-like estimate (its 0.3 m height
    # walk) ends at 3.07 m of truth here
    assert 2.5 < climbed < 3.5, "the take-off to 3 m happened (an independent sanity check)"
    for a, b in zip(pure["rows"], fast["rows"], strict=True):
        # closed loop over 5 s: rounding differences (≤ 1e-15 per step) stay far below 1e-9
        _close(a, b, tol=1e-9)


def test_the_pure_path_runs_without_numba() -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "VT_PURE": "1"}
    code = (
        "from sitl_mock import _jit, dynamics; "
        "assert not _jit.COMPILED; "
        "assert not hasattr(dynamics.rk4_step, 'py_func'); "
        "q = dynamics.Quadrotor(dynamics.VehicleParams()); q.step(0.0025, (1, 1, 1, 1)); "
        "print(q.state().rotor_speed[0])"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert out.returncode == 0, out.stderr
    # one RK4 step of u' = (1 − u) / 0.05 from 0: 1 − (1 − h + h²/2 − h³/6 + h⁴/24), h = dt/τ
    # (RK4 of a linear ODE is exactly that polynomial; the rest is rounding and the
    # 17 digits of print)
    h = 0.0025 / 0.05
    assert float(out.stdout) == pytest.approx(h - h**2 / 2 + h**3 / 6 - h**4 / 24, rel=1e-12)


def _signatures() -> dict[str, int]:
    out = {}
    for mod in (dynamics, estimator, flight_control, rate_loop):
        for name, obj in vars(mod).items():
            if hasattr(obj, "signatures"):
                out[f"{mod.__name__}.{name}"] = len(obj.signatures)
    return out


@needs_numba
def test_warm_up_compiles_everything_a_flight_calls() -> None:
    """After :func:`sitl_mock.warm.warm_up`, a flight (boot, arm, take-off, hover, with the
    estimator, and with the ideal config) compiles nothing more: no stall mid-flight."""
    warm_up()
    before = _signatures()
    assert before["sitl_mock.dynamics.rk4_step"] >= 1
    assert before["sitl_mock.rate_loop.rate_step"] >= 1
    assert before["sitl_mock.flight_control.position_step"] >= 1
    assert before["sitl_mock.estimator.estimate_kernel"] >= 1
    for cfg in (
        MockConfig(bind=("127.0.0.1", 0), target=None),
        MockConfig.ideal(bind=("127.0.0.1", 0), target=None),
    ):
        ep = MockEndpoint(cfg)
        try:
            for _ in range(int(1.2 * ep.grid.hz)):
                ep._step(ep.grid.dt)
            assert ep.ap.arm(True) == 0
            ep.ap.takeoff(3.0)
            for _ in range(int(2.0 * ep.grid.hz)):
                ep._step(ep.grid.dt)
            assert ep.ap.armed and -ep.ap.state.position_ned[2] > 0.5  # it flew
        finally:
            ep.link.close()
    assert _signatures() == before


def test_state_snapshot_is_the_buffer_in_order() -> None:
    """The truth snapshot's tuples are the state buffer's 20 values in its layout (p, v, q, Ω,
    rotors, specific force), on whichever path is active; as Python floats."""
    rng = random.Random(9)
    quad = dynamics.Quadrotor(VehicleParams())
    values = [rng.uniform(-5, 5) for _ in range(20)]
    quad._x = _jit.buffer(values)
    quad._snapshot = None
    s = quad.state()
    flat = [*s.position_ned, *s.velocity_ned, *s.q_wxyz, *s.rates_frd, *s.rotor_speed]
    flat += s.accel_frd
    assert flat == values and all(type(c) is float for c in flat)
    assert [len(f) for f in s[:6]] == [3, 3, 4, 3, 4, 3] and s.on_ground is quad.on_ground
