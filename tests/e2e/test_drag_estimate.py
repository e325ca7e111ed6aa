"""The drag estimate closes the loop (issue 23, item 3): the ``flight`` preset's extensions fly a
vehicle whose drag is not PX4 SIH's, on the mock in lockstep (its numbers do not depend on the
machine's load, but for an answer a machine so loaded that it took over a second lets the mock
count as missed: at a load average of 10 on 2 cores one was, and the verdict's margin holds).

The mock's vehicle is the SIH-like one (estimator errors, PX4's rate loop, the motor lag) with a
linear drag of 0.3 N per m/s on 1 kg, a third of the 1 /s the preset feeds forward. With the
drag fixed at 1 /s the observer must take the rest, ``0.7 ṗ`` (1.1 m/s² at the paper route's
1.57 m/s), at the route's own frequency, which it follows with ~50° of lag; with the drag
estimated from the IMU (``drag_max``) the feed-forward is the vehicle's own and the observer is
left a nearly constant remainder.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from sitl_mock.mock import SitlMock
from sitl_mock.vehicle import VehicleParams
from tests.e2e.conftest import flight_bridge, flight_preset_controller, mock_config
from vt_offboard.control.presets import EXTENSIONS
from vt_offboard.flight import FlightConfig
from vt_offboard.flightlog import read_flight_log
from vt_offboard.trajectory import paper_trajectory

pytestmark = pytest.mark.e2e

KD_TRUE = 0.3  # 1/s: 0.3 N per m/s on 1 kg
PRESET = EXTENSIONS["flight"]


def _fly(tmp: Path, drag_per_mass: float, drag_max: float) -> tuple[float, float, np.ndarray]:
    """The paper's route for 20 s with the preset's observer: RMS on its last 10 s (m), the
    drag in use at the end (1/s), and the logged k_d column over the route."""
    vehicle = replace(VehicleParams(), linear_drag_n_per_m_s=KD_TRUE)
    flight = FlightConfig(
        drag_per_mass=drag_per_mass, drag_max=drag_max, disturbance_bw=PRESET["disturbance_bw"]
    )
    with SitlMock(mock_config(4.0, ideal=False, vehicle=vehicle)) as mock:
        # the flight preset's gains (the e2e helper's default is the paper's, for the ideal mock)
        rep = flight_bridge(
            mock,
            tmp,
            paper_trajectory(),
            flight_preset_controller(),
            duration_s=20.0,
            flight=flight,
            lockstep=True,
        ).run()
        assert rep.outcome == "completed", rep.reason
        assert rep.fallback_cycles == 0
    log = read_flight_log(Path(rep.log_path))
    t, p = log.columns["t_traj_s"], log.vec("p")
    late = (t >= 10.0) & np.isfinite(p[:, 0])
    rms = float(np.sqrt(np.mean(np.sum(p[late] ** 2, axis=1))))
    k_d = log.columns["k_d"]
    return rms, rep.drag_per_mass, k_d[(t >= 0) & np.isfinite(k_d)]  # (NaN: no law that cycle)


def test_the_estimated_drag_tracks_a_vehicle_the_preset_does_not_know(tmp_path: Path) -> None:
    """Fixed at PX4 SIH's 1 /s (the preset's until the estimate) against the preset's estimate:
    the estimate ends within 0.03 /s of the vehicle's 0.3 (the mock's estimator errors bias a
    regression on its velocity a little), never leaves its bounds, and the route's error is at
    most half the fixed drag's (the measured figures are printed)."""
    fixed_rms, fixed_kd, fixed_col = _fly(tmp_path / "fixed", 1.0, 0.0)
    est_rms, est_kd, est_col = _fly(
        tmp_path / "estimated", PRESET["drag_per_mass"], PRESET["drag_max"]
    )
    print(
        f"paper route, last 10 s: drag fixed at 1 /s {fixed_rms * 100:.1f} cm; estimated "
        f"{est_rms * 100:.1f} cm (k_d {est_kd:.3f} /s; the vehicle's {KD_TRUE})"
    )
    assert fixed_kd == 1.0 and np.all(fixed_col == 1.0)  # off: the setting, untouched
    # lockstep, the mock's seeded estimator errors (restarted at engagement: the same on any
    # machine): k_d ends at 0.297 /s. 0.03 /s (10 % of the vehicle's) is 10 times that bias; a
    # regression off by a factor (the mass, the thrust model's scale) or left at its start is
    # ≥ 0.1 /s off
    assert est_kd == pytest.approx(KD_TRUE, abs=0.03)
    assert np.all((est_col >= 0.0) & (est_col <= PRESET["drag_max"]))  # the clamp, exactly
    # issue 23's goal for the route (ours ≤ half): 12.1 against 34.8 cm here (0.35)
    assert est_rms <= 0.5 * fixed_rms
