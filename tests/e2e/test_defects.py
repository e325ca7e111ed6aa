"""Defects found by reading the integration code (issue 8, item 5), each over real UDP sockets
against the mock: the mock's own state (mode, parameters, what it received) is the truth."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from sitl_mock.mock import SitlMock
from tests.e2e.conftest import mock_config
from vt_offboard.cli import main
from vt_offboard.errors import InvalidStateError
from vt_offboard.flight import FlightLaw
from vt_offboard.flightlog import read_flight_log

pytestmark = pytest.mark.e2e
SPEED = 2.0  # the mock and the bridge share 2 loaded cores: 4x stalls


def test_law_refusals_land_after_fallback_s_and_exit_6(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """From 1 s into the route the law refuses every state: after ``--fallback-s`` the bridge
    must command the autopilot's land and exit 6 (today it falls back until the end)."""
    step = FlightLaw.step
    refuse_after_s = 5.0 + 1.0  # the 5 s transfer, then 1 s of the route

    def refusing(self: FlightLaw, t_s: float, *a: Any, **kw: Any) -> Any:
        assert self.anchor is not None
        if t_s - self.anchor.t0_s > refuse_after_s:
            raise InvalidStateError("xi = 1.5 >= eps = 1 (injected)")
        return step(self, t_s, *a, **kw)

    monkeypatch.setattr(FlightLaw, "step", refusing)
    with SitlMock(mock_config(SPEED)) as mock:
        host, port = mock.address
        argv = ["fly", "--connect", f"udpout:{host}:{port}", "--arm", "--duration", "10"]
        rc = main([*argv, "--fallback-s", "0.5", "--log", str(tmp_path)])
        assert rc == 6, "a state the law refuses must end in a land (exit 6)"
        assert mock.autopilot.mode.name == "AUTO.LAND"
    log = read_flight_log(tmp_path / "flight.npz")
    assert "law refused the state" in log.meta["report"]["reason"]
    c = log.columns
    t, action = c["t_s"], c["action"]
    t0 = log.meta["anchor"]["t0_s"]
    assert not np.any((action == 0) & (t - t0 > refuse_after_s + 1e-3)), "a refused state flew"
    i_land = int(np.argmax(action == 2))
    assert action[i_land] == 2, "no land row in the log"
    i0 = i_land  # the fallback that led to the land: the run of FALLBACK rows before it
    while i0 > 0 and action[i0 - 1] == 1:
        i0 -= 1
    assert i0 < i_land
    assert t[i0] - t0 <= refuse_after_s + 0.2  # it began with the refusals
    # the land comes on the first cycle at or after --fallback-s of fallback, not before
    assert t[i_land] - t[i0] >= 0.5
    assert t[i_land - 1] - t[i0] < 0.5
