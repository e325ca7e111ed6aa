"""Benchmark of the control core: prints its figures (not a test; nothing here can fail).

- median µs per single ``evaluate`` (target ≤ 20 µs in CPython on 2 cores),
- vectorised states per second (target ≥ 1e6/s),
- wall time of the 20 s Section V run in-process (target < 1 s).
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from vt_offboard.control import paper_controller
from vt_offboard.simulate import simulate
from vt_offboard.trajectory import paper_trajectory


def main() -> None:
    ctrl = paper_controller()
    rng = np.random.default_rng(0)
    args = [rng.normal(size=3) * 0.3 for _ in range(7)]
    args[2] = np.array([0.1, -0.05, 1.0]) / np.linalg.norm([0.1, -0.05, 1.0])
    args[4] = np.array([0.3, -0.2, 9.81])
    reps, rounds = 2000, 31
    per_round = []
    for _ in range(rounds):
        t0 = time.perf_counter()
        for _ in range(reps):
            ctrl.evaluate(*args)
        per_round.append((time.perf_counter() - t0) / reps * 1e6)
    print(
        f"evaluate (single state):    median {statistics.median(per_round):7.2f} µs, "
        f"best round {min(per_round):7.2f} µs   (target ≤ 20 µs)"
    )
    vals = [tuple(a.tolist()) for a in args]
    t0 = time.perf_counter()
    for _ in range(reps):
        ctrl._kernel(*vals)
    print(f"  of which the law kernel:         {(time.perf_counter() - t0) / reps * 1e6:7.2f} µs")

    N = 1_000_000
    P = rng.normal(size=(N, 3))
    n = rng.normal(size=(N, 3)) * 0.1 + [0, 0, 1]
    n /= np.linalg.norm(n, axis=1)[:, None]
    G = rng.uniform(-2, 2, size=(N, 3)) * [1, 1, 0] + [0, 0, 9.81]
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        ctrl.evaluate_batch(P, P, n, P, G, P, P)
        best = min(best, time.perf_counter() - t0)
    print(f"evaluate_batch (N = {N:,}): {N / best:10.3g} states/s   (target ≥ 1e6/s)")

    traj = paper_trajectory()
    walls = []
    for _ in range(3):
        t0 = time.perf_counter()
        simulate(ctrl, traj, 20.0)
        walls.append(time.perf_counter() - t0)
    print(f"Section V run, 20 s (RK4 dt 5 ms): {min(walls):6.3f} s wall   (target < 1 s)")


if __name__ == "__main__":
    main()
