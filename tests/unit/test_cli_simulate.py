"""`vt-offboard simulate`: the file it writes, its columns and its errors."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vt_offboard.cli import RUN_COLUMNS, main

EXPECTED = (
    "t,p_x,p_y,p_z,v_x,v_y,v_z,n_x,n_y,n_z,omega_x,omega_y,omega_z,T,tau_x,tau_y,tau_z,V,W,xi"
)


def test_simulate_writes_run_csv_and_plots(tmp_path: Path) -> None:
    rc = main(["simulate", "--scenario", "paper", "--duration", "2", "--out", str(tmp_path)])
    assert rc == 0
    with (tmp_path / "run.csv").open() as fh:
        rows = list(csv.reader(fh))
    assert ",".join(rows[0]) == EXPECTED == ",".join(RUN_COLUMNS)
    data = np.array(rows[1:], dtype=float)
    assert data.shape == (201, 20)
    assert data[0, 0] == 0.0 and data[-1, 0] == pytest.approx(2.0)
    np.testing.assert_allclose(data[0, 1:13], [0, 0, -1, -2, 0, 0, 0, 0, 1, 0, 0, 0], atol=1e-15)
    assert data[0, 13] == pytest.approx(10.033607, abs=1e-6)
    assert data[0, 17] == pytest.approx(112.768442, abs=1e-6)
    for name in ("fig2.png", "lyapunov.png", "summary.json"):
        assert (tmp_path / name).stat().st_size > 1000 or name == "summary.json"


def test_simulate_rejects_bad_gains_with_exit_code_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rc = main(["simulate", "--gains-z", "5,5,1,1", "--out", str(tmp_path), "--no-plots"])
    assert rc == 2
    assert "assumption (9)" in capsys.readouterr().err


def test_simulate_waypoints_needs_a_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rc = main(["simulate", "--trajectory", "waypoints", "--out", str(tmp_path), "--no-plots"])
    assert rc == 2
    assert "waypoint file" in capsys.readouterr().err


def test_simulate_waypoint_file(tmp_path: Path) -> None:
    wp = tmp_path / "route.txt"
    wp.write_text("# x y z\n0.5 -0.25 2\n1, 0, 1\n1 1 1\n")
    rc = main(
        [
            "simulate",
            "--trajectory",
            "waypoints",
            "--waypoints",
            str(wp),
            "--duration",
            "3",
            "--out",
            str(tmp_path),
            "--no-plots",
        ]
    )
    assert rc == 0
    data = np.loadtxt(tmp_path / "run.csv", delimiter=",", skiprows=1)
    # start at the origin, at rest, level; the route starts at rest on its first waypoint:
    # p(0) = −(0.5, −0.25, 2), v(0) = 0; T^cl(0) = 9.81 − u_z = 9.81 + 0.5 σ(2; 0.5)
    #   = 9.81 + 0.5 · 1/√4.25 = 9.81 + 0.2425356 = 10.0525356
    np.testing.assert_allclose(data[0, 1:7], [-0.5, 0.25, -2.0, 0, 0, 0], atol=1e-12)
    assert data[0, 13] == pytest.approx(10.0525356, abs=1e-7)
    assert data[-1, 0] == pytest.approx(3.0)


def test_help_explains_the_options() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "vt_offboard.cli", "simulate", "--help"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    for opt in (
        "--gains-xy",
        "--lyapunov",
        "--eps",
        "--initial-position",
        "--trajectory",
        "--duration",
    ):
        assert opt in out
