"""The mock autopilot flies its own modes on the estimate, as PX4 flies them on EKF2's."""

from __future__ import annotations

import pytest

from sitl_mock.autopilot import Autopilot
from sitl_mock.dynamics import BodyState
from sitl_mock.vehicle import VehicleParams

DT = 0.0025


def _run(ap: Autopilot, seconds: float) -> None:
    for _ in range(round(seconds / DT)):
        ap.step(DT)


def test_hold_holds_the_estimate_so_an_estimate_error_moves_the_truth() -> None:
    offset_north_m = [0.0]

    def estimate(truth: BodyState) -> BodyState:
        p = truth.position_ned
        return truth._replace(position_ned=(p[0] + offset_north_m[0], p[1], p[2]))

    ap = Autopilot(VehicleParams(), estimate=estimate)
    _run(ap, 1.2)  # the simulated EKF start-up
    assert ap.arm(True) == 0
    assert ap.takeoff(3.0) == 0
    _run(ap, 12.0)  # up, and Hold at the point captured from the estimate (= the truth so far)
    assert ap.mode.name == "AUTO.LOITER"
    north0 = ap.state.position_ned[0]
    # nothing has pushed north yet (a vertical take-off, no wind, the estimate = the truth):
    # 0 up to rounding
    assert north0 == pytest.approx(0.0, abs=1e-9)
    offset_north_m[0] = 0.5  # the estimate jumps 0.5 m north of the truth
    _run(ap, 12.0)
    # the hold brings the estimate back to the hold point: the truth ends 0.5 m south. The
    # cascade (position P 0.95, velocity PI 1.8 / 0.4) overshoots the 0.5 m step by 5 % and
    # settles slowly: 6.4 mm left after 12 s (deterministic: no noise in this run). 0.02 m,
    # 4 % of the step, is 3× that; a hold on the truth instead would be 0.5 m off.
    assert ap.state.position_ned[0] == pytest.approx(north0 - 0.5, abs=0.02)
    # (the estimate is the truth + 0.5 m here: the same check seen from the estimate)
    assert estimate(ap.state).position_ned[0] == pytest.approx(north0, abs=0.02)


def test_without_an_estimate_the_truth_is_flown() -> None:
    ap = Autopilot(VehicleParams())
    _run(ap, 1.2)
    assert ap.arm(True) == 0
    assert ap.takeoff(3.0) == 0
    _run(ap, 12.0)
    # Takeoff hands over to Hold within 0.1 m of the altitude (Autopilot._control: −z ≥
    # alt − 0.1), and Hold keeps the take-off's point, as PX4's Loiter does: 2.99974 m after
    # 12 s (the cascade's slowest pole, 0.46 /s, leaves 0.26 mm of the last 0.1 m). 5 mm is
    # 20× that; a Hold at the height it was caught at (2.90 m) fails by 20×.
    assert -ap.state.position_ned[2] == pytest.approx(3.0, abs=0.005)
