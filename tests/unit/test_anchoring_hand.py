"""Anchoring, socket-free: FlightLaw's reference against hand-worked points at several headings.

The rule (README, vt_offboard/flight/law.py): origin at the vehicle, x along its heading, z
up. For a heading ψ (NED, from north, clockwise) a route point (x, y, z) is, relative to the start,

    north = x cos ψ + y sin ψ        east = x sin ψ − y cos ψ        up = z

The quaternions are written by hand (a heading ψ is q = (cos ψ/2, 0, 0, sin ψ/2)); the
e2e twin of this test, tests/e2e/test_anchoring_truth.py, flies it against the mock's truth.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vt_offboard.control import paper_controller
from vt_offboard.flight import FlightConfig, FlightLaw
from vt_offboard.frames import enu_to_ned
from vt_offboard.trajectory import Setpoint

START_NED = np.array([10.0, 20.0, -5.0])  # 10 m north, 20 m east, 5 m up
POINT = (1.0, 2.0, 3.0)  # the route's point: 1 m ahead, 2 m to the left, 3 m up
R2, C30 = math.sqrt(0.5), math.sqrt(3) / 2
# heading (deg) → the point in NED relative to the start (north, east, down), by hand
EXPECTED = {
    0.0: (1.0, -2.0, -3.0),  # ahead = north, left = west
    90.0: (2.0, 1.0, -3.0),  # ahead = east, left = north
    # ahead = south-west, left = south-east: north = −(1 + 2)/√2, east = (2 − 1)/√2
    -135.0: (-3 * R2, R2, -3.0),
    # north = 0.8660 + 2 · 0.5 = 1.8660, east = 0.5 − 2 · 0.8660 = −1.2321
    30.0: (C30 + 1.0, 0.5 - 2 * C30, -3.0),
}


def _q_heading(psi_deg: float) -> np.ndarray:
    h = math.radians(psi_deg) / 2
    return np.array([math.cos(h), 0.0, 0.0, math.sin(h)])


@pytest.mark.parametrize("heading_deg", list(EXPECTED))
def test_reference_at_the_end_of_the_transfer_is_the_hand_worked_point(heading_deg: float) -> None:
    cfg = FlightConfig()
    law = FlightLaw(paper_controller(), Setpoint(POINT), cfg)
    t0 = 100.0
    anchor = law.start(t0, START_NED, _q_heading(heading_deg))
    yaw_enu = math.radians((90.0 - heading_deg + 180.0) % 360.0 - 180.0)  # 225° → −135°
    assert anchor.yaw_enu == pytest.approx(yaw_enu, abs=1e-12)
    start = law.reference(t0)
    np.testing.assert_allclose(enu_to_ned(start.position), START_NED, atol=1e-12)
    ref = law.reference(t0 + cfg.takeoff_s + 1.0)  # after the transfer, on the (held) point
    got = enu_to_ned(ref.position) - START_NED
    np.testing.assert_allclose(got, EXPECTED[heading_deg], atol=1e-12)
    for d in (ref.velocity, ref.acceleration, ref.jerk, ref.snap):
        np.testing.assert_allclose(d, 0.0, atol=1e-12)


def test_anchor_heading_ignores_roll_and_pitch() -> None:
    """A vehicle at heading 30° but rolled 10° (q = q_yaw ⊗ q_roll, Hamilton product by hand):
    the route still points along 30°."""
    c, s = math.cos(math.radians(15)), math.sin(math.radians(15))  # q_yaw(30°)
    cr, sr = math.cos(math.radians(5)), math.sin(math.radians(5))  # q_roll(10°)
    q = np.array([c * cr, c * sr, s * sr, s * cr])  # (c, 0, 0, s) ⊗ (cr, sr, 0, 0)
    law = FlightLaw(paper_controller(), Setpoint(POINT), FlightConfig())
    law.start(0.0, START_NED, q)
    got = enu_to_ned(law.reference(10.0).position) - START_NED
    np.testing.assert_allclose(got, EXPECTED[30.0], atol=1e-12)


def test_local_frame_reads_the_route_in_enu_of_the_local_origin() -> None:
    """frame = local: the route's (x, y, z) is (east, north, up) of the autopilot's origin."""
    law = FlightLaw(paper_controller(), Setpoint(POINT), FlightConfig(frame="local"))
    law.start(0.0, START_NED, _q_heading(30.0))
    got = enu_to_ned(law.reference(10.0).position)
    np.testing.assert_allclose(got, [2.0, 1.0, -3.0], atol=1e-12)  # north 2, east 1, up 3
