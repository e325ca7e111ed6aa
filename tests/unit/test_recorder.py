"""The flight recorder without sockets: a pilot's decisions in, the report's figures and the log's
rows out, checked against hand-worked values.

The pilot holds the setpoint (0, 0, 1) m up from the start; an estimate at NED ``(x, y, z)`` is
ENU ``(y, x, −z)``, so its tracking error ``p`` has the norm of ``(y, x, −z − 1)``: the RMS over
the cycles on the route (after a 1 ms transfer) and over the last 5 s is computed here from
the positions alone.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from vt_offboard.config import build_controller
from vt_offboard.flight import FlightConfig, FlightLaw
from vt_offboard.flightlog import read_flight_log
from vt_offboard.mavlink.telemetry import Estimate
from vt_offboard.pilot import Decision, Pilot
from vt_offboard.recorder import ACTION_CODES, FlightRecorder, FlightReport
from vt_offboard.supervisor import Action, SafetyLimits, Supervisor
from vt_offboard.trajectory import Setpoint

IN_AIR = mavlink.MAV_LANDED_STATE_IN_AIR


def _pilot() -> Pilot:
    law = FlightLaw(
        build_controller(g=9.80665),
        Setpoint((0.0, 0.0, 1.0)),
        FlightConfig(hover_thrust=0.5, estimate_hover=False, takeoff_s=1e-3, ramp_s=0.0),
    )
    law.start(0.0, np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]))
    sup = Supervisor(SafetyLimits())
    sup.arm_fence(np.zeros(3))
    return Pilot(law, sup)


def _est(t: float, pos_ned: tuple[float, float, float]) -> Estimate:
    e = Estimate()
    e.t_att_s = e.t_rates_s = e.t_pos_s = t
    e.position_ned = np.array(pos_ned)
    return e


class _Hb:
    armed, custom_mode = True, 393216


def _fly(rec: FlightRecorder, positions: list[tuple[float, float, float]], dt: float) -> None:
    pilot = _pilot()
    for k, pos in enumerate(positions):
        t = (k + 1) * dt  # after the 1 ms transfer: the reference is the setpoint
        d = pilot.decide(_est(t, pos), t, IN_AIR)
        assert d.action is Action.FLY, d.reason
        rec.record(t, 100.0 + t + 0.002, 100.0 + t, _est(t, pos), d, _Hb(), t)


def test_report_figures_are_the_hand_worked_ones(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    dt = 0.5
    positions = [(float(x), float(y), float(-1.0 + z)) for x, y, z in rng.normal(0, 0.05, (30, 3))]
    rec = FlightRecorder(tmp_path / "log", rate_hz=100.0, flight_s=60.0)
    rec.open({"source": "test"})
    _fly(rec, positions, dt)
    rec.record(
        15.0,
        115.002,
        115.0,
        _est(15.0, (0, 0, -1)),
        Decision(Action.FALLBACK, None, "x"),
        None,
        15.0,
    )
    r = FlightReport(flight_time_s=15.0)
    rec.finish(r, {})
    err = np.array([math.hypot(y, x, -z - 1.0) for x, y, z in positions])
    t = (np.arange(30) + 1) * dt
    assert r.cycles == 31 and r.fallback_cycles == 1
    assert r.output_rate_hz == pytest.approx(31 / 15.0, rel=1e-12)
    assert r.rms_error_m == pytest.approx(np.sqrt(np.mean(err**2)), rel=1e-12)
    last = t >= t[-1] - 5.0
    assert r.rms_error_last_5s_m == pytest.approx(np.sqrt(np.mean(err[last] ** 2)), rel=1e-12)
    assert r.latency_p50_ms == pytest.approx(2.0, abs=1e-6)
    assert r.log_problems == []
    lg = read_flight_log(Path(r.log_path))
    assert len(lg) == 31
    assert np.allclose(lg.columns["x_ned"][:30], [p[0] for p in positions], rtol=0, atol=0)
    assert lg.columns["action"].tolist() == [ACTION_CODES[Action.FLY]] * 30 + [1]
    assert np.isnan(lg.columns["armed"][30])  # no HEARTBEAT on the last row
    assert lg.meta["report"]["cycles"] == 31


def test_without_a_log_directory_the_figures_are_kept_and_no_file_is_written(
    tmp_path: Path,
) -> None:
    rec = FlightRecorder(None, rate_hz=100.0, flight_s=60.0)
    assert rec.open({"source": "test"}) == ""
    _fly(rec, [(0.0, 0.0, -1.0), (0.3, 0.4, -1.0)], 0.01)
    r = FlightReport()
    rec.finish(r, {})
    assert r.cycles == 2 and r.log_path == ""
    assert r.rms_error_m == pytest.approx(math.sqrt((0.0 + 0.25) / 2), rel=1e-12)
    assert r.output_rate_hz == 0.0  # no flight time: no rate
    assert list(tmp_path.iterdir()) == []


def test_tlog_losses_are_reported() -> None:
    rec = FlightRecorder(None, rate_hz=100.0, flight_s=60.0)
    r = FlightReport()
    rec.finish(r, {"write_errors": 2, "dropped": 0, "lost": 17, "last_error": "No space left"})
    assert r.log_problems == [
        "tlog: 17 frames lost to write errors (No space left), 0 dropped (writer behind)"
    ]
