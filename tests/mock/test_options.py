"""sitl_mock's optional effects (wind, noise, latency, truth log) and its command line."""

from __future__ import annotations

import csv
import math
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import pytest

from sitl_mock.dynamics import Quadrotor
from sitl_mock.endpoint import MockConfig, NoiseConfig, WindConfig
from sitl_mock.vehicle import VehicleParams
from tests.mock.client import Client
from tests.mock.conftest import make_mock, wait_ready, wait_sim


def test_wind_pushes_through_linear_drag() -> None:
    P = replace(VehicleParams(), linear_drag_n_per_m_s=0.5)
    q = Quadrotor(P)
    q.set_pose((0.0, 0.0, -1e4), (1.0, 0.0, 0.0, 0.0))
    for _ in range(400):
        q.step(0.0025, (0.0, 0.0, 0.0, 0.0), wind_ned=(0.0, 2.0, 0.0))
    s = q.state()
    # dv_e/dt = k (w − v)/m: v_e(t) = w (1 − e^(−k t/m)) after 1 s. RK4 with λh = k dt/m =
    # 1.25e-3 errs by (λh)⁵/120 per step: 400 steps, 1e-14 relative (1.7e-14 seen) plus rounding
    assert s.velocity_ned[1] == pytest.approx(2.0 * (1 - math.exp(-0.5 * 1.0)), rel=1e-12)


def test_wind_without_drag_is_refused() -> None:
    with pytest.raises(ValueError, match="linear drag"):
        MockConfig.ideal(wind=WindConfig(mean_ned=(1.0, 0.0, 0.0)))  # the ideal vehicle: no drag
    MockConfig(wind=WindConfig(mean_ned=(1.0, 0.0, 0.0)))  # SIH's drag: wind acts


def test_sensor_noise_reaches_the_telemetry_not_the_physics() -> None:
    with make_mock(noise=NoiseConfig(position_m=0.05)) as mock:
        c = Client(mock.address)
        try:
            wait_ready(mock)
            t0 = time.monotonic()
            wait_sim(mock, 4.0)
            msgs = c.of_type("LOCAL_POSITION_NED", since=t0)
            # white noise, drawn per axis, on a still vehicle: the three axes pooled, each about
            # its own mean
            dev2, n = 0.0, 0
            for axis in ("x", "y", "z"):
                xs = [getattr(m, axis) for m in msgs]
                mean = sum(xs) / len(xs)
                dev2 += sum((x - mean) ** 2 for x in xs)
                n += len(xs)
            dof = n - 3
            sd = math.sqrt(dev2 / dof)
            # The sample std of normals with dof degrees of freedom has relative σ 1/√(2 dof);
            # 4σ of it: 0.15 for 3 × ~120 samples (30 Hz over 4 s). (The 1 s of z alone this
            # used, 29 samples, had 4σ = 0.53: its rel 0.35 was 2.6σ.) A σ off by √2 fails.
            assert sd == pytest.approx(0.05, rel=4 / math.sqrt(2 * dof))
            assert mock.truth().position_ned == (0.0, 0.0, 0.0)
        finally:
            c.close()


def test_latency_delays_the_telemetry() -> None:
    with make_mock(latency_s=0.2) as mock:
        c = Client(mock.address)
        try:
            wait_ready(mock)
            c.conn.mav.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
            c.conn.mav.command_long_send(1, 1, 22, 0, 0, 0, 0, 0, 0, 0, 5.0)  # takeoff to 5 m
            wait_sim(mock, 1.2)  # climbing at ~2 m/s
            with mock.lock:  # the truth's height and climb at one simulated instant
                truth, t_now = mock.truth(), mock.sim_time_s
            truth_z, climb = truth.position_ned[2], -truth.velocity_ned[2]
            lp = c.wait_for(
                "LOCAL_POSITION_NED", lambda m: m.time_boot_ms / 1000 >= t_now - 0.01, timeout=2
            )
            reported = lp.z - mock.config.local_origin_offset_ned[2]
            assert climb > 0.5  # the precondition: climbing (2.9 m/s), not yet holding
            # reported − truth_z = the climb over [t_lp − 0.2, t_now], t_lp ∈ [t_now − 0.01,
            # t_now + 0.025) (the first sample stamped from t_now − 0.01 of the 30 Hz stream,
            # 30 or 35 ms apart on the 5 ms grain):
            # a window of 0.175–0.21 s, ×0.875–1.05. The take-off is past its 3.3 m/s peak here
            # (1.0–1.4 s in), slowing toward the hold: the window's mean climb exceeds the climb
            # at t_now by 0–12 % (in-process): ratios 0.875–1.18. rel 0.25 keeps a latency of
            # 0.1 s or 0.3 s out (was 0.5, with the climb read later on the client's clock:
            # a loaded client saw it slow further, and half the latency passed).
            assert reported - truth_z == pytest.approx(0.2 * climb, rel=0.25), (
                "reported lags by 0.2 s"
            )
        finally:
            c.close()


def test_truth_log_is_written(tmp_path: Path) -> None:
    path = tmp_path / "truth.csv"
    with make_mock(truth_log=path) as mock:
        wait_sim(mock, 1.0)
    with path.open() as fh:
        rows = list(csv.reader(fh))
    assert rows[0][:4] == ["t_s", "x_ned", "y_ned", "z_ned"]
    # the header and a row every 8th step (50 Hz) over ≥ 1 s of simulated time (51–52 seen)
    assert len(rows) >= 1 + 50


def test_cli_help_and_a_short_run(tmp_path: Path) -> None:
    out = subprocess.run(
        [sys.executable, "-m", "sitl_mock.cli", "--help"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    for opt in (
        "--autopilot",
        "--speedup",
        "--bind",
        "--target",
        "--wind",
        "--noise",
        "--truth-log",
    ):
        assert opt in out
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "sitl_mock.cli",
            "--bind",
            "127.0.0.1:0",
            "--no-target",
            "--duration",
            "0.5",
        ],
        capture_output=True,
        text=True,
        timeout=20,
        check=False,
    )
    assert run.returncode == 0
    assert "sitl-mock (px4)" in run.stdout
    bad = subprocess.run(
        [sys.executable, "-m", "sitl_mock.cli", "--speedup", "-1"],
        capture_output=True,
        text=True,
        timeout=20,
        check=False,
    )
    assert bad.returncode == 2
    assert "speedup" in bad.stderr
