"""Benchmark of campaigns: prints its figures (not a test; nothing here can fail).

- **run-steps per second per core** of the closed loop (one process, 20 000 runs of the
  flight law flying 0.5 s without stops), with the law applied continuously (4 law
  evaluations a step, model (1)) and sampled (1 a step, the bridge's way), on both paths:
  ``compiled`` (numba, ``campaign/loop.py``) and ``pure`` (the numpy path that runs without
  numba or with ``VT_PURE=1``), against the issue's target of 2e6 and against the scalar
  ``simulate`` timed in the same run (the baseline); ``evaluate_batch`` alone beside them;
- **the compile time** of the compiled loop, apart: a fresh process with an empty numba cache
  (what the first campaign after an install pays, in each Dask worker that starts before the
  cache is written) and a fresh process that loads the cache (every later worker);
- **the robustness preset's cost**: CPU seconds per run of each (law, vehicle) group on a
  sample of its runs (its own spec: horizon, stops, control), weighted by the group's share
  of the 10⁶ runs, and the wall time that makes on an idle two-core machine (CPU / 2);
- **the flight preset's cost**: the same for the ``flight`` campaign (400 runs a group): the
  runs FlightLaw flies (Python) against the kernel's on the same vehicle and starts;
- **Dask scaling**: runs/s of the same campaign (200 000 runs of 3 s in 8 chunks) on a local
  cluster of 1 and of 2 worker processes (the ratio is the figure; absolute rates move with
  the machine's load; the workers load the numba cache the first figure wrote).

Usage: ``python benchmarks/bench_campaign.py [--runs N] [--flight-only]``.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
from _cli import parser

from vt_offboard import _jit
from vt_offboard.campaign.engine import local_cluster, run_campaign
from vt_offboard.campaign.sim import Runs, SimSettings, simulate_batch
from vt_offboard.campaign.spec import Chunk, chunk_runs, parse_spec, preset_spec
from vt_offboard.config import build_controller, build_trajectory
from vt_offboard.control.presets import FLIGHT
from vt_offboard.simulate import InitialState, simulate

TARGET = 2e6

SCALING_SPEC = """
[campaign]
name = "scaling"
runs = {runs}
chunk_runs = {chunk}
seed = 3
dt_s = 0.02
horizon_s = 3.0

[initial]
position_error_m = {{uniform = [0.0, 2.0]}}
tilt_deg = {{uniform = [0.0, 180.0]}}

[[law]]
name = "flight"
preset = "flight"

