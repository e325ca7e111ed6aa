"""The campaign's closed loop against the scalar ``simulate`` (model (1)) and, for the vehicle
options ``simulate`` lacks, against an independent per-run RK4 written here from the model's
description, with the law's scalar path (``evaluate``) instead of the batch path. Both paths
of ``simulate_batch`` are checked: ``compiled`` (the per-run loop of ``campaign/loop.py`` with
the scalar law kernel, numba-compiled when numba is there) and ``numpy`` (the (12, N) arrays
through ``evaluate_batch``); then the two against each other outcome by outcome, and the
compiled loop against its own source run as plain Python in a ``VT_PURE=1`` process."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from scipy.special import ndtri

from vt_offboard import _jit
from vt_offboard.campaign import loop
from vt_offboard.campaign.sim import (
    CONVERGED,
    DIVERGED,
    INADMISSIBLE,
    SETTLED,
    Outcome,
    Runs,
    SimSettings,
    gust_parameters,
    normals,
    simulate_batch,
)
from vt_offboard.config import build_controller, build_trajectory
from vt_offboard.control.presets import PRESETS
from vt_offboard.control.vector_thrust import VectorThrustController, paper_controller
from vt_offboard.simulate import InitialState, simulate

#: ``simulate_batch(compiled=...)`` of each path.
PATHS = {"compiled": True, "numpy": False}


def _controller(name: str) -> VectorThrustController:
    if name == "paper-B":
        return paper_controller(lyapunov="B")
    if name == "barrier":
        kw = dict(PRESETS["flight"]) | {"v_theta": "barrier", "v_theta_k": 10.0, "eps": 1.9}
    else:
        kw = dict(PRESETS[name])
    kw["g_box"] = tuple(kw["g_box"])
    return build_controller(**kw)


def _random_runs(rng: np.random.Generator, n: int, max_tilt_deg: float) -> Runs:
    tilt = np.radians(rng.uniform(0, max_tilt_deg, n))
    az = rng.uniform(0, 2 * math.pi, n)
    n0 = np.stack([np.sin(tilt) * np.cos(az), np.sin(tilt) * np.sin(az), np.cos(tilt)], axis=1)
    return Runs(
        p0=rng.uniform(-2, 2, (n, 3)),
        v0=rng.uniform(-1, 1, (n, 3)),
        n0=n0,
        omega0=rng.uniform(-1, 1, (n, 3)),
        seed=np.arange(n, dtype=np.uint64),
    )


@pytest.mark.parametrize("path", sorted(PATHS))
@pytest.mark.parametrize(
    ("law", "trajectory", "max_tilt_deg"),
    [
        ("paper", "hover", 179.0),
        ("paper-B", "paper", 90.0),
        ("flight", "circle", 170.0),
        ("barrier", "hover", 100.0),
    ],
)
def test_batch_equals_scalar_simulate_run_by_run(
    law: str, trajectory: str, max_tilt_deg: float, path: str
) -> None:
    """Final state, max tilt and max T^cl (19) of every run agree with ``simulate`` to 1e-9."""
    ctrl = _controller(law)
    traj = None if trajectory == "hover" else build_trajectory(trajectory)
    ref = build_trajectory("hover", altitude_m=0.0) if traj is None else traj
    rng = np.random.default_rng(len(law) + 7 * len(trajectory))
    runs = _random_runs(rng, 6, max_tilt_deg)
    st = SimSettings(dt_s=0.01, horizon_s=2.0, stop=False)
    out = simulate_batch(ctrl, runs, st, traj, block_runs=4, compiled=PATHS[path])
    for i in range(runs.count):
        init = InitialState(
            tuple(runs.p0[i]), tuple(runs.v0[i]), tuple(runs.n0[i]), tuple(runs.omega0[i])
        )
        r = simulate(ctrl, ref, 2.0, dt_s=0.01, output_dt_s=0.01, initial=init)
        for mine, theirs in ((out.p, r.p), (out.v, r.v), (out.n, r.n), (out.omega, r.omega)):
            np.testing.assert_allclose(mine[i], theirs[-1], rtol=0, atol=1e-9)
        tilt = np.arccos(np.clip(r.n[:, 2], -1, 1)).max()
        assert abs(out.max_tilt_rad[i] - tilt) <= 1e-9
        assert abs(out.max_thrust_m_s2[i] - r.T[:-1].max()) <= 1e-9
        assert abs(out.max_xi[i] - r.xi[:-1].max()) <= 1e-9
        assert abs(out.V0[i] - r.V[0]) <= 1e-9 * max(1.0, r.V[0])


@pytest.mark.parametrize("path", sorted(PATHS))
def test_stops_match_the_scalar_trajectory(path: str) -> None:
    """Time to 5 cm and the convergence time, from the rows of ``simulate`` (hand-applied
    thresholds), equal the batch's per-run stop; a start beyond the divergence bound and one
    outside the barrier's ξ < ε stop at t = 0 with their status."""
    ctrl = _controller("flight")
    rng = np.random.default_rng(3)
    runs = _random_runs(rng, 3, 60.0)
    st = SimSettings(dt_s=0.01, horizon_s=7.0)
    compiled = PATHS[path]
    out = simulate_batch(ctrl, runs, st, compiled=compiled)
    ref = build_trajectory("hover", altitude_m=0.0)
    for i in range(runs.count):
        init = InitialState(
            tuple(runs.p0[i]), tuple(runs.v0[i]), tuple(runs.n0[i]), tuple(runs.omega0[i])
        )
        r = simulate(ctrl, ref, 7.0, dt_s=0.01, output_dt_s=0.01, initial=init)
        pn = np.linalg.norm(r.p, axis=1)
        near = np.flatnonzero(pn <= 0.05)
        assert out.t_near_s[i] == pytest.approx(r.t[near[0]], abs=1e-9)
        conv = (
            (pn <= 0.05)
            & (np.linalg.norm(r.v, axis=1) <= 0.05)
            & (np.linalg.norm(r.omega, axis=1) <= 0.05)
            & (1.0 - r.n[:, 2] <= 1e-3)
        )
        first = np.flatnonzero(conv)
        assert first.size, "the flight gains converge from these starts within 7 s"
        assert out.status[i] == CONVERGED
        assert out.t_end_s[i] == pytest.approx(r.t[first[0]], abs=1e-9)

    far = Runs(
        p0=np.array([[200.0, 0, 0]]),
        v0=np.zeros((1, 3)),
        n0=np.array([[0.0, 0, 1]]),
        omega0=np.zeros((1, 3)),
        seed=np.zeros(1, np.uint64),
    )
    o = simulate_batch(ctrl, far, st, compiled=compiled)
    assert o.status[0] == DIVERGED
    assert o.t_end_s[0] == 0.0
    down = Runs(
        p0=np.zeros((1, 3)),
        v0=np.zeros((1, 3)),
        n0=np.array([[0.0, 0, -1]]),
        omega0=np.zeros((1, 3)),
        seed=np.zeros(1, np.uint64),
    )
    o = simulate_batch(_controller("barrier"), down, st, compiled=compiled)  # ξ = 2 ≥ ε = 1.9
    assert o.status[0] == INADMISSIBLE
    assert o.t_end_s[0] == 0.0


