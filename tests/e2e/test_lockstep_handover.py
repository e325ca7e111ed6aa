"""A lockstep flight's hand-over is the same flight whatever the machine's speed.

In lockstep the autopilot's clock stands still until we answer its latest sample, so nothing in
the flight may depend on how long the simulator takes to answer. Found under load (issue 24:
the lockstep identity test once logged 1102 rows against 1101): when the hand-over began and
the simulator was slower than one receive wait (10 ms) to send its next sample, the bridge ran
a timer cycle at the instant of the sample it had already answered, an extra row in the log.
Here the mock is made slow on purpose (15 ms of wall time on every setpoint it takes, so each
next sample comes later than the bridge's receive wait), and the flight is compared with the
same flight unhindered: the same rows, to rounding, and no two rows at one instant of the
autopilot's time.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from sitl_mock.mock import SitlMock
from tests.e2e.conftest import fly, mock_config
from vt_offboard.flight import FlightConfig
from vt_offboard.flightlog import read_flight_log

pytestmark = pytest.mark.e2e

#: longer than the bridge's receive wait (Session.spin's 10 ms in a command's wait)
SLOW_S = 0.015


def _flight(tmp: Path, slow: bool) -> tuple[np.ndarray, np.ndarray]:
    """A short lockstep flight (2 s of take-off transfer, 1 s of route); ``slow``: the mock
    takes SLOW_S of wall time on every SET_ATTITUDE_TARGET. Its log's t_s (since the anchor)
    and p."""
    tmp.mkdir()
    with SitlMock(mock_config(4.0, lockstep=True)) as mock:
        handlers = mock.endpoint._handlers
        real = handlers["SET_ATTITUDE_TARGET"]
        taken = [0]

        def setpoint(msg: Any) -> None:
            taken[0] += 1
            if slow:
                time.sleep(SLOW_S)
            real(msg)

        handlers["SET_ATTITUDE_TARGET"] = setpoint
        _, rep = fly(mock, tmp, duration_s=1.0, flight=FlightConfig(takeoff_s=2.0))
    assert rep.outcome == "completed", rep.reason
    # the slow handler must have taken the whole flight's setpoints: lockstep answers every
    # sample of the 2 s transfer and the 1 s route, asked at the loop's 100 Hz (rate_hz's
    # default), 300 (406 measured, the pre-stream and the hand-over's too; was > 150)
    assert taken[0] >= 300, f"only {taken[0]} setpoints reached the mock"
    log = read_flight_log(Path(rep.log_path))
    # the flight's own time: before the first setpoint the mock's clock runs free
    return np.asarray(log.columns["t_s"]) - log.meta["anchor"]["t0_s"], log.vec("p")


def test_a_slow_simulator_at_the_hand_over_changes_nothing_in_lockstep(tmp_path: Path) -> None:
    t_fast, p_fast = _flight(tmp_path / "fast", slow=False)
    t_slow, p_slow = _flight(tmp_path / "slow", slow=True)
    assert np.all(np.diff(t_slow) > 0), (
        f"rows at one instant of the autopilot's time: {np.sum(np.diff(t_slow) <= 0)}"
    )
    assert t_slow.shape == t_fast.shape, f"{t_slow.size} rows against {t_fast.size}"
    # the same flight: its intervals are taken to the microsecond (flight.elapsed_s), the rest
    # is float64 rounding of times since boot that differ by the free-running start (≤ 1e-13 s
    # for times < 1000 s; 4e-16 measured). 1e-9 is far above that rounding and far below the
    # smallest real difference, a row one sample (1 ms, the telemetry's grain) off; the
    # positions are the mock's float32 telemetry of the same states, equal when the flights are
    # (a sample off by one step moves them by |v| · 2.5 ms, ~1e-3 m on the route)
    np.testing.assert_allclose(t_slow, t_fast, rtol=0, atol=1e-9)
    np.testing.assert_allclose(p_slow, p_fast, rtol=0, atol=1e-9)
