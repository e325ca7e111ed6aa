"""Flights with every core busy: lockstep numbers do not move, the free-running demo holds.

A CPU hog per core, at normal priority (an ordinary busy laptop; each hog stops by itself after
its deadline), then:
- the same lockstep flight, quiet and loaded: identical numbers (the flight log's tracking error
  and the mock's ground truth, to 1e-9), zero lockstep misses;
- the README's main command free-running, ``vt-offboard demo --no-lockstep`` (the mock in its
  own process at 2× real time; the ideal vehicle under the paper's gains, so that the figure is
  about time; the demo's default, lockstep, is load-proof by construction):
  it completes, lands, keeps RMS < 5 cm and falls back never. The mock slows its
  clock when it cannot keep up (its real-time factor is printed) instead of skipping ahead.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from sitl_mock.mock import SitlMock
from tests.e2e.conftest import fly_counting_misses, mock_config
from vt_offboard.flightlog import read_flight_log

pytestmark = [pytest.mark.e2e, pytest.mark.load]

HOG = "import time\nend = time.monotonic() + {s}\nwhile time.monotonic() < end:\n    pass\n"


@pytest.fixture
def cpu_hog() -> Iterator[int]:
    """One busy process per core for at most 10 minutes; killed when the test ends."""
    n = os.cpu_count() or 2
    procs = [subprocess.Popen([sys.executable, "-c", HOG.format(s=600)]) for _ in range(n)]
    try:
        yield n
    finally:
        for p in procs:
            p.kill()
        for p in procs:
            p.wait(10)


def _lockstep_flight(tmp: Path) -> tuple[np.ndarray, np.ndarray, float, int, int]:
    """One lockstep flight: the logged tracking error, and the mock's ground truth (its truth
    log, NED, as time since the flight's start and position) up to the hand-over to land."""
    tmp.mkdir()
    truth_csv = tmp / "truth.csv"
    with SitlMock(mock_config(4.0, lockstep=True, truth_log=truth_csv)) as mock:
        _, rep, misses = fly_counting_misses(mock, tmp, duration_s=6.0)
    assert rep.outcome == "completed", rep.reason
    log = read_flight_log(Path(rep.log_path))
    t0, t_end = log.meta["anchor"]["t0_s"], float(log.columns["t_s"][-1])
    truth = np.loadtxt(truth_csv, delimiter=",", skiprows=1, usecols=(0, 1, 2, 3))
    # half a truth period (20 ms) of slack: the stamps are decimal text, t0 and t_end binary
    # floats of milliseconds, and an exact comparison at a boundary is a coin toss
    flown = truth[(truth[:, 0] >= t0 - 0.005) & (truth[:, 0] <= t_end + 0.005)]
    flown[:, 0] -= t0
    return log.vec("p"), flown, rep.rms_error_m, rep.fallback_cycles, misses


def test_lockstep_flight_gives_identical_numbers_quiet_and_loaded(
    tmp_path: Path, request: pytest.FixtureRequest
) -> None:
    p_quiet, truth_quiet, rms_quiet, fb_quiet, miss_quiet = _lockstep_flight(tmp_path / "quiet")
    request.getfixturevalue("cpu_hog")
    p_load, truth_load, rms_load, fb_load, miss_load = _lockstep_flight(tmp_path / "loaded")
    assert miss_quiet == miss_load == 0
    assert fb_quiet == fb_load == 0
    assert p_quiet.shape == p_load.shape
    np.testing.assert_allclose(p_load, p_quiet, rtol=0, atol=1e-9)
    # the truth flew: metres from the start, not a vehicle sitting on the ground
    assert truth_quiet.shape[0] > 400
    assert np.ptp(truth_quiet[:, 1:], axis=0).max() > 0.5
    assert truth_load.shape == truth_quiet.shape
    np.testing.assert_allclose(truth_load, truth_quiet, rtol=0, atol=1e-9)
    assert rms_load == pytest.approx(rms_quiet, abs=1e-9)
    assert rms_quiet < 0.02


def test_free_running_demo_under_load_lands_and_tracks(tmp_path: Path, cpu_hog: int) -> None:
    out = tmp_path / "demo"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "vt_offboard.cli",
            "demo",
            "--no-lockstep",
            "--out",
            str(out),
            "--duration",
            "10",
            # the ideal vehicle under the paper's gains: the mock's PX4 SIH vehicle has its own
            # figures (drag, EKF-like errors); this checks time, not the vehicle model
            "--mock-vehicle",
            "ideal",
            "--preset",
            "paper",
        ],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    text = r.stdout + r.stderr
    assert r.returncode == 0, text[-3000:]
    assert "flight completed" in text
    m = re.search(r"fallback cycles (\d+)", text)
    assert m and int(m.group(1)) == 0, text[-2000:]
    rms = re.search(r"tracking error RMS on the route ([0-9.]+) cm", text)
    assert rms and float(rms.group(1)) < 5.0, text[-2000:]
    assert re.search(r"mock: [0-9.]+x real time", text), text[-2000:]
    log = read_flight_log(out / "flight.npz")
    assert log.meta["report"]["outcome"] == "completed"
