"""Fixtures for end-to-end flights of the bridge against sitl_mock over real UDP sockets."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

from sitl_mock.endpoint import MockConfig
from sitl_mock.mock import SitlMock
from sitl_mock.modes import Flavour
from vt_offboard.bridge import Bridge, FlyConfig
from vt_offboard.config import build_controller
from vt_offboard.control import VectorThrustController
from vt_offboard.control.presets import FLIGHT
from vt_offboard.flight import FlightConfig
from vt_offboard.realtime import raise_priority
from vt_offboard.trajectory import Trajectory, paper_trajectory


def mock_config(
    speedup: float,
    flavour: Flavour = Flavour.PX4,
    *,
    ideal: bool = True,
    lockstep: bool = True,
    **kw: Any,
) -> MockConfig:
    """The e2e tests' mock. ``ideal`` (default): :meth:`MockConfig.ideal`, every realism option
    off, because these tests check the law's exactness over UDP; ``ideal=False``: the mock's
    PX4 SIH-like defaults (drag, estimator errors, PX4's rate loop). ``lockstep`` (default):
    numbers that do not depend on the machine's load; ``lockstep=False`` for the tests of timing
    (staleness, link loss, reboots), which run free against the wall clock on purpose."""
    make = MockConfig.ideal if ideal else MockConfig
    return make(
        flavour=flavour,
        bind=("127.0.0.1", 0),
        target=None,
        speedup=speedup,
        lockstep=lockstep,
        initial_yaw_deg=kw.pop("initial_yaw_deg", 30.0),
        **kw,
    )


def flight_bridge(
    mock: SitlMock,
    tmp: Path,
    traj: Trajectory | None = None,
    ctrl: VectorThrustController | None = None,
    **kw: Any,
) -> Bridge:
    """A bridge to ``mock`` over UDP, armed, logging to ``tmp``: ``traj`` (the paper's route)
    flown by ``ctrl`` (the paper's gains, for the ideal mock); ``kw``: FlyConfig's fields."""
    host, port = mock.address
    flight = kw.pop("flight", FlightConfig())
    cfg = FlyConfig(
        connect=f"udpout:{host}:{port}",
        arm=True,
        log_dir=tmp,
        duration_s=kw.pop("duration_s", 15.0),
        flight=flight,
        lockstep=kw.pop("lockstep", mock.config.lockstep),
        **kw,
    )
    return Bridge(cfg, ctrl or build_controller(g=9.80665), traj or paper_trajectory())


def flight_preset_controller() -> VectorThrustController:
    """The ``flight`` preset's law (its gains and gravity box), for the honest mock."""
    return build_controller(g=9.80665, **{**FLIGHT, "g_box": tuple(FLIGHT["g_box"])})


def fly(mock: SitlMock, tmp: Path, traj: Trajectory | None = None, **kw: Any) -> tuple[Bridge, Any]:
    """:func:`flight_bridge`, flown: the bridge and its report."""
    bridge = flight_bridge(mock, tmp, traj, **kw)
    return bridge, bridge.run()


def fly_counting_misses(
    mock: SitlMock, tmp: Path, traj: Trajectory | None = None, **kw: Any
) -> tuple[Bridge, Any, int]:
    """:func:`fly`, and the lockstep mock's misses (samples not answered within its timeout)
    when the autopilot confirmed the hand-over: the bridge answers every sample until then;
    after it (the logs written, the MCAP exported, which takes longer on a loaded machine) the
    lockstep mock waits for nobody, and a miss it counts then is by design."""
    at_hand_over: list[int] = []
    bridge_run = Bridge.run

    def run(self: Bridge) -> Any:
        real = self._hand_over

        def hand_over(s: Any) -> None:
            real(s)
            at_hand_over.append(mock.endpoint.counters["lockstep_misses"])

        self._hand_over = hand_over  # type: ignore[method-assign]
        return bridge_run(self)

    Bridge.run = run  # type: ignore[method-assign]
    try:
        bridge, rep = fly(mock, tmp, traj, **kw)
    finally:
        Bridge.run = bridge_run  # type: ignore[method-assign]
    assert len(at_hand_over) == 1, f"{len(at_hand_over)} hand-overs"
    return bridge, rep, at_hand_over[0]


__all__ = ["SitlMock", "fly", "fly_counting_misses", "mock_config", "replace"]


@contextlib.contextmanager
def realtime_priority() -> Iterator[str]:
    """This thread (and the threads it starts meanwhile: they inherit it) at the priority a
    busy companion computer's bridge is told to run at (``--realtime``:
    :func:`vt_offboard.realtime.raise_priority`), restored after; yields what was granted.

    For the few tests that must run free against the wall clock (a silence on the vehicle's
    clock is only measurable so): at normal priority their outcome depends on what else the
    machine runs (a 42 ms gap at a load average of 14 on 2 cores), which a test's must not.
    Where not permitted the test runs at normal priority and says so in its log."""
    policy, nice = os.sched_getscheduler(0), os.nice(0)
    param = os.sched_getparam(0)
    raised, what = raise_priority()
    try:
        yield what if raised else f"normal priority ({what})"
    finally:
        with contextlib.suppress(OSError):
            os.sched_setscheduler(0, policy, param)
        with contextlib.suppress(OSError):
            os.nice(nice - os.nice(0))  # back up is always permitted
