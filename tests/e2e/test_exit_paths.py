"""Every way out of a flight hands the vehicle over (land, or hold) — checked on the mock.

Normal end, Ctrl-C and a supervisor abort have their tests in test_bridge_flights.py and
test_bridge_faults.py; here: SIGTERM and SIGHUP of the ``fly`` process, an exception inside
the loop (a bug), the in-flight guards, and the pre-flight route check that refuses before
anything moves.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from sitl_mock.mock import SitlMock
from tests.e2e.conftest import fly, mock_config
from vt_offboard.cli import main
from vt_offboard.errors import FlightAborted
from vt_offboard.flight import FlightConfig, FlightLaw
from vt_offboard.supervisor import SafetyLimits
from vt_offboard.trajectory import Setpoint

pytestmark = pytest.mark.e2e


def _wait_for(cond: Any, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if cond():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}")


def _fly_argv(mock: SitlMock, log_dir: Path, duration_s: float) -> list[str]:
    """``vt-offboard fly`` of a hover in lockstep against ``mock``, logging to ``log_dir``."""
    host, port = mock.address
    return [
        sys.executable,
        "-m",
        "vt_offboard.cli",
        "fly",
        "--connect",
        f"udpout:{host}:{port}",
        "--arm",
        "--trajectory",
        "hover",
        "--duration",
        f"{duration_s:g}",
        "--log",
        str(log_dir),
        "--lockstep",
        # these tests read the mock's mode when fly has exited: no plots after the hand-over
        # (seconds on a loaded machine, while the mock lands, disarms and goes to AUTO.LOITER)
        "--no-plots",
    ]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP], ids=["SIGTERM", "SIGHUP"])
def test_a_signal_mid_flight_lands_first_then_exits_0(tmp_path: Path, sig: signal.Signals) -> None:
    with SitlMock(mock_config(2.0)) as mock:  # lockstep: the outcome cannot hang on the load
        proc = subprocess.Popen(
            _fly_argv(mock, tmp_path / "log", 60.0),
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        out = ""
        try:
            _wait_for(  # flying: armed, and half-way up to the hover's 1 m
                lambda: (
                    proc.poll() is not None
                    or (mock.autopilot.armed and -mock.truth().position_ned[2] > 0.5)
                ),
                60,
                "the vehicle to be flying",
            )
            assert proc.poll() is None, "fly ended before the signal"
            assert mock.autopilot.mode.name == "OFFBOARD"
            proc.send_signal(sig)
            out, _ = proc.communicate(timeout=30)
        finally:
            if proc.poll() is None:
                proc.kill()
            more, _ = proc.communicate()
            out += more or ""
        assert proc.returncode == 0, out[-2000:]
        # the land command was acknowledged before the process ended
        assert mock.autopilot.mode.name == "AUTO.LAND", out[-2000:]
        assert sig.name in out
    assert (tmp_path / "log" / "flight.npz").stat().st_size > 1000


def test_an_exception_in_the_loop_lands_then_propagates(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    real_step = FlightLaw.step
    calls = {"n": 0}

    def buggy_step(self: FlightLaw, *a: Any, **kw: Any) -> Any:
        calls["n"] += 1
        if calls["n"] == 400:  # 4 s into the flight, in the air
            raise RuntimeError("a bug in the law's plumbing")
        return real_step(self, *a, **kw)

    monkeypatch.setattr(FlightLaw, "step", buggy_step)
    truth_csv = tmp_path / "truth.csv"
    with SitlMock(mock_config(4.0, truth_log=truth_csv)) as mock:
        with pytest.raises(RuntimeError, match="a bug"):
            fly(mock, tmp_path, duration_s=20.0)
        assert mock.autopilot.mode.name == "AUTO.LAND"
    # it was flying when it was handed over: the mock's truth log (a row every 20 ms) at its
    # first row in AUTO.LAND (PX4 main 4, sub 6), not the truth once fly has raised (the mock,
    # no longer held by lockstep, lands meanwhile, as far as the wall time the logs take lets
    # it). 4 s into the 5 s transfer (C⁴, rest to rest) the vehicle is most of the way up to
    # the route's height (about 1 m); on the ground, 0: 0.3 m tells the two apart
    truth = np.loadtxt(truth_csv, delimiter=",", skiprows=1, usecols=(3, 15))
    land = truth[truth[:, 1] == (4 << 16) | (6 << 24)]
    assert len(land) > 0, "never handed over to AUTO.LAND"
    assert -land[0, 0] > 0.3, -land[0, 0]


def test_a_tracking_error_beyond_the_limit_aborts_to_land(tmp_path: Path) -> None:
    with SitlMock(mock_config(4.0)) as mock:
        # 2 mm: under the ideal flight's own error on the paper route (9 mm RMS), so the limit
        # is crossed there; nothing else aborts an ideal flight
        with pytest.raises(FlightAborted, match="tracking error"):
            fly(mock, tmp_path, duration_s=20.0, limits=SafetyLimits(max_error_m=0.002))
        assert mock.autopilot.mode.name == "AUTO.LAND"


def test_a_vehicle_that_cannot_lift_off_aborts_to_land(tmp_path: Path) -> None:
    no_estimate = FlightConfig(estimate_hover=False)
    with SitlMock(mock_config(4.0)) as mock:
        with pytest.raises(FlightAborted, match="no lift-off"):
            # a hover thrust of 0.2 where the true one is 0.49: the law cannot lift the vehicle
            fly(
                mock,
                tmp_path,
                traj=Setpoint((0.0, 0.0, 1.5)),
                duration_s=20.0,
                hover_thrust=0.2,
                flight=no_estimate,
            )
        assert mock.autopilot.mode.name == "AUTO.LAND"
        assert mock.truth().on_ground


@pytest.mark.parametrize(
    "route",
    [
        ["--trajectory", "hover", "--altitude", "-5"],
        ["--trajectory", "circle", "--radius", "3", "--period", "4"],
    ],
    ids=["below-the-ground", "beyond-the-bound-on-g"],
)
def test_a_route_that_fails_the_preflight_check_is_refused_before_anything_moves(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], route: list[str]
) -> None:
    with SitlMock(mock_config(4.0, lockstep=False)) as mock:
        host, port = mock.address
        rc = main(["fly", "--connect", f"udpout:{host}:{port}", "--arm", *route])
        assert rc == 2
        assert not mock.autopilot.armed
        assert mock.endpoint.received["SET_ATTITUDE_TARGET"] == 0
        assert mock.endpoint.received["COMMAND_LONG"] > 0  # it did talk: streams were set up
    err = capsys.readouterr().err
    assert "route" in err


#: bytes any one file of the ``fly`` process may grow to: the storage refuses every write past
#: it (EFBIG, as a full disk refuses with ENOSPC), so the ``.tlog`` (about 1 kB per cycle)
#: fills a few seconds into the flight
_FILE_LIMIT_B = 256 << 10


def _file_size_limit() -> None:
    import resource

    resource.setrlimit(resource.RLIMIT_FSIZE, (_FILE_LIMIT_B, _FILE_LIMIT_B))
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a refused write, not a killed process


def test_a_disk_that_refuses_writes_mid_flight_costs_the_log_not_the_vehicle(
    tmp_path: Path,
) -> None:
    truth_csv = tmp_path / "truth.csv"  # written by the mock, in this process: not limited
    with SitlMock(mock_config(4.0, truth_log=truth_csv)) as mock:
        r = subprocess.run(
            _fly_argv(mock, tmp_path / "log", 8.0),
            capture_output=True,
            text=True,
            timeout=180,
            preexec_fn=_file_size_limit,
            check=False,
        )
        out = r.stdout + r.stderr
        # the flight was flown to its end and handed over as --on-exit says
        assert r.returncode == 0, out[-3000:]
        assert "flight completed" in out, out[-3000:]
    # handed over as --on-exit says: the mock's own record (its truth log's custom_mode, a row
    # every 20 ms) goes from OFFBOARD to AUTO.LAND (PX4 main 4, sub 6), nothing between (read
    # after the flight: fly plots after the hand-over, and the mock lands meanwhile)
    modes = np.loadtxt(truth_csv, delimiter=",", skiprows=1, usecols=(15,))
    changes = [int(m) for i, m in enumerate(modes) if i == 0 or m != modes[i - 1]]
    offboard = changes.index(6 << 16)
    assert changes[offboard + 1] == (4 << 16) | (6 << 24), [hex(c) for c in changes]
    assert "Traceback" not in out
    # the loss is said, with the storage's reason
    assert "warning: tlog:" in out, out[-3000:]
    assert "File too large" in out, out[-3000:]
    # the vehicle really flew (the mock's truth, NED): up to the hover's 1 m (1.0047 m at the
    # highest: the law's overshoot; 0.9 m says "up there" without resting on it), then handed
    # over. Was > 1.0, which only the 4.7 mm overshoot passed
    truth = np.loadtxt(truth_csv, delimiter=",", skiprows=1)
    assert -truth[:, 3].min() > 0.9, -truth[:, 3].min()
    # the .tlog holds every frame up to the refusal, readable by pymavlink
    tlog = tmp_path / "log" / "flight.tlog"
    assert 0 < tlog.stat().st_size <= _FILE_LIMIT_B  # the limit is the storage's, exactly
    from pymavlink import mavutil

    reader = mavutil.mavlink_connection(str(tlog), dialect="common")
    kinds: set[str] = set()
    n = 0
    try:
        while (m := reader.recv_match()) is not None:
            kinds.add(m.get_type())
            n += 1
    finally:
        reader.close()
    # 256 kB at ~1 kB per cycle: the frames of some 250 cycles; 100 frames says "readable"
    assert n > 100
    assert {"HEARTBEAT", "ATTITUDE_QUATERNION", "SET_ATTITUDE_TARGET"} <= kinds
