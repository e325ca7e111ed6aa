"""Compile (or load from numba's on-disk cache) every kernel of the mock before it serves.

numba compiles a kernel on its first call: a fresh checkout's first flight would stall for
seconds at its first step, and again when it first arms (the rate loop and the position cascade
are first called then): a free-running mock would fall behind and a lockstep one miss samples.
:class:`sitl_mock.endpoint.MockEndpoint` calls :func:`warm_up` when it is made, once per process,
so the cost is paid before anyone talks to the mock (a few seconds the first time on a machine,
a fraction of a second from the cache after). Nothing to do on the pure path.
"""

from __future__ import annotations

import time

from sitl_mock import _jit
from sitl_mock.dynamics import Quadrotor, rk4_step
from sitl_mock.estimator import Estimator, EstimatorConfig
from sitl_mock.flight_control import PositionController, q_from_thrust_dir
from sitl_mock.rate_loop import RateController, allocate_kernel
from sitl_mock.vehicle import VehicleParams

_done = False


def warm_up() -> float:
    """Call every kernel once with the argument types the mock uses; the seconds it took (0
    when already done in this process, or on the pure path)."""
    global _done  # noqa: PLW0603 (once per process)
    if _done or not _jit.COMPILED:
        _done = True
        return 0.0
    t0 = time.perf_counter()
    quad = Quadrotor(VehicleParams())
    x, out = quad._x, quad._xn
    rk4_step(x, 0.5, 0.5, 0.5, 0.5, 0.0, 0.0, 0.0, quad._consts, quad._rotors, 0.0025, True, out)
    RateController(VehicleParams()).update(0.0025, (0.1, 0.0, 0.0), 0.5, (0.0, 0.0, 0.0))
    allocate_kernel(0.5, 0.0, 0.0, 0.0)
    PositionController(hover_thrust=0.5).update(
        0.0025, quad.state(), (0.0, 0.0, -1.0), (0.0, 0.0, 0.0), 0.0
    )
    q_from_thrust_dir((0.0, 0.0, 1.0), 0.0)
    Estimator(EstimatorConfig(), 0).estimate(0.5, quad.state())
    _done = True
    return time.perf_counter() - t0
