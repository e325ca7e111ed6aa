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
    """The tracking error's RMS over the log's rows from ``after_s`` on the route (m).

    The log's ``t_traj_s`` column is the law's own route clock (``t − t0`` rounded to the
    microsecond, ``flight.law.elapsed_s``), which the report selects its rows by: no slack.
    (It was once the plain difference ``now − t0 − takeoff_s``, which for some anchor times t0
    put the route's first row a rounding below 0: 1500 rows against the report's 1501.)"""
    log = read_flight_log(Path(log_path))
    t = log.columns["t_traj_s"]
    p = log.vec("p")
    keep = (t >= after_s) & np.isfinite(p[:, 0])
    return float(np.sqrt(np.mean(np.sum(p[keep] ** 2, axis=1))))


def _V_decreases_once_converged(log_path: str, floor: float, settled: float) -> None:
    """V_x falls over the route to a floor (the ideal mock has no telemetry noise: its floor is
    far under a noisy vehicle's few 1e-3) and stays there: no 2.5 s window of the route doubles
    the one before it above ``floor``, and the second half's median is below ``settled``."""
    log = read_flight_log(Path(log_path))
    t, V = log.columns["t_traj_s"], log.columns["V"]
    edges = np.arange(0.0, t.max() + 1e-9, 2.5)
    means = np.array([np.nanmean(V[(t >= a) & (t < a + 2.5)]) for a in edges[:-1]])
    for a, b in itertools.pairwise(means):
        assert b <= max(2 * a, floor), f"V_x grew: window means {means}"
    settled_at = np.median(means[len(means) // 2 :])
    assert settled_at < settled, f"V_x did not settle: window means {means}"


@pytest.mark.parametrize(
    ("lockstep", "speedup", "rms_max_m", "v_floor", "v_settled"),
    [
        # lockstep: the numbers do not depend on the machine's load (misses == 0 below says
        # every sample was answered). The ideal mock flies the paper route to 9.06 mm RMS;
        # 1.2 cm is 1.3 times that. Planted: the rate command scaled by 0.8 flies 1.80 cm, the
        # thrust by 1.02 1.22 cm; the old 2 cm passed both. V_x's 2.5 s window means: 3.0e-3,
        # 3.6e-3 on the ramp, then 3.3e-4 down to 0.8..1.2e-4: 1e-3 is 8 times the settled
        # floor and below the ramp's
        (True, 4.0, 0.012, 1e-3, 1e-3),
        # free-running in real time, on purpose: the timing path (clock model, staleness) flies
        # too. Unloaded it flies as lockstep does (9.04 mm, V_x settled at 1.4..2.1e-4); the
        # bounds are the load's room, not derived (a loaded machine delays passes: the mock
        # slows, it never jumps, but the samples the bridge answers late cost accuracy)
        (False, 1.0, 0.05, 1e-2, 5e-3),
    ],
    ids=["lockstep", "real-time"],
)
def test_px4_paper_trajectory_tracked_to_2cm(
    tmp_path: Path,
    lockstep: bool,
    speedup: float,
    rms_max_m: float,
    v_floor: float,
    v_settled: float,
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
        # the same rows, summed apart (the report's ‖p‖ as recorded, the log's columns): equal
        # to rounding (~1e-15); one row more or less of ~1100 moves it by ~1e-3 relative
        assert _route_rms(rep.log_path) == pytest.approx(rep.rms_error_m, rel=1e-6)
        _V_decreases_once_converged(rep.log_path, v_floor, v_settled)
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
    # the first row in AUTO.LAND: within a truth row (20 ms) of the hand-over, at the route's
    # height (about 1 m); landed, it reads 0: 0.5 m tells the two apart
    assert -land[0, 1] > 0.5, "not flying when handed over"
    # a .tlog of substance: ~1 kB per cycle (test_exit_paths' file limit says so), 2000 cycles
    # here; 10 kB is a floor for "written", not a measure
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
        # lockstep, the ideal mock: 7.42 mm RMS; 1 cm is 1.35 times that
        assert rep.rms_error_m < 0.01, rep.rms_error_m
    t = read_flight_log(Path(rep.log_path)).columns["t_s"]
    rates = _rates_in_tlog(rep.tlog_path, float(t[-1]) - 10.0, float(t[-1]))
    # a stream of period P (on the mock's whole-millisecond grid, in phase with lockstep) holds
    # 10 s / P of its messages in a 10 s window, one more or less where an end cuts between two:
    # ±0.1 Hz (exactly 100.0 and 10.0 here); 0.15 is that with room for the rounding of the
    # division. A stream left at its default (ATTITUDE 100 Hz, LOCAL_POSITION_NED 30 Hz) or at
    # another rate is ≥ 1 Hz off
    for kind in ("ATTITUDE_QUATERNION", "ODOMETRY"):
        assert rates[kind] == pytest.approx(100.0, abs=0.15), (kind, rates)
    for kind in ("ATTITUDE", "LOCAL_POSITION_NED"):
        assert rates[kind] == pytest.approx(10.0, abs=0.15), (kind, rates)


def test_px4_waypoint_route_tracked(tmp_path: Path) -> None:
    route = WaypointRoute([[0, 0, 1.0], [2.0, 0, 1.5], [2.0, 2.0, 1.0], [0, 0, 1.0]], speed_m_s=0.5)
    with SitlMock(mock_config(4.0)) as mock:
        _, rep = fly(mock, tmp_path, traj=route, duration_s=route.duration_s + 2.0)
        assert rep.outcome == "completed"
        # lockstep, the ideal mock: 11.5 mm RMS (the corners); 1.5 cm is 1.3 times that
        assert rep.rms_error_m < 0.015, rep.rms_error_m
        log = read_flight_log(Path(rep.log_path))
        law = log.columns["action"] == 0  # the law's rows (the hand-over's come after them)
        pos, ref = log.vec("pos")[law], log.vec("p_ref")[law]
        # arrived at the last waypoint: 9.3 mm from it at the last row of the law (lockstep, the
        # ideal mock; the route's 2 s of ramp lag leave it converging); 1.5 cm is 1.6 times that
        final = np.linalg.norm(pos[-1] - ref[-1])
        assert final < 0.015, final


def test_ardupilot_guided_paper_trajectory(tmp_path: Path) -> None:
    with SitlMock(mock_config(4.0, Flavour.ARDUPILOT)) as mock:
        _, rep = fly(mock, tmp_path, duration_s=15.0, fix_guid_options=True)
        assert rep.autopilot == "ardupilot"
        assert rep.outcome == "completed"
        # the ideal mock flies the same vehicle as PX4 here: the same 9.06 mm RMS (lockstep)
        # as the PX4 flight above; 1.2 cm as there
        assert rep.rms_error_m < 0.012, rep.rms_error_m
        assert int(mock.autopilot.params["GUID_OPTIONS"]) & 8
        assert mock.autopilot.mode.name == "LAND"
