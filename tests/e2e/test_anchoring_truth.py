"""Anchoring against the mock's ground truth: the vehicle passes NED waypoints worked out by hand.

The bridge anchors a route at the vehicle: origin at its position, x along its heading, y to its
left, z up (ENU z-up ↔ NED z-down). For a heading ψ (NED, from north, clockwise) a route point
(x, y, z) is therefore, in NED, relative to the start:

    north = x cos ψ + y sin ψ        east = x sin ψ − y cos ψ        down = −z

(facing north, left is west; facing east, left is north). The expected points below are that
arithmetic done by hand for each start heading, written out as numbers. The truth is the mock's
own truth log (``sitl_mock`` integrates natively in NED/FRD and never imports ``vt_offboard``),
so a sign error anywhere in ``frames.py`` or in the anchoring moves the vehicle metres away from
these points, whatever the bridge's own log says.
"""

from __future__ import annotations

import csv
import math
import threading
from pathlib import Path

import numpy as np
import pytest

from sitl_mock.mock import SitlMock
from tests.e2e.conftest import fly, mock_config
from vt_offboard.flight import FlightConfig
from vt_offboard.flightlog import read_flight_log
from vt_offboard.trajectory import WaypointRoute

pytestmark = pytest.mark.e2e

# the route in its own frame (x forward, y left, z up; m)
ROUTE = [[1.0, 0.0, 1.0], [2.0, 1.0, 1.5], [0.0, 1.0, 1.0]]
R2 = math.sqrt(0.5)  # 0.7071067812
C30 = math.sqrt(3) / 2  # cos 30° = 0.8660254038
# heading (deg) → the route's points in NED relative to the start, by hand:
EXPECTED_NED = {
    # ψ = 0°: north = x, east = −y
    0.0: [(1.0, 0.0, -1.0), (2.0, -1.0, -1.5), (0.0, -1.0, -1.0)],
    # ψ = 90°: north = y, east = x
    90.0: [(0.0, 1.0, -1.0), (1.0, 2.0, -1.5), (1.0, 0.0, -1.0)],
    # ψ = −135°: cos = sin = −√½: north = −(x + y)/√2, east = (y − x)/√2
    -135.0: [(-R2, -R2, -1.0), (-3 * R2, -R2, -1.5), (-R2, R2, -1.0)],
    # ψ = 30°: north = 0.8660 x + 0.5 y, east = 0.5 x − 0.8660 y
    #   (1, 0): (0.8660, 0.5); (2, 1): (1.7321 + 0.5, 1 − 0.8660); (0, 1): (0.5, −0.8660)
    30.0: [(C30, 0.5, -1.0), (2 * C30 + 0.5, 1.0 - C30, -1.5), (0.5, -C30, -1.0)],
}
#: how close (m) the truth must pass each point, and stay at the last one. The ideal mock in
#: lockstep (the same numbers on any machine) passes them 0.8, 8.4 and 0.5 mm away at every
#: heading (8.4 mm: the middle point, a corner the route turns at) and holds the last within
#: 6.1 mm; 3 cm is 3.5 times the worst. A sign error is ≥ 0.5 m, the autopilot's local origin
#: taken for the start 0.3 m (MockConfig.local_origin_offset_ned), an anchor yaw 2° off 6.0 cm
#: at the 2.24 m point (planted: 0.1 m passed it; 1° off is 2.9 cm, which the held heading's
#: bound below catches)
PASS_M = 0.03
SPEEDUP = 4.0  # mock_config() flies in lockstep: the numbers do not depend on the load


def _truth(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Time (s), NED position (m) and q_wxyz rows of the mock's truth log."""
    with path.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    t = np.array([float(r["t_s"]) for r in rows])
    pos = np.array([[float(r[k]) for k in ("x_ned", "y_ned", "z_ned")] for r in rows])
    q = np.array([[float(r[k]) for k in ("qw", "qx", "qy", "qz")] for r in rows])
    return t, pos, q


@pytest.mark.parametrize("heading_deg", list(EXPECTED_NED))
def test_ground_truth_passes_hand_worked_ned_waypoints(tmp_path: Path, heading_deg: float) -> None:
    route = WaypointRoute(ROUTE, speed_m_s=0.3)
    truth_log = tmp_path / "truth.csv"
    cfg = mock_config(SPEEDUP, initial_yaw_deg=heading_deg, truth_log=truth_log)
    # the ramp reaches route time σ = ramp/2 at its end: 2 s of route lag, then 2 s of hold
    duration = route.duration_s + 2.0 + 2.0
    before = set(threading.enumerate())
    with SitlMock(cfg) as mock:
        _, rep = fly(mock, tmp_path, traj=route, duration_s=duration)
        counters = dict(mock.endpoint.counters)  # overruns: the mock fell behind (load)
    leftover = [t.name for t in set(threading.enumerate()) - before if t.is_alive()]
    assert not leftover, f"threads outlived the flight: {leftover}"
    assert rep.outcome == "completed", (rep.outcome, counters)
    t0 = read_flight_log(Path(rep.log_path)).meta["anchor"]["t0_s"]  # autopilot (mock) time
    t, pos, q = _truth(truth_log)
    start = pos[0]
    # the truth log writes the start's exact zeros (repr of a float64): 1e-6 m is only slack
    assert np.allclose(start, 0.0, atol=1e-6), f"the mock starts at its NED origin: {start}"
    rel = pos - start
    hits = []
    for k, wp in enumerate(EXPECTED_NED[heading_deg]):
        d = np.linalg.norm(rel - np.array(wp), axis=1)
        i = int(np.argmin(d))
        assert d[i] < PASS_M, f"ψ={heading_deg}: waypoint {k} {wp}: closest {d[i]:.3f} m {counters}"
        hits.append(t[i])
    assert hits == sorted(hits), f"waypoints passed out of order at {hits}"
    # the route ends at rest on its last point and the bridge holds it there until it hands over
    last = np.array(EXPECTED_NED[heading_deg][-1])
    t_end = t0 + FlightConfig().takeoff_s + route.duration_s + 2.0  # + the ramp's 2 s of lag
    held = (t > t_end + 0.5) & (t < t_end + 1.8)  # the hand-over (land) at t_end + 2
    # 1.3 s of the truth log's 50 Hz rows (TRUTH_RATE_HZ): 65, or 64 if both ends fall on a row
    assert held.sum() >= 64, held.sum()
    assert np.max(np.linalg.norm(rel[held] - last, axis=1)) < PASS_M
    # the heading is held (yaw "hold"): ψ from the truth quaternion, ZYX, by the textbook formula
    w, x, y, z = q[held].T
    psi = np.degrees(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))
    dpsi = (psi - heading_deg + 180.0) % 360.0 - 180.0
    # held to 7e-4° at every start heading (lockstep, the ideal mock): 0.1° is 140 times that.
    # An anchor yaw 2° off holds 1.998° off (planted: the old bound, 2°, passed it)
    assert np.max(np.abs(dpsi)) < 0.1, f"heading drifted: {dpsi.min():.4f}..{dpsi.max():.4f}°"
