"""End to end against the real PX4 v1.16 SIH: ``vt-offboard fly`` (its Bridge, in a subprocess,
over UDP) flies four routes, each on a fresh PX4 instance; the verdict comes from PX4's own ULog.

Skipped, with the reason, where ``../shared/peers/px4-sitl`` is absent. PX4 runs at 2× real
time, one flight after the other (instances 0–2, each in its own working directory, stopped by
its pid), PX4 and the bridge at nice −10 where permitted: about 2 min on 2 cores. Two at once
took 1.2 min but doubled the load, and a loaded 2-core machine stalls the control loop, which
the bridge rightly treats as a fault.

Guards (against PX4's estimate, ``vehicle_local_position``, over each route's window), with
margin over what the law flies (README, "Flying PX4 SITL"): hover < 15 cm, the paper's route from
the ground < 20 cm, the waypoint route < 20 cm, the figure-eight (≥ 1.5 m/s) < 25 cm; true tilt
(``vehicle_attitude_groundtruth``) < 35° throughout; the hover-thrust estimate within 2 % of
SIH's physical hover thrust ``SIH_MASS g / (4 SIH_T_MAX)``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from pyulog import ULog

from tests.px4.flights import Figures, Flight, Route, fly_ours, routes, ulog_figures
from tests.px4.sitl import px4_missing_reason, start_px4

pytestmark = [
    pytest.mark.px4,
    pytest.mark.skipif(px4_missing_reason() is not None, reason=str(px4_missing_reason())),
]

SPEED = 2.0
#: PX4 and the bridge are real-time processes that cannot run in lockstep: where permitted they
#: run at nice −10, so that other jobs on a shared machine do not stall them (tests/px4/sitl.py)
NICE = -10
#: SIH's defaults (SIH_MASS 1 kg, 4 rotors of SIH_T_MAX 5 N), PX4's gravity
PHYSICAL_HOVER = 1.0 * 9.80665 / (4 * 5.0)
#: about twice what the law flies here (7–11 cm in bench_px4.py): the issue's 25 / 35 / 50 cm,
#: tightened as the law earned it, with room for EKF2's run-to-run spread
GUARD_M = {"hover": 0.15, "paper": 0.20, "waypoints": 0.20, "lissajous": 0.25}


def _fly(route: Route, workdir: Path, instance: int) -> Flight | str:
    """One flight on a fresh PX4, never flown again: a flight that ends on a stall or a lost
    link is what a user would see, and fails the test (its logs are kept in ``workdir``)."""
    wd = workdir / route.name
    wd.mkdir(parents=True, exist_ok=True)
    try:
        with start_px4(wd, instance=instance, speed=SPEED, tries=3, nice=NICE) as px4:
            return fly_ours(px4, route, wd, nice=NICE)
    except (RuntimeError, OSError) as exc:
        return f"{route.name}: {exc} (logs in {wd})"


@pytest.fixture(scope="module")
def flights(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Flight | str]:
    """All four routes, one after the other, each on a fresh PX4 instance."""
    workdir = tmp_path_factory.mktemp("px4")
    return {name: _fly(route, workdir, 0) for name, route in routes(workdir).items()}


def _figures(flights: dict[str, Flight | str], name: str) -> tuple[Flight, Figures]:
    f = flights[name]
    if isinstance(f, str):
        pytest.fail(f"the {name} flight did not complete: {f}")
    return f, ulog_figures(f)


@pytest.mark.parametrize("name", ["hover", "paper", "waypoints", "lissajous"])
def test_px4_flight_tracks_within_its_guard_and_the_tilt_cone(
    flights: dict[str, Flight | str], name: str
) -> None:
    flight, fig = _figures(flights, name)
    print(
        f"{name}: RMS {fig.rms_estimate_m * 100:.1f} cm vs PX4's estimate, "
        f"{fig.rms_truth_m * 100:.1f} cm vs truth, max tilt {fig.max_tilt_deg:.1f}°"
    )
    assert flight.report["outcome"] == "completed", flight.report
    assert fig.samples > 100, "too few estimate samples in the window"
    assert fig.rms_estimate_m < GUARD_M[name], (
        f"{name}: RMS {fig.rms_estimate_m * 100:.1f} cm against PX4's estimate "
        f"(guard {GUARD_M[name] * 100:.0f} cm)"
    )
    assert fig.max_tilt_deg < 35.0, f"{name}: true tilt reached {fig.max_tilt_deg:.1f}°"


def test_px4_hover_thrust_estimate_converges_to_the_physical_hover(
    flights: dict[str, Flight | str],
) -> None:
    """MPC_THR_HOVER says 0.5; the estimate must end within 2 % of SIH's m g / (4 T_max)."""
    flight, _ = _figures(flights, "hover")
    hover = float(flight.report["hover_thrust"])
    assert hover == pytest.approx(PHYSICAL_HOVER, rel=0.02), (
        f"hover thrust estimate {hover:.4f}, physical {PHYSICAL_HOVER:.4f}"
    )


def test_px4_figure_eight_is_flown_at_speed(flights: dict[str, Flight | str]) -> None:
    """The vehicle itself (SIH's truth) reached ≥ 1.5 m/s on the figure-eight."""
    flight, _ = _figures(flights, "lissajous")
    u = ULog(str(flight.ulog))
    gt = next(d.data for d in u.data_list if d.name == "vehicle_local_position_groundtruth")
    speed = np.hypot(gt["vx"], gt["vy"])
    assert float(speed.max()) >= 1.5, f"peak true speed {speed.max():.2f} m/s"


def test_px4_paper_route_starts_from_the_ground(flights: dict[str, Flight | str]) -> None:
    """The paper's route was flown from the ground: at arming PX4 saw the vehicle landed, and
    the estimate then climbed by the route's 1 m."""
    flight, _ = _figures(flights, "paper")
    u = ULog(str(flight.ulog))
    land = next(d.data for d in u.data_list if d.name == "vehicle_land_detected")
    armed = next(d.data for d in u.data_list if d.name == "actuator_armed")
    t_arm = armed["timestamp"][np.argmax(armed["armed"] > 0)]
    before = land["timestamp"] <= t_arm
    assert bool(land["landed"][before][-1]), "not landed at arming"
    est = next(d.data for d in u.data_list if d.name == "vehicle_local_position")
    z0 = float(est["z"][np.searchsorted(est["timestamp"], t_arm)])
    on_route = (est["timestamp"] > t_arm + 15e6) & (est["timestamp"] < t_arm + 28e6)
    climb = z0 - float(np.median(est["z"][on_route]))
    assert climb == pytest.approx(1.0, abs=0.3), f"climbed {climb:.2f} m"
