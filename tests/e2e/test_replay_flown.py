"""``replay --trajectory`` on a ``fly`` log rebuilds the reference that was flown (issue 11, 4).

The bridge writes ``p_ref`` and the law's ``g`` into every cycle's row at flight time, from its
own FlightLaw. The replay knows only the log's metadata (anchor, flight settings) and the
trajectory given to it; what it rebuilds must be those logged numbers, the transfer, the ramp and
the drag feed-forward included.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sitl_mock.mock import SitlMock
from tests.e2e.conftest import fly, mock_config
from vt_offboard.config import build_controller
from vt_offboard.flight import FlightConfig
from vt_offboard.flightlog import read_flight_log
from vt_offboard.replay.report import analyse
from vt_offboard.trajectory import paper_trajectory

pytestmark = pytest.mark.e2e


def test_replay_with_the_flown_trajectory_reproduces_the_logged_reference(tmp_path: Path) -> None:
    flight = FlightConfig(takeoff_s=2.0, ramp_s=3.0, drag_per_mass=0.3)
    with SitlMock(mock_config(4.0, initial_yaw_deg=30.0)) as mock:
        _, report = fly(mock, tmp_path, traj=paper_trajectory(), duration_s=4.0, flight=flight)
    assert report.outcome == "completed", report.outcome
    log = read_flight_log(Path(report.log_path))
    c = log.columns
    law_rows = np.isfinite(c["T"])
    # transfer (2 s) and route (4 s, the ramp in it), one law row per 100 Hz sample in lockstep
    # (rate_hz's default): 600 (measured; was > 200, "at 50 Hz")
    assert law_rows.sum() == round((flight.takeoff_s + 4.0) * 100)

    # fly() builds its law with g = 9.80665 and writes no controller metadata: replay that law
    law = build_controller(g=9.80665)
    _, rep, _ = analyse(Path(report.log_path), law, trajectory=paper_trajectory())
    # the replay evaluates at the log's own cycles: the same rows, the same clock. Tolerances
    # below: the same float64 formulas on the same logged inputs, so rounding at most (0 or
    # 2e-15 measured); 1e-9 is 10⁶ below what a different reference would make (a clock off by
    # one 10 ms sample moves p_ref by |ṗ_d| · 0.01 ≈ 1e-2 m, g by |g̈| · 0.01)
    assert len(rep.t_s) == len(c["t_s"])
    np.testing.assert_allclose(rep.t_s, c["t_traj_s"], rtol=0, atol=1e-9)
    on = law_rows
    np.testing.assert_allclose(rep.reference_enu[on], log.vec("p_ref")[on], rtol=0, atol=1e-9)
    # g = g e3 + p̈_d + k_d ṗ_d and its derivatives: the feed-forward is rebuilt too
    for name, got in (("g", rep.g), ("g_dot", rep.g_dot), ("g_ddot", rep.g_ddot)):
        np.testing.assert_allclose(got[on], log.vec(name)[on], rtol=0, atol=1e-9, err_msg=name)
    np.testing.assert_allclose(rep.v[on], log.vec("v")[on], rtol=0, atol=1e-9)
    assert "transfer 2 s, ramp 3 s, drag feed-forward k_d = 0.3/s" in rep.reference_source

    # the check discriminates: this flight's reference is not the route anchored at its first
    # sample (the former replay), nor the route without its start segment
    a = log.meta["anchor"]
    c30, s30 = np.cos(a["yaw_enu"]), np.sin(a["yaw_enu"])
    Rz = np.array([[c30, -s30, 0.0], [s30, c30, 0.0], [0.0, 0.0, 1.0]])
    bare = paper_trajectory().sample(np.maximum(c["t_traj_s"][on], 0.0)).position @ Rz.T
    bare += np.asarray(a["origin_enu"])
    # at the transfer's first row the flown reference is the start on the ground, the bare
    # route p_d(0) 1 m above it (its offset): ≥ 1 m apart (1.95 m at most, measured); half
    assert np.max(np.linalg.norm(bare - log.vec("p_ref")[on], axis=1)) > 0.5
    # the replayed law at the rebuilt reference is the flown law (the position it used is logged)
    np.testing.assert_allclose(rep.law.thrust[on], c["T"][on], rtol=0, atol=1e-9)
