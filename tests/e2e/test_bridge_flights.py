"""The bridge flies sitl_mock end to end over UDP: take-off, tracking, hand-over to land."""

from __future__ import annotations

import itertools
import time
from pathlib import Path

import numpy as np
import pytest

from sitl_mock.mock import SitlMock
from sitl_mock.modes import Flavour
from tests.e2e.conftest import fly, fly_counting_misses, mock_config
from vt_offboard.flightlog import read_flight_log
from vt_offboard.trajectory import WaypointRoute, circle

pytestmark = pytest.mark.e2e


def _until_sim(mock: SitlMock, t_s: float, timeout_s: float = 30.0) -> None:
    """Wait until the mock's simulated clock reaches ``t_s`` (a wall-clock deadline guards it)."""
    end = time.monotonic() + timeout_s
    while mock.sim_time_s < t_s:
        assert time.monotonic() < end, f"the mock's clock did not reach {t_s:.2f} s"
        time.sleep(0.002)


def _route_rms(log_path: str, after_s: float = 0.0) -> float:
    log = read_flight_log(Path(log_path))
    t = log.columns["t_traj_s"]
    p = log.vec("p")
    keep = (t >= after_s) & np.isfinite(p[:, 0])
    return float(np.sqrt(np.mean(np.sum(p[keep] ** 2, axis=1))))


