"""Benchmark of campaigns: prints its figures (not a test; nothing here can fail).

- **run-steps per second per core** of the vectorised closed loop (one process, 20 000 runs
  of the flight law flying 1 s without stops), with the law applied continuously (4 law
  evaluations a step, model (1)) and sampled (1 a step, the bridge's way), against the issue's
  target of 2e6 and against the scalar ``simulate`` timed in the same run (the baseline);
- the share of a sampled step spent in the law's batch path (``evaluate_batch``);
- **Dask scaling**: runs/s of the same campaign on a local cluster of 1 and of 2 worker
  processes (the ratio is the figure; absolute rates move with the machine's load).

Usage: ``python benchmarks/bench_campaign.py [--runs N]``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from vt_offboard.campaign.engine import local_cluster, run_campaign
from vt_offboard.campaign.sim import Runs, SimSettings, simulate_batch
from vt_offboard.campaign.spec import parse_spec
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


def per_core() -> None:
    """Run-steps/s of one process, continuous and sampled, against the scalar baseline."""
    kw = dict(FLIGHT) | {"g_box": tuple(FLIGHT["g_box"])}
    ctrl = build_controller(**kw)
    hover = build_trajectory("hover", altitude_m=0.0)
    scalar = 0.0
    for _ in range(3):
        t0 = time.perf_counter()
        r = simulate(ctrl, hover, 2.0, dt_s=0.01, output_dt_s=0.01, initial=InitialState())
        scalar = max(scalar, (r.t.shape[0] - 1) / (time.perf_counter() - t0))
    print(f"scalar simulate (baseline):        {scalar:12.3g} run-steps/s")
    runs = _runs(20_000)
    for control in ("continuous", "sampled"):
        st = SimSettings(dt_s=0.01, horizon_s=1.0, stop=False, control=control)  # type: ignore[arg-type]
        best = 0.0
        for _ in range(2):
            t0 = time.perf_counter()
            simulate_batch(ctrl, runs, st)
            best = max(best, runs.count * st.steps / (time.perf_counter() - t0))
        print(
            f"vectorised, {control:10s} law:   {best:12.3g} run-steps/s per core "
            f"({best / scalar:5.0f}x the scalar loop; {best / TARGET:5.2f} of the 2e6 target)"
        )
    # the law's share of a sampled step: its batch path alone on the same number of states
    # (3, N) arrays seen as (N, 3): contiguous components, as the simulator passes them
    p, v, n, w = (np.ascontiguousarray(a.T).T for a in (runs.p0, runs.v0, runs.n0, runs.omega0))
    g = np.broadcast_to(np.array([[0.0], [0.0], [ctrl.g]]), (3, runs.count)).T
    z = np.broadcast_to(np.zeros((3, 1)), (3, runs.count)).T
    t0 = time.perf_counter()
    reps = 20
    for _ in range(reps):
        ctrl.evaluate_batch(p, v, n, w, g, z, z, invalid="mask")
    law = runs.count * reps / (time.perf_counter() - t0)
    print(f"evaluate_batch alone:              {law:12.3g} states/s (the bound of a sampled step)")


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
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=40_000, help="runs of the scaling campaign")
    args = ap.parse_args()
    load = os.getloadavg()[0]
    print(f"{os.cpu_count()} cores, load average {load:.1f} (figures shrink with other work)")
    per_core()
    scaling(args.runs)


if __name__ == "__main__":
    main()