[[vehicle]]
name = "bridge"
control = "sampled"
"""


def _runs(n: int, seed: int = 1) -> Runs:
    rng = np.random.default_rng(seed)
    n0 = rng.normal(size=(n, 3))
    n0 /= np.linalg.norm(n0, axis=1, keepdims=True)
    return Runs(
        rng.uniform(-2, 2, (n, 3)),
        rng.uniform(-1, 1, (n, 3)),
        n0,
        rng.uniform(-1, 1, (n, 3)),
        np.arange(n, dtype=np.uint64),
    )


def per_core(rounds: int = 3) -> None:
    """Run-steps/s of one process, continuous and sampled, compiled and pure, against the
    scalar baseline: the best of ``rounds`` interleaved rounds (the machine is shared;
    interleaving lets a busy moment hit every figure alike)."""
    kw = dict(FLIGHT) | {"g_box": tuple(FLIGHT["g_box"])}
    ctrl = build_controller(**kw)
    hover = build_trajectory("hover", altitude_m=0.0)
    runs = _runs(20_000)
    # the law alone on the same states, (3, N) arrays seen as (N, 3) as the simulator passes them
    p, v, n, w = (np.ascontiguousarray(a.T).T for a in (runs.p0, runs.v0, runs.n0, runs.omega0))
    g = np.broadcast_to(np.array([[0.0], [0.0], [ctrl.g]]), (3, runs.count)).T
    z = np.broadcast_to(np.zeros((3, 1)), (3, runs.count)).T
    paths = {"compiled": True, "pure": False} if _jit.ENABLED else {"pure": False}
    simulate_batch(ctrl, _runs(4), SimSettings(dt_s=0.01, horizon_s=0.05))  # compiled/loaded
    best: dict[str, float] = {}
    for _ in range(rounds):
        t0 = time.perf_counter()
        r = simulate(ctrl, hover, 2.0, dt_s=0.01, output_dt_s=0.01, initial=InitialState())
        rate = (r.t.shape[0] - 1) / (time.perf_counter() - t0)
        best["scalar"] = max(best.get("scalar", 0.0), rate)
        for path, compiled in paths.items():
            for control in ("continuous", "sampled"):
                st = SimSettings(dt_s=0.01, horizon_s=0.5, stop=False, control=control)  # type: ignore[arg-type]
                t0 = time.perf_counter()
                simulate_batch(ctrl, runs, st, compiled=compiled)
                rate = runs.count * st.steps / (time.perf_counter() - t0)
                best[f"{path} {control}"] = max(best.get(f"{path} {control}", 0.0), rate)
        t0 = time.perf_counter()
        for _ in range(10):
            ctrl.evaluate_batch(p, v, n, w, g, z, z, invalid="mask")
        rate = runs.count * 10 / (time.perf_counter() - t0)
        best["law"] = max(best.get("law", 0.0), rate)
    scalar = best["scalar"]
    print(f"scalar simulate (baseline):           {scalar:12.3g} run-steps/s")
    for path in paths:
        for control in ("continuous", "sampled"):
            rate = best[f"{path} {control}"]
            print(
                f"{path:8s} {control:10s} law:          {rate:12.3g} run-steps/s per core "
                f"({rate / scalar:5.0f}x the scalar loop; {rate / TARGET:5.2f} of the 2e6 target)"
            )
    if "compiled" in paths:
        for control in ("continuous", "sampled"):
            ratio = best[f"compiled {control}"] / best[f"pure {control}"]
            print(f"compiled / pure, {control:10s}:        {ratio:12.1f}x")
    else:
        print("compiled path: numba is not installed (or VT_PURE=1); pip install '.[fast]'")
    print(
        f"evaluate_batch alone:                 {best['law']:12.3g} states/s (a sampled step "
        "evaluates the law once, a continuous one 4 times)"
    )


_COMPILE_SCRIPT = textwrap.dedent(
    """
    import time
    t0 = time.perf_counter()
    import numpy as np
    from vt_offboard.campaign.sim import Runs, SimSettings, simulate_batch
    from vt_offboard.config import build_controller
    t1 = time.perf_counter()
    ctrl = build_controller()
    runs = Runs(np.zeros((2, 3)), np.zeros((2, 3)), np.tile([0.0, 0.0, 1.0], (2, 1)),
                np.zeros((2, 3)), np.arange(2, dtype=np.uint64))
    simulate_batch(ctrl, runs, SimSettings(dt_s=0.01, horizon_s=0.05))
    print(t1 - t0, time.perf_counter() - t1)
    """
)


def compile_time() -> None:
    """The compiled loop's first call in a fresh process: with an empty numba cache (compile
    and write it) and then with that cache (load it); imports timed apart."""
    if not _jit.ENABLED:
        return
    cache = tempfile.mkdtemp(prefix="bench-numba-cache-")
    env = dict(os.environ, NUMBA_CACHE_DIR=cache)
    try:
        for what in ("empty cache (compile)", "warm cache (load)  "):
            out = subprocess.run(
                [sys.executable, "-c", _COMPILE_SCRIPT],
                env=env, capture_output=True, text=True, check=True, timeout=900,
            ).stdout.split()  # fmt: skip
            print(
                f"first call, {what}:   {float(out[1]):8.1f} s "
                f"(imports {float(out[0]):.1f} s before it)"
            )
    finally:
        shutil.rmtree(cache, ignore_errors=True)


def preset_cost(sample: int) -> None:
    """CPU per run of the robustness preset, group by group on ``sample`` runs each."""
    spec = preset_spec("robustness")
    total_cpu = 0.0
    for g in spec.groups:
        cr = chunk_runs(spec, Chunk(10_000 + g.index, g.index, 0, sample, 0))
        ctrl = g.controller()
        c0 = time.process_time()
        out = simulate_batch(ctrl, cr.runs, spec.settings(g))
        cpu = (time.process_time() - c0) / sample
        total_cpu += cpu * g.runs
        steps = float(np.mean(out.t_end_s)) / spec.dt_s
        print(
            f"  {g.law_name:14s} {g.vehicle_name:18s} {g.runs:7d} runs  {cpu * 1e3:6.3f} ms CPU "
            f"a run  ({steps:5.1f} steps a run on average)"
        )
    print(
        f"robustness preset ({spec.runs} runs):   {total_cpu:8.0f} CPU-s, "
        f"{total_cpu / spec.runs * 1e3:.3f} ms a run; on an idle 2-core machine "
        f"~{total_cpu / 2 / 60:.1f} min (target 5 min; Dask, Parquet and the report not counted)"
    )


def flight_preset_cost(sample: int) -> None:
    """CPU per run of the ``flight`` preset's groups on ``sample`` runs each: FlightLaw (Python,
    one law object a run) against the kernel on the same vehicle and starts (the baseline,
    timed in the same run)."""
    spec = preset_spec("flight")
    cost: dict[tuple[str, str], float] = {}
    total_cpu = 0.0
    for g in spec.groups:
        cr = chunk_runs(spec, Chunk(10_000 + g.index, g.index, 0, sample, 0))
        ctrl = g.controller()
        simulate_batch(ctrl, _slice(cr.runs, 2), spec.settings(g), flight=g.flight_config())
        c0 = time.process_time()  # (after a warm-up: the kernel's compile is compile_time's)
        out = simulate_batch(ctrl, cr.runs, spec.settings(g), flight=g.flight_config())
        cpu = (time.process_time() - c0) / sample
        cost[(g.law_name, g.vehicle_name)] = cpu
        total_cpu += cpu * g.runs
        steps = float(np.mean(out.t_end_s)) / spec.dt_s
        print(
            f"  {g.law_name:10s} {g.vehicle_name:13s} {g.runs:6d} runs  {cpu * 1e3:8.3f} ms CPU "
            f"a run = {1 / cpu:8.0f} runs/s a core  ({steps:5.1f} steps a run on average)"
        )
    for vehicle in dict.fromkeys(v for _, v in cost):
        ratio = cost[("fly", vehicle)] / cost[("paper-law", vehicle)]
        print(f"  FlightLaw / kernel on {vehicle:13s}    {ratio:8.0f}x the CPU a run")
    print(
        f"flight preset ({spec.runs} runs):     {total_cpu:8.0f} CPU-s, "
        f"{total_cpu / spec.runs * 1e3:.2f} ms a run; on an idle 2-core machine "
        f"~{total_cpu / 2 / 60:.1f} min"
    )


def _slice(runs: Runs, n: int) -> Runs:
    """The first ``n`` runs."""
    return Runs(
        **{
            f: (None if getattr(runs, f) is None else getattr(runs, f)[:n])
            for f in Runs.__dataclass_fields__
        }
    )


def scaling(total: int) -> None:
    """Runs/s of one campaign on 1 and 2 local Dask workers (cluster start-up not counted)."""
    spec = parse_spec(SCALING_SPEC.format(runs=total, chunk=max(1, total // 8)))
    rates = {}
    for workers in (1, 2):
        out = Path(tempfile.mkdtemp(prefix="bench-campaign-"))
        cluster = local_cluster(workers)
        try:
            res = run_campaign(spec, out / "c", scheduler=cluster.scheduler_address, progress=False)
            cpu = sum(
                float(pq.read_schema(f).metadata[b"cpu_s"]) for f in (out / "c").glob("chunk-*")
            )
        finally:
            cluster.close()
            shutil.rmtree(out, ignore_errors=True)
        rates[workers] = res.runs_per_s
        print(
            f"Dask local cluster, {workers} worker(s):   {res.runs_per_s:10.0f} runs/s "
            f"({total} runs of 3 s in {len(spec.chunks())} chunks, {res.wall_s:.1f} s; "
            f"{cpu:.1f} CPU-s in the workers)"
        )
    print(
        f"scaling 1 -> 2 workers:             {rates[2] / rates[1]:10.2f}x "
        f"(load average now {os.getloadavg()[0]:.1f})"
    )


def main() -> None:
    """Print every figure."""
    ap = parser(__doc__)
    ap.add_argument("--runs", type=int, default=200_000, help="runs of the scaling campaign")
    ap.add_argument("--sample", type=int, default=4000, help="runs per group of the preset cost")
    ap.add_argument(
        "--flight-only", action="store_true", help="only the flight preset's cost (FlightLaw)"
    )
    args = ap.parse_args()
    load = os.getloadavg()[0]
    print(f"{os.cpu_count()} cores, load average {load:.1f} (figures shrink with other work)")
    if args.flight_only:
        flight_preset_cost(min(args.sample, 400))
        return
    compile_time()
    per_core()
    preset_cost(args.sample)
    flight_preset_cost(min(args.sample, 400))
    scaling(args.runs)


if __name__ == "__main__":
    main()