def _V_decreases_once_converged(log_path: str) -> None:
    """V_x falls over the route to the floor set by telemetry noise and rate-loop lag
    (½ v_ω ‖e_ω‖² with ‖e_ω‖ of a few 0.01 rad/s: a few 1e-3), and stays there: no window of the
    route doubles the one before it above that floor, and the second half sits on the floor."""
    log = read_flight_log(Path(log_path))
    t, V = log.columns["t_traj_s"], log.columns["V"]
    edges = np.arange(0.0, t.max() + 1e-9, 2.5)
    means = np.array([np.nanmean(V[(t >= a) & (t < a + 2.5)]) for a in edges[:-1]])
    floor = 1e-2
    for a, b in itertools.pairwise(means):
        assert b <= max(2 * a, floor), f"V_x grew: window means {means}"
    assert np.median(means[len(means) // 2 :]) < 5e-3, f"V_x did not settle: window means {means}"


@pytest.mark.parametrize(
    ("lockstep", "speedup", "rms_max_m"),
    [
        (True, 4.0, 0.02),  # lockstep: the number does not depend on the machine's load
        # free-running in real time, on purpose: the timing path (clock model, staleness) flies
        # too; its bound leaves room for a loaded machine (the mock slows, it never jumps)
        (False, 1.0, 0.05),
    ],
    ids=["lockstep", "real-time"],
)
def test_px4_paper_trajectory_tracked_to_2cm(
    tmp_path: Path, lockstep: bool, speedup: float, rms_max_m: float
) -> None:
    truth_csv = tmp_path / "truth.csv"
    with SitlMock(mock_config(speedup, lockstep=lockstep, truth_log=truth_csv)) as mock:
        _, rep, misses = fly_counting_misses(mock, tmp_path, duration_s=15.0)
        assert rep.outcome == "completed"
        assert rep.fallback_cycles == 0
        assert rep.rms_error_m < rms_max_m, f"RMS {rep.rms_error_m * 100:.2f} cm"
        if lockstep:
            assert misses == 0  # every sample answered until the hand-over
            assert mock.endpoint.counters["lockstep_answers"] >= rep.cycles
        assert _route_rms(rep.log_path) == pytest.approx(rep.rms_error_m, rel=1e-6)
        _V_decreases_once_converged(rep.log_path)
        # the hand-over is confirmed by the mock's ACK, within a millisecond on loopback: let
        # the truth log (a row every 20 ms of the mock's time) record the mode it took
        _until_sim(mock, mock.sim_time_s + 0.1)
    # the mock's truth log (its columns: t_s, NED position, …, custom_mode): the hand-over to
    # AUTO.LAND (PX4 main mode 4, sub mode 6: custom_mode (4 << 16) | (6 << 24)) came while the
    # vehicle was still flying near the route's 1 m (afterwards it lands, disarms, and PX4
    # switches to AUTO.LOITER: reading the mode later would race with that)
    truth = np.loadtxt(truth_csv, delimiter=",", skiprows=1, usecols=(0, 3, 15))
    land = truth[truth[:, 2] == (4 << 16) | (6 << 24)]
    assert len(land) > 0, "never handed over to AUTO.LAND"
    assert -land[0, 1] > 0.5, "not flying when handed over"
    assert Path(rep.tlog_path).stat().st_size > 10_000


def _rates_in_tlog(tlog: str, t0_s: float, t1_s: float) -> dict[str, float]:
    """Messages per second of the autopilot's time in ``[t0_s, t1_s)``, by kind, as the
    bridge's .tlog recorded them arriving (pymavlink reads it)."""
    from pymavlink import mavutil

    counts: dict[str, int] = {}
    mlog = mavutil.mavlink_connection(tlog)
    try:
        while (m := mlog.recv_match()) is not None:
            if m.get_srcSystem() != 1:
                continue
            t = getattr(m, "time_boot_ms", None)
            t_s = t * 1e-3 if t is not None else getattr(m, "time_usec", -1) * 1e-6
            if t0_s <= t_s < t1_s:
                counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
    finally:
        mlog.close()
    return {k: v / (t1_s - t0_s) for k, v in counts.items()}


def test_px4_circle_tracked_with_redundant_streams_slowed(tmp_path: Path) -> None:
    """The bridge flies on ATTITUDE_QUATERNION and ODOMETRY at 100 Hz and slows ATTITUDE and
    LOCAL_POSITION_NED, which repeat them, to 10 Hz (``Telemetry.redundant_streams``): the
    tracking is unchanged, and the mock's streams as they arrived say so."""
    with SitlMock(mock_config(4.0, initial_yaw_deg=-75.0)) as mock:
        _, rep = fly(mock, tmp_path, traj=circle(radius_m=1.5, period_s=10.0), duration_s=15.0)
        assert rep.outcome == "completed"
        assert rep.rms_error_m < 0.02
    t = read_flight_log(Path(rep.log_path)).columns["t_s"]
    rates = _rates_in_tlog(rep.tlog_path, float(t[-1]) - 10.0, float(t[-1]))
    for kind in ("ATTITUDE_QUATERNION", "ODOMETRY"):
        assert rates[kind] == pytest.approx(100.0, abs=1.0), (kind, rates)
    for kind in ("ATTITUDE", "LOCAL_POSITION_NED"):
        assert rates[kind] == pytest.approx(10.0, abs=1.0), (kind, rates)


def test_px4_waypoint_route_tracked(tmp_path: Path) -> None:
    route = WaypointRoute([[0, 0, 1.0], [2.0, 0, 1.5], [2.0, 2.0, 1.0], [0, 0, 1.0]], speed_m_s=0.5)
    with SitlMock(mock_config(4.0)) as mock:
        _, rep = fly(mock, tmp_path, traj=route, duration_s=route.duration_s + 2.0)
        assert rep.outcome == "completed"
        assert rep.rms_error_m < 0.02
        log = read_flight_log(Path(rep.log_path))
        law = log.columns["action"] == 0  # the law's rows (the hand-over's come after them)
        pos, ref = log.vec("pos")[law], log.vec("p_ref")[law]
        assert np.linalg.norm(pos[-1] - ref[-1]) < 0.03  # arrived at the last waypoint


def test_ardupilot_guided_paper_trajectory(tmp_path: Path) -> None:
    with SitlMock(mock_config(4.0, Flavour.ARDUPILOT)) as mock:
        _, rep = fly(mock, tmp_path, duration_s=15.0, fix_guid_options=True)
        assert rep.autopilot == "ardupilot"
        assert rep.outcome == "completed"
        assert rep.rms_error_m < 0.02
        assert int(mock.autopilot.params["GUID_OPTIONS"]) & 8
        assert mock.autopilot.mode.name == "LAND"
