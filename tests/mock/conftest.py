"""Fixtures: a mock on an ephemeral port and a pymavlink client talking to it."""

from __future__ import annotations

import time
from collections.abc import Iterator

import pytest

from sitl_mock.endpoint import MockConfig
from sitl_mock.mock import SitlMock
from sitl_mock.modes import Flavour
from tests.mock.client import Client

SPEEDUP = 5.0


def make_mock(flavour: Flavour = Flavour.PX4, *, ideal: bool = True, **kw: object) -> SitlMock:
    """A mock on an ephemeral port. ``ideal`` (default): :meth:`MockConfig.ideal` (the protocol
    and option tests check rules and one option at a time); ``ideal=False``: the SIH-like
    defaults."""
    make = MockConfig.ideal if ideal else MockConfig
    cfg = make(flavour=flavour, bind=("127.0.0.1", 0), target=None, speedup=SPEEDUP, **kw)
    return SitlMock(cfg)


def wait_sim(mock: SitlMock, seconds: float) -> None:
    """Wait until ``seconds`` of simulated time have passed."""
    end = mock.sim_time_s + seconds
    # a guard against a hang, not a speed check: a loaded machine slows the mock's clock down
    deadline = time.monotonic() + seconds / SPEEDUP * 20 + 10
    while mock.sim_time_s < end:
        if time.monotonic() > deadline:
            raise TimeoutError("the mock's clock does not advance")
        time.sleep(0.005)


def wait_ready(mock: SitlMock) -> None:
    """Past the simulated estimator start-up (position estimate available)."""
    # a guard against a hang: the start-up is MOCK_EKF_INIT_S = 1 s simulated, 0.2 s at 5×
    deadline = time.monotonic() + 30.0
    while not mock.autopilot.position_valid:
        if time.monotonic() > deadline:
            raise TimeoutError("the mock has no position estimate after 30 s")
        time.sleep(0.01)


@pytest.fixture
def px4() -> Iterator[tuple[SitlMock, Client]]:
    with make_mock() as mock:
        client = Client(mock.address)
        wait_ready(mock)
        try:
            yield mock, client
        finally:
            client.close()


@pytest.fixture
def ardupilot() -> Iterator[tuple[SitlMock, Client]]:
    with make_mock(Flavour.ARDUPILOT) as mock:
        client = Client(mock.address)
        wait_ready(mock)
        try:
            yield mock, client
        finally:
            client.close()
