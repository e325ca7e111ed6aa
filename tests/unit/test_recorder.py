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


def test_every_column_of_a_row_is_its_named_source(tmp_path: Path) -> None:
    """A flown cycle and a fallback cycle, read back column by column against the values they
    were made of, named here (the recorder fills the row by position)."""
    pilot = _pilot()
    e = _est(0.5, (0.1, -0.2, -0.9))
    e.velocity_ned, e.q_wxyz, e.rates_frd = (0.3, -0.1, 0.05), (0.9, 0.1, -0.2, 0.3), (1, 2, 3)
    d = pilot.decide(e, 0.5, IN_AIR)
    assert d.action is Action.FLY and d.cycle is not None, d.reason
    rec = FlightRecorder(tmp_path / "log", rate_hz=100.0, flight_s=60.0)
    rec.open({"source": "test"})
    rec.record(0.5, 100.75, 100.5, e, d, _Hb(), 0.25)
    rec.record(0.6, 100.85, 100.6, e, Decision(Action.FALLBACK, None, "x"), None, 0.35)
    r = FlightReport(flight_time_s=1.0)
    rec.finish(r, {})
    lg = read_flight_log(Path(r.log_path))
    c, o = d.cycle, d.cycle.law
    want: dict[str, float] = {
        "t_s": 0.5, "t_traj_s": 0.25, "wall_s": 100.75, "latency_s": 0.25,
        "T": o.thrust, "V": o.V, "W": o.W, "xi": o.xi, "thrust_norm": c.thrust_norm,
        "yaw_rate_up": c.yaw_rate_up, "hover_thrust": c.hover_thrust, "k_d": c.k_d,
        "action": 0.0, "armed": 1.0, "custom_mode": 393216.0,
    }  # fmt: skip
    for names, vals in (
        (("x_ned", "y_ned", "z_ned"), e.position_ned),
        (("vx_ned", "vy_ned", "vz_ned"), e.velocity_ned),
        (("qw", "qx", "qy", "qz"), e.q_wxyz),
        (("rollspeed", "pitchspeed", "yawspeed"), e.rates_frd),
    ):
        want.update(zip(names, map(float, vals), strict=True))
    vectors = {"p": c.p, "v": c.v, "n": c.n, "omega": c.omega, "g": c.g, "g_dot": c.g_dot}
    vectors |= {"g_ddot": c.g_ddot, "omega_cl": o.omega_cl, "tau": o.tau, "p_ref": c.p_ref_enu}
    vectors |= {"pos": c.position_enu, "rate_cmd": c.rates_frd, "w_hat": c.w_hat}
    for name, vec in vectors.items():
        want.update(zip((f"{name}_x", f"{name}_y", f"{name}_z"), vec, strict=True))
    assert set(want) == set(lg.columns)
    for col, val in want.items():
        assert lg.columns[col][0] == val, col
    law_cols = [k for k in want if k not in ("t_s", "t_traj_s", "wall_s", "latency_s")]
    law_cols = [k for k in law_cols if k not in ("action", "armed", "custom_mode")]
    law_cols = [k for k in law_cols if not k.endswith(("_ned", "speed")) and k[0] != "q"]
    assert all(np.isnan(lg.columns[k][1]) for k in law_cols)  # the fallback: no law
    assert lg.columns["action"][1] == 1.0 and np.isnan(lg.columns["armed"][1])


def test_a_held_cycle_is_counted_but_writes_no_row_and_no_error(tmp_path: Path) -> None:
    """A timer cycle that re-sent the law's last command (``Decision.held``): one more cycle
    and one held cycle in the report; the log keeps one row per law evaluation (at its own
    time), and the tracking error and latency count each evaluation once."""
    pilot = _pilot()
    rec = FlightRecorder(tmp_path / "log", rate_hz=100.0, flight_s=60.0)
    rec.open({"source": "test"})
    e = _est(0.5, (0.3, 0.0, -1.0))  # 0.3 m off the setpoint
    first = pilot.decide(e, 0.5, IN_AIR)
    rec.record(0.5, 100.502, 100.5, e, first, _Hb(), 0.5)
    held = pilot.decide(e, 0.52, IN_AIR)  # the same sample, 20 ms on
    assert held.held and not first.held and held.command == first.command
    rec.record(0.52, 100.52, 100.52, e, held, _Hb(), 0.52)
    r = FlightReport(flight_time_s=1.0)
    rec.finish(r, {})
    assert (r.cycles, r.held_cycles) == (2, 1)
    assert r.rms_error_m == pytest.approx(0.3, rel=1e-12)
    assert r.latency_p50_ms == pytest.approx(2.0, abs=1e-6)  # the held cycle's 0 not counted
    lg = read_flight_log(Path(r.log_path))
    assert len(lg) == 1 and lg.columns["t_s"].tolist() == [0.5]