# ---------------------------------------------------------------------------------------------
# an independent per-run model: plain floats, the law's scalar path


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def _reference_run(
    ctrl: VectorThrustController, runs: Runs, i: int, opts: dict[str, float], st: SimSettings
) -> np.ndarray:
    """One run of the documented vehicle model by plain RK4; the final (12,) state."""
    g = np.array([0.0, 0.0, ctrl.g])
    z3 = np.zeros(3)
    h = st.dt_s
    wind_mean = runs.wind_mean_m_s[i] if runs.wind_mean_m_s is not None else z3
    freq, phase = gust_parameters(runs.seed[i : i + 1])
    K = freq.shape[1]

    def wind(t: float) -> np.ndarray:
        amp = opts.get("gust_std_m_s", 0.0) * math.sqrt(2.0 / K)
        return wind_mean + np.array(
            [
                sum(amp * math.sin(freq[a, k, 0] * t + phase[a, k, 0]) for k in range(K))
                for a in range(3)
            ]
        )

    def law(x: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        n = x[6:9] / np.linalg.norm(x[6:9])
        r = ctrl.evaluate(x[0:3], x[3:6], n, x[9:12], g, z3, z3)
        return r.thrust, np.asarray(r.tau), np.asarray(r.omega_cl)

    def f(x: np.ndarray, cmd: tuple[float, np.ndarray, np.ndarray], t: float) -> np.ndarray:
        T, tau, wcl = cmd
        n = x[6:9] / np.linalg.norm(x[6:9])
        tmax = opts.get("thrust_max_m_s2", math.inf)
        if math.isfinite(tmax):
            u = min(max(T / tmax, 0.0), 1.0)
            k = opts.get("thrust_curve_quadratic", 0.0)
            T = tmax * ((1 - k) * u + k * u * u)
        T = T / opts.get("mass_scale", 1.0)
        acc = T * n - g - opts.get("drag_per_mass", 0.0) * (x[3:6] - wind(t))
        lag = opts.get("rate_lag_s", 0.0)
        if lag > 0:
            lim = opts.get("max_rate_rad_s", math.inf)
            sp = wcl * min(1.0, lim / np.linalg.norm(wcl))
            a = (sp - x[9:12]) / (lag * opts.get("inertia_scale", 1.0))
        else:
            a = tau / opts.get("inertia_scale", 1.0)
        return np.concatenate([x[3:6], acc, _cross(x[9:12], x[6:9]), a - (a @ n) * n])

    n0 = runs.n0[i]
    x = np.concatenate([runs.p0[i], runs.v0[i], n0, runs.omega0[i] - (runs.omega0[i] @ n0) * n0])
    past = [x.copy()]
    sampled = st.control == "sampled"
    for k in range(st.steps):
        t = k * h
        if sampled:
            xe = past[max(0, len(past) - 1 - st.delay_steps)].copy()
            e = normals(runs.seed[i : i + 1], k, 12)[:, 0]
            xe[0:3] += opts.get("noise_position_m", 0.0) * e[0:3]
            xe[3:6] += opts.get("noise_velocity_m_s", 0.0) * e[3:6]
            xe[6:9] += opts.get("noise_attitude_rad", 0.0) * e[6:9]
            xe[9:12] += opts.get("noise_rate_rad_s", 0.0) * e[9:12]
            ne = xe[6:9] / np.linalg.norm(xe[6:9])
            xe[6:9] = ne
            xe[9:12] -= (xe[9:12] @ ne) * ne
            cmd = law(xe)
            c1 = c2 = c3 = c4 = cmd
        k1 = f(x, c1 if sampled else law(x), t)
        s2 = x + 0.5 * h * k1
        k2 = f(s2, c2 if sampled else law(s2), t + 0.5 * h)
        s3 = x + 0.5 * h * k2
        k3 = f(s3, c3 if sampled else law(s3), t + 0.5 * h)
        s4 = x + h * k3
        k4 = f(s4, c4 if sampled else law(s4), t + h)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        x[6:9] /= np.linalg.norm(x[6:9])
        x[9:12] -= (x[9:12] @ x[6:9]) * x[6:9]
        past.append(x.copy())
    return x


OPTION_CASES = {
    "mass-thrust-curve": (
        "continuous",
        0,
        {"mass_scale": 1.2, "thrust_max_m_s2": 19.6, "thrust_curve_quadratic": 0.3},
    ),
    "drag-wind-gust-inertia": (
        "continuous",
        0,
        {"drag_per_mass": 0.4, "gust_std_m_s": 0.8, "inertia_scale": 1.4},
    ),
    "rate-lag-limit": (
        "continuous",
        0,
        {"rate_lag_s": 0.05, "max_rate_rad_s": 1.5, "inertia_scale": 1.2},
    ),
    "sampled-noise-delay": (
        "sampled",
        2,
        {
            "noise_position_m": 0.02,
            "noise_velocity_m_s": 0.03,
            "noise_attitude_rad": 0.01,
            "noise_rate_rad_s": 0.02,
            "drag_per_mass": 0.2,
        },
    ),
}


@pytest.mark.parametrize("path", sorted(PATHS))
@pytest.mark.parametrize("case", sorted(OPTION_CASES))
def test_vehicle_options_against_an_independent_per_run_model(case: str, path: str) -> None:
    """Each option of the module docstring, coded again per run with the scalar law: 1e-9."""
    control, delay, opts = OPTION_CASES[case]
    ctrl = _controller("flight")
    rng = np.random.default_rng(11)
    base = _random_runs(rng, 3, 120.0)
    n = base.count
    per_run = {k: np.full(n, v) for k, v in opts.items()}
    wind = rng.uniform(-1, 1, (n, 3)) if "gust_std_m_s" in opts else None
    runs = Runs(
        base.p0,
        base.v0,
        base.n0,
        base.omega0,
        np.arange(n, dtype=np.uint64) + np.uint64(99),
        wind_mean_m_s=wind,
        **per_run,
    )
    st = SimSettings(dt_s=0.01, horizon_s=1.0, stop=False, control=control, delay_steps=delay)
    out = simulate_batch(ctrl, runs, st, compiled=PATHS[path])
    for i in range(n):
        x = _reference_run(ctrl, runs, i, opts, st)
        got = np.concatenate([out.p[i], out.v[i], out.n[i], out.omega[i]])
        np.testing.assert_allclose(got, x, rtol=0, atol=1e-9)
    # the option acts: the same starts on the nominal model end elsewhere
    nominal = simulate_batch(ctrl, base, SimSettings(dt_s=0.01, horizon_s=1.0, stop=False))
    assert np.abs(nominal.p - out.p).max() > 1e-4


@pytest.mark.parametrize("path", sorted(PATHS))
def test_noise_of_a_run_does_not_depend_on_its_batch(path: str) -> None:
    """A run's noise is a function of its seed and step alone: the same run alone or among
    others ends in the same state (what makes chunks deterministic and re-runnable)."""
    ctrl = _controller("flight")
    rng = np.random.default_rng(5)
    runs = _random_runs(rng, 5, 90.0)
    noise = {"noise_position_m": np.full(5, 0.05), "noise_rate_rad_s": np.full(5, 0.05)}
    seeds = np.array([7, 8, 9, 10, 11], np.uint64)
    st = SimSettings(dt_s=0.02, horizon_s=2.0, stop=False, control="sampled")
    compiled = PATHS[path]
    full = simulate_batch(
        ctrl, Runs(runs.p0, runs.v0, runs.n0, runs.omega0, seeds, **noise), st, compiled=compiled
    )
    one = simulate_batch(
        ctrl,
        Runs(
            runs.p0[3:4],
            runs.v0[3:4],
            runs.n0[3:4],
            runs.omega0[3:4],
            seeds[3:4],
            **{k: v[3:4] for k, v in noise.items()},
        ),
        st,
        compiled=compiled,
    )
    np.testing.assert_array_equal(one.p[0], full.p[3])
    e = normals(seeds, 4, 12)
    assert abs(float(e.mean())) < 0.6
    assert 0.5 < float(e.std()) < 1.5


# ---------------------------------------------------------------------------------------------
# the compiled loop against the numpy path, outcome by outcome, and against its plain Python

#: Vehicle variants for the path comparison (every option, stops and settling on).
MIXED_CASES = {
    **OPTION_CASES,
    "nominal-sampled": ("sampled", 0, {}),
    "lag-limits-sampled": (
        "sampled",
        0,
        {"inertia_scale": 1.3, "rate_lag_s": 0.03, "max_rate_rad_s": 6.0, "thrust_max_m_s2": 19.6},
    ),
    # small starts under a mass error: a steady offset, the settled stop
    "offset-sampled": ("sampled", 0, {"mass_scale": 1.05}),
    "windy-noisy-sampled": (
        "sampled",
        1,
        {
            "drag_per_mass": 0.3,
            "gust_std_m_s": 0.2,
            "noise_position_m": 0.01,
            "noise_attitude_rad": 0.005,
            "noise_rate_rad_s": 0.02,
        },
    ),
}


def _mixed_runs(case: str, n: int, seed: int) -> tuple[Runs, SimSettings]:
    control, delay, opts = MIXED_CASES[case]
    rng = np.random.default_rng(seed)
    base = _random_runs(rng, n, 20.0 if case.startswith("offset") else 179.0)
    if case.startswith("offset"):
        base = Runs(0.1 * base.p0, 0.1 * base.v0, base.n0, 0.1 * base.omega0, base.seed)
    wind = rng.uniform(-0.5, 0.5, (n, 3)) if "drag_per_mass" in opts else None
    per_run = {k: np.full(n, v) * rng.uniform(0.9, 1.1, n) for k, v in opts.items()}
    if "max_rate_rad_s" in per_run:
        per_run["rate_lag_s"] = np.full(n, opts["rate_lag_s"])  # the batch-wide options
    runs = Runs(
        base.p0, base.v0, base.n0, base.omega0, np.arange(n, dtype=np.uint64) * 7 + 3,
        wind_mean_m_s=wind, **per_run,
    )  # fmt: skip
    st = SimSettings(
        dt_s=0.02, horizon_s=6.0, control=control, delay_steps=delay, settle_window_s=1.0
    )
    return runs, st


def _assert_outcomes_agree(a: Outcome, b: Outcome, tol: float) -> None:
    np.testing.assert_array_equal(a.status, b.status)
    np.testing.assert_array_equal(a.V_rose, b.V_rose)
    np.testing.assert_array_equal(a.t_end_s, b.t_end_s)
    for name in ("t_near_s", "max_tilt_rad", "max_thrust_m_s2", "max_rate_rad_s", "max_xi", "V0",
                 "p", "v", "n", "omega"):  # fmt: skip
        x, y = getattr(a, name), getattr(b, name)
        ok = np.isfinite(y)
        np.testing.assert_array_equal(x[~ok], y[~ok], err_msg=name)  # NaN, ±inf alike
        scale = np.maximum(1.0, np.abs(y[ok]))
        assert np.all(np.abs(x[ok] - y[ok]) <= tol * scale), name


@pytest.mark.parametrize("law", ["flight", "barrier", "paper-B"])
@pytest.mark.parametrize("case", sorted(MIXED_CASES))
def test_compiled_loop_equals_the_numpy_path(case: str, law: str) -> None:
    """Status, stop time, every statistic and the final state of every run, both paths, with
    the stops on (converged, diverged, inadmissible, settled, timeout): 1e-9."""
    runs, st = _mixed_runs(case, 40, len(case) + len(law))
    ctrl = _controller(law)
    a = simulate_batch(ctrl, runs, st, compiled=True)
    b = simulate_batch(ctrl, runs, st, compiled=False)
    _assert_outcomes_agree(a, b, 1e-9)


def test_the_comparison_sees_every_way_a_run_ends() -> None:
    """Across the cases above, each status occurs (so each stop rule was compared)."""
    seen: set[int] = set()
    for law in ("flight", "barrier"):
        for case in ("nominal-sampled", "windy-noisy-sampled", "offset-sampled"):
            runs, st = _mixed_runs(case, 40, len(case) + len(law))
            seen |= set(simulate_batch(_controller(law), runs, st, compiled=True).status.tolist())
    assert {CONVERGED, INADMISSIBLE, SETTLED, 4} <= seen  # 4: timeout


def test_the_loops_noise_quantile_matches_scipy() -> None:
    """The loop's inverse normal CDF against scipy's ndtri (Cephes), tails included."""
    u = np.concatenate(
        [
            np.linspace(1e-6, 1 - 1e-6, 2001),
            10.0 ** -np.arange(6, 17),
            1 - 2.0 ** -np.arange(20, 53),
        ]
    )
    got = np.array([loop.ndtri(float(x)) for x in u])
    want = ndtri(u)
    assert np.all(np.abs(got - want) <= 4e-15 * np.maximum(1.0, np.abs(want)))


_PURE_SCRIPT = textwrap.dedent(
    """
    import json, sys
    sys.path.insert(0, sys.argv[1])
    from tests.campaign.test_equivalence import _controller, _mixed_runs
    from vt_offboard import _jit
    from vt_offboard.campaign.sim import simulate_batch
    out = {"enabled": _jit.ENABLED}
    for case, law, n in (("windy-noisy-sampled", "flight", 3), ("lag-limits-sampled", "barrier", 2),
                         ("drag-wind-gust-inertia", "paper-B", 2)):
        runs, st = _mixed_runs(case, n, 5)
        st = type(st)(dt_s=st.dt_s, horizon_s=0.6, control=st.control,
                      delay_steps=st.delay_steps, settle_window_s=0.2)
        res = {}
        for name, compiled in (("loop", True), ("default", None)):
            o = simulate_batch(_controller(law), runs, st, compiled=compiled)
            keys = ("status", "t_end_s", "max_xi", "p", "omega")
            res[name] = {k: getattr(o, k).tolist() for k in keys}
        out[case] = res
    print(json.dumps(out))
    """
)


def test_the_pure_path_runs_and_agrees_with_the_compiled_loop(tmp_path: Path) -> None:
    """In a ``VT_PURE=1`` process nothing is compiled: the per-run loop runs as plain Python
    (the same source numba compiles) and the default path is the numpy one; both agree with
    this process's (compiled, when numba is there) loop: the loop to 1e-12, numpy to 1e-9."""
    root = Path(__file__).resolve().parents[2]
    env = dict(os.environ, VT_PURE="1")
    proc = subprocess.run(
        [sys.executable, "-c", _PURE_SCRIPT, str(root)],
        capture_output=True, text=True, env=env, timeout=600, cwd=tmp_path, check=False,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    pure = json.loads(proc.stdout)
    assert pure["enabled"] is False
    for case, law, n in (("windy-noisy-sampled", "flight", 3), ("lag-limits-sampled", "barrier", 2),
                         ("drag-wind-gust-inertia", "paper-B", 2)):  # fmt: skip
        runs, st = _mixed_runs(case, n, 5)
        st = SimSettings(dt_s=st.dt_s, horizon_s=0.6, control=st.control,
                         delay_steps=st.delay_steps, settle_window_s=0.2)  # fmt: skip
        mine = simulate_batch(_controller(law), runs, st, compiled=True)
        for name, tol in (("loop", 1e-12), ("default", 1e-9)):
            theirs = pure[case][name]
            assert theirs["status"] == mine.status.tolist()
            assert theirs["t_end_s"] == mine.t_end_s.tolist()
            for key in ("max_xi", "p", "omega"):
                np.testing.assert_allclose(
                    np.array(theirs[key], dtype=float), getattr(mine, key), rtol=0, atol=tol
                )
    if not _jit.ENABLED:
        pytest.skip("numba is not installed here: both processes ran the pure path")
