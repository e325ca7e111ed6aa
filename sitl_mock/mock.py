"""The Python API: start and stop the mock in-process, read its ground truth.

with SitlMock(MockConfig(bind=("127.0.0.1", 0), target=None, speedup=10)) as mock:
    host, port = mock.address          # connect with udpout:host:port
    ...
    mock.truth().position_ned          # ground truth, NED
"""

from __future__ import annotations

import types
from typing import Self

from sitl_mock.autopilot import Autopilot
from sitl_mock.config import MockConfig
from sitl_mock.dynamics import BodyState
from sitl_mock.endpoint import MockEndpoint


class SitlMock:
    """A running mock autopilot (a context manager). Ephemeral port: ``bind=("127.0.0.1", 0)``."""

    def __init__(self, config: MockConfig | None = None) -> None:
        self.config = config or MockConfig()
        self._ep: MockEndpoint | None = None

    def __enter__(self) -> Self:
        self.start()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: types.TracebackType | None,
    ) -> None:
        self.stop()

    def start(self) -> None:
        """Bind the socket and start simulating."""
        self._ep = MockEndpoint(self.config)
        self._ep.start()

    def stop(self) -> None:
        """Stop simulating and close the socket."""
        if self._ep:
            self._ep.stop()
            self._ep = None

    @property
    def endpoint(self) -> MockEndpoint:
        """The running endpoint (counters, peers, stream intervals)."""
        if self._ep is None:
            raise RuntimeError("the mock is not running")
        return self._ep

    @property
    def address(self) -> tuple[str, int]:
        """(host, port) the mock listens on."""
        return self.endpoint.address

    @property
    def autopilot(self) -> Autopilot:
        """The autopilot logic (mode, armed, params); read it under :attr:`lock` for consistency."""
        return self.endpoint.ap

    @property
    def lock(self):  # type: ignore[no-untyped-def]
        """The lock the simulation thread holds while it steps."""
        return self.endpoint.lock

    def truth(self) -> BodyState:
        """A consistent snapshot of the ground truth (NED/FRD, the true origin on the ground)."""
        with self.endpoint.lock:
            return self.endpoint.ap.state

    def stats(self) -> dict[str, float]:
        """Clock figures: the achieved real-time factor, wall time given up when the mock fell
        behind, lockstep answers/misses and answer latency (see :meth:`MockEndpoint.stats`)."""
        with self.endpoint.lock:
            return self.endpoint.stats()

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall second so far (the speed-up asked for, or less)."""
        return self.endpoint.clock.real_time_factor

    @property
    def sim_time_s(self) -> float:
        """Simulated seconds since (re)boot."""
        return self.endpoint.ap.t_s
