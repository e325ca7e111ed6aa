"""The mock against PX4 itself: one recorded command sequence played into PX4 v1.16 SIH and into
``sitl_mock`` at its defaults, the responses compared.

The sequence (:data:`SEQUENCE`) is what an offboard rate controller sends: SET_ATTITUDE_TARGET
with type_mask 128 (normalised thrust + FRD body rates), keyed to the autopilot's clock from the
moment arming was accepted: spool-up on the ground, a hover climb, a roll-rate doublet, a
pitch-rate doublet, a yaw-rate step and a descent. The same client code flies both, pacing itself
on each autopilot's ``time_boot_ms``. PX4's response is its ground truth from its own ULog
(``vehicle_angular_velocity_groundtruth``, ``vehicle_attitude_groundtruth``,
``vehicle_local_position_groundtruth``); the mock's is its truth log. Both are compared on a
common 50 Hz grid of time since arming.

Tolerances, and what each means:

* body rates: the RMS difference over each manoeuvre window (the doublets and the yaw step) is
  below 25 % of the RMS of PX4's own response in that window (``RATE_REL_RMS``): the mock's rate
  loop has PX4's speed, damping and lag, so a rate command produces the same rate history, not
  merely one of the same sign;
* attitude: the largest roll/pitch excursion in each doublet within 15 % of PX4's, and the
  heading change over the yaw step within 15 % of PX4's (``ANGLE_REL``);
* vertical velocity: the mean over the steady part of the climb and of the descent within
  0.1 m/s of PX4's (``VZ_ABS_M_S``): SIH's linear drag and its linear rotor thrust set them;
* position: the height gained over the climb within 10 % of PX4's (``HEIGHT_REL``);
* the estimate: what each autopilot reported over MAVLink (LOCAL_POSITION_NED,
  ATTITUDE_QUATERNION) against its own truth, while flying: the position's wander about its
  mean (origins differ), the velocity error RMS and the tilt error RMS each within a factor of
  2.5 of PX4's (``EST_FACTOR``): the mock reports an estimate as wrong as EKF2's, neither the
  truth nor a caricature.

Measured here (PX4 v1.16 SIH, 1x; mock at its defaults, 2x): rate RMS differences 0.02–0.07 rad/s
against PX4's 0.40–0.45 (4–15 %), yaw 0.002–0.007 rad/s; doublet excursions 0.172–0.183 rad
against 0.175–0.179; heading change 1.136 against 1.135 rad; climb −2.42 against −2.42 m/s,
descent 1.24 against 1.25 m/s; height 7.54–7.57 against 7.57 m; estimate position wander 0.21
against 0.12 m, velocity error 0.26 against 0.23 m/s, tilt error 1.47° against 1.09°.
``MockConfig.ideal()`` fails it as it should: yaw rate 31 % (no MC_YAW_TQ_CUTOFF, no SIH_KDW),
climb −7.5 m/s, descent still climbing (no drag), height 19.7 m, and an estimate with no error.

It needs PX4 (``../shared/peers/px4-sitl``) and skips with the launcher's reason without it. PX4
instance numbers 6–9 only, a working directory under a pytest tmp dir, PX4 stopped by its pid.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink import mavutil
from pyulog import ULog  # type: ignore[import-untyped]

from sitl_mock.endpoint import MockConfig
from sitl_mock.mock import SitlMock
from tests.e2e.conftest import realtime_priority
from tests.px4.sitl import px4_missing_reason, start_px4
from vt_offboard.cli import main
from vt_offboard.flightlog import read_flight_log

pytestmark = pytest.mark.px4

Command = tuple[float, tuple[float, float, float]]  # (thrust 0..1, FRD body rates rad/s)

#: Manoeuvre windows, seconds since arming: (start, end) of each phase.
SPOOL = (0.0, 2.0)
CLIMB = (2.0, 6.0)
HOVER = (6.0, 7.0)
ROLL = (7.0, 9.0)
PITCH = (9.0, 11.0)
YAW = (11.0, 14.5)
DESCENT = (14.5, 18.0)
END_S = 18.0

RATE_REL_RMS = 0.25
ANGLE_REL = 0.15
VZ_ABS_M_S = 0.1
HEIGHT_REL = 0.1
EST_FACTOR = 2.5


def _doublet(t: float, t0: float, amp: float, half_s: float = 0.3) -> float:
    """+amp for half_s, −amp for 2 half_s, +amp for half_s (returns to the start angle)."""
    u = t - t0
    if 0 <= u < half_s:
        return amp
    if half_s <= u < 3 * half_s:
        return -amp
    if 3 * half_s <= u < 4 * half_s:
        return amp
    return 0.0


def command(t: float) -> Command:
    """The recorded sequence: thrust and FRD body rates at ``t`` seconds since arming."""
    if t < SPOOL[1]:
        return 0.25, (0.0, 0.0, 0.0)
    if t < CLIMB[1]:
        return 0.62, (0.0, 0.0, 0.0)
    if t < YAW[1]:
        rates = (
            _doublet(t, ROLL[0] + 0.2, 0.6),
            _doublet(t, PITCH[0] + 0.2, 0.6),
            0.6 if YAW[0] + 0.2 <= t < YAW[0] + 2.2 else 0.0,
        )
        return 0.5, rates
    return 0.42, (0.0, 0.0, 0.0)


SEQUENCE: Callable[[float], Command] = command


@dataclass
class Response:
    """A flight's truth on the 50 Hz grid of time since arming (NED/FRD, SI)."""

    t: np.ndarray
    rates_frd: np.ndarray  # (N, 3)
    euler: np.ndarray  # (N, 3) roll, pitch, yaw (yaw unwrapped)
    pos_ned: np.ndarray  # (N, 3)
    vel_ned: np.ndarray  # (N, 3)
    #: The reported estimate minus the truth at the same time (the estimate's own clock):
    #: position and velocity (N, 3) on the grid, tilt (N,) the angle between the body z axes.
    pos_err: np.ndarray
    vel_err: np.ndarray
    tilt_err_rad: np.ndarray


def _euler(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1, 1))
    yaw = np.unwrap(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))
    return np.column_stack([roll, pitch, yaw])


def _grid(t_src: np.ndarray, cols: np.ndarray, t: np.ndarray) -> np.ndarray:
    return np.column_stack([np.interp(t, t_src, cols[:, i]) for i in range(cols.shape[1])])


def _body_z(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return np.column_stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])


def _estimate_errors(
    tel: Telemetry,
    t_arm: float,
    truth_pos: tuple[np.ndarray, np.ndarray, np.ndarray],
    truth_att: tuple[np.ndarray, np.ndarray],
    t: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Reported minus true position and velocity, and the tilt between the reported and the
    true body z axes, on the grid ``t``; truth as (times, position, velocity) and (times, q),
    all times since arming."""
    pt = np.asarray(tel.pos_t) - t_arm
    rep = np.asarray(tel.pos_ned)
    tp, pos, vel = truth_pos
    pos_err = _grid(pt, rep[:, :3] - _grid(tp, pos, pt), t)
    vel_err = _grid(pt, rep[:, 3:] - _grid(tp, vel, pt), t)
    at = np.asarray(tel.att_t) - t_arm
    z_rep = _body_z(np.asarray(tel.q_wxyz))
    z_true = _body_z(_grid(truth_att[0], truth_att[1], at))
    z_true /= np.linalg.norm(z_true, axis=1)[:, None]
    tilt = np.arccos(np.clip(np.sum(z_rep * z_true, axis=1), -1.0, 1.0))
    return pos_err, vel_err, np.interp(t, at, tilt)


@dataclass
class Telemetry:
    """What the autopilot reported (its estimate), stamped with its ``time_boot_ms`` (s)."""

    pos_t: list[float] = field(default_factory=list)
    pos_ned: list[tuple[float, ...]] = field(default_factory=list)  # x, y, z, vx, vy, vz
    att_t: list[float] = field(default_factory=list)
    q_wxyz: list[tuple[float, ...]] = field(default_factory=list)


def fly_sequence(
    conn: Any, target_system: int, timeout_s: float = 120.0
) -> tuple[float, Telemetry]:
    """Arm in OFFBOARD and play :data:`SEQUENCE` keyed to the autopilot's clock; returns the
    autopilot time (s) at which arming was accepted and the telemetry received. Ends with a
    forced disarm."""
    deadline = time.monotonic() + timeout_s
    M = mavutil.mavlink
    state = {"t_boot": -1.0, "armed": False}
    tel = Telemetry()

    def pump(wait_s: float, until_sample: bool = False) -> None:
        end = time.monotonic() + wait_s
        t_prev = state["t_boot"]
        while time.monotonic() < end and not (until_sample and state["t_boot"] > t_prev):
            if time.monotonic() > deadline:
                raise TimeoutError("the fidelity flight did not finish in time")
            msg = conn.recv_match(blocking=True, timeout=0.01)
            if msg is None:
                continue
            if msg.get_srcSystem() != target_system:
                continue
            kind = msg.get_type()
            if kind in ("ATTITUDE", "ATTITUDE_QUATERNION"):
                state["t_boot"] = msg.time_boot_ms / 1000.0
            if kind == "ATTITUDE_QUATERNION":
                tel.att_t.append(msg.time_boot_ms / 1000.0)
                tel.q_wxyz.append((msg.q1, msg.q2, msg.q3, msg.q4))
            elif kind == "LOCAL_POSITION_NED":
                tel.pos_t.append(msg.time_boot_ms / 1000.0)
                tel.pos_ned.append((msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz))
            elif kind == "HEARTBEAT":
                state["armed"] = bool(msg.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)

    def send(thrust: float, rates: tuple[float, float, float]) -> None:
        t_ms = max(0, int(state["t_boot"] * 1000))
        conn.mav.set_attitude_target_send(
            t_ms, target_system, 1, 128, [1.0, 0.0, 0.0, 0.0], *rates, thrust
        )

    def cmd_long(command_id: int, *params: float) -> None:
        p = list(params) + [0.0] * (7 - len(params))
        conn.mav.command_long_send(target_system, 1, command_id, 0, *p)

    pump(0.5)
    while state["t_boot"] < 0:
        pump(0.1)
    for _ in range(60):  # one second of setpoints before OFFBOARD, as PX4 requires
        send(0.0, (0.0, 0.0, 0.0))
        pump(0.02)
    t_arm = math.nan
    while not state["armed"]:
        cmd_long(M.MAV_CMD_DO_SET_MODE, 1, 6)
        for _ in range(10):
            send(0.0, (0.0, 0.0, 0.0))
            pump(0.02)
        cmd_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        for _ in range(25):
            send(0.0, (0.0, 0.0, 0.0))
            pump(0.02)
        if time.monotonic() > deadline:
            raise TimeoutError("PX4 did not arm in OFFBOARD")
    t_arm = state["t_boot"]
    while state["t_boot"] - t_arm < END_S:  # a setpoint on every attitude sample, as a bridge
        thrust, rates = SEQUENCE(state["t_boot"] - t_arm)
        send(thrust, rates)
        pump(0.05, until_sample=True)
    for _ in range(5):
        cmd_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196)  # forced: ends PX4's ULog
        pump(0.1)
    return t_arm, tel


def px4_response(workdir: Path) -> Response:
    """Fly :data:`SEQUENCE` on a fresh PX4 SIH (instances 6–9) and read its ground truth."""
    with start_px4(workdir, instance=6, speed=1.0, tries=4) as px4:
        conn = mavutil.mavlink_connection(px4.connect, source_system=245, dialect="common")
        try:
            t_arm, tel = fly_sequence(conn, target_system=px4.instance + 1)
        finally:
            conn.close()
        time.sleep(1.0)
        px4.stop()
        logs = px4.ulogs()
    assert logs, "PX4 wrote no ULog"
    ulog = ULog(
        str(logs[-1]),
        [
            "vehicle_angular_velocity_groundtruth",
            "vehicle_attitude_groundtruth",
            "vehicle_local_position_groundtruth",
        ],
    )
    d = {m.name: m.data for m in ulog.data_list}
    t = np.arange(0.0, END_S, 0.02)
    av = d["vehicle_angular_velocity_groundtruth"]
    at = d["vehicle_attitude_groundtruth"]
    lp = d["vehicle_local_position_groundtruth"]

    def rel(us: np.ndarray) -> np.ndarray:
        return us * 1e-6 - t_arm

    rates = np.column_stack([av[f"xyz[{i}]"] for i in range(3)])
    q = np.column_stack([at[f"q[{i}]"] for i in range(4)])
    pos = np.column_stack([lp["x"], lp["y"], lp["z"]])
    vel = np.column_stack([lp["vx"], lp["vy"], lp["vz"]])
    q_t, p_t = rel(at["timestamp"]), rel(lp["timestamp"])
    errs = _estimate_errors(tel, t_arm, (p_t, pos, vel), (q_t, q), t)
    return Response(
        t,
        _grid(rel(av["timestamp"]), rates, t),
        _grid(q_t, _euler(q), t),
        _grid(p_t, pos, t),
        _grid(p_t, vel, t),
        *errs,
    )


def mock_response(tmp: Path, config: MockConfig | None = None) -> Response:
    """Fly :data:`SEQUENCE` on the mock (its defaults unless ``config``) and read its truth log."""
    truth = tmp / "mock_truth.csv"
    cfg = config or MockConfig(bind=("127.0.0.1", 0), target=None, speedup=2.0, truth_log=truth)
    with SitlMock(cfg) as mock:
        host, port = mock.address
        conn = mavutil.mavlink_connection(f"udpout:{host}:{port}", source_system=245)
        try:
            conn.mav.heartbeat_send(6, 8, 0, 0, 0)  # be a peer before anything is sent
            t_arm, tel = fly_sequence(conn, target_system=cfg.system_id)
        finally:
            conn.close()
    data = np.genfromtxt(truth, delimiter=",", names=True)
    ts = data["t_s"] - t_arm
    t = np.arange(0.0, END_S, 0.02)
    q = np.column_stack([data[k] for k in ("qw", "qx", "qy", "qz")])
    pos = np.column_stack([data[k] for k in ("x_ned", "y_ned", "z_ned")])
    vel = np.column_stack([data[k] for k in ("vx_ned", "vy_ned", "vz_ned")])
    return Response(
        t,
        _grid(ts, np.column_stack([data[k] for k in ("p_frd", "q_frd", "r_frd")]), t),
        _grid(ts, _euler(q), t),
        _grid(ts, pos, t),
        _grid(ts, vel, t),
        *_estimate_errors(tel, t_arm, (ts, pos, vel), (ts, q), t),
    )


def _window(r: Response, w: tuple[float, float]) -> np.ndarray:
    return (r.t >= w[0]) & (r.t < w[1])


def compare(px4: Response, mock: Response) -> dict[str, float]:
    """The differences the test bounds (see the module docstring)."""
    out: dict[str, float] = {}
    for name, w, axis in (("roll", ROLL, 0), ("pitch", PITCH, 1), ("yaw", YAW, 2)):
        m = _window(px4, w)
        diff = mock.rates_frd[m, axis] - px4.rates_frd[m, axis]
        out[f"{name}_rate_rms_diff"] = float(np.sqrt(np.mean(diff**2)))
        out[f"{name}_rate_rms_px4"] = float(np.sqrt(np.mean(px4.rates_frd[m, axis] ** 2)))
        if axis < 2:  # the largest excursion from the angle at the start of the window
            for who, r in (("px4", px4), ("mock", mock)):
                ang = r.euler[m, axis]
                out[f"{name}_peak_{who}"] = float(np.max(np.abs(ang - ang[0])))
        else:
            out["yaw_turn_px4"] = float(px4.euler[m, 2][-1] - px4.euler[m, 2][0])
            out["yaw_turn_mock"] = float(mock.euler[m, 2][-1] - mock.euler[m, 2][0])
    for name, w in (("climb", (CLIMB[0] + 2.0, CLIMB[1])), ("descent", (DESCENT[0] + 1.5, END_S))):
        m = _window(px4, w)
        out[f"{name}_vz_px4"] = float(np.mean(px4.vel_ned[m, 2]))
        out[f"{name}_vz_mock"] = float(np.mean(mock.vel_ned[m, 2]))
    m = px4.t >= CLIMB[0]  # the estimate while flying
    for who, r in (("px4", px4), ("mock", mock)):
        pe = r.pos_err[m] - r.pos_err[m].mean(axis=0)  # origins differ: the wander only
        out[f"est_pos_wander_{who}"] = float(np.sqrt(np.mean(np.sum(pe**2, axis=1))))
        out[f"est_vel_rms_{who}"] = float(np.sqrt(np.mean(np.sum(r.vel_err[m] ** 2, axis=1))))
        out[f"est_tilt_rms_deg_{who}"] = float(np.degrees(np.sqrt(np.mean(r.tilt_err_rad[m] ** 2))))
    i0, i1 = np.searchsorted(px4.t, CLIMB[0]), np.searchsorted(px4.t, CLIMB[1])
    out["climb_height_px4"] = float(px4.pos_ned[i0, 2] - px4.pos_ned[i1, 2])
    out["climb_height_mock"] = float(mock.pos_ned[i0, 2] - mock.pos_ned[i1, 2])
    return out


@pytest.mark.skipif(px4_missing_reason() is not None, reason=px4_missing_reason() or "")
def test_mock_responds_to_a_recorded_rate_sequence_as_px4_sih_does(tmp_path: Path) -> None:
    px4 = px4_response(tmp_path / "px4")
    mock = mock_response(tmp_path)
    d = compare(px4, mock)
    report = ", ".join(f"{k} {v:.3f}" for k, v in d.items())
    for name in ("roll", "pitch", "yaw"):
        assert d[f"{name}_rate_rms_px4"] > 0.1, f"PX4 did not fly the {name} manoeuvre: {report}"
        assert d[f"{name}_rate_rms_diff"] < RATE_REL_RMS * d[f"{name}_rate_rms_px4"], report
    for name in ("roll", "pitch"):
        px, mk = d[f"{name}_peak_px4"], d[f"{name}_peak_mock"]
        assert abs(mk - px) < ANGLE_REL * px, report
    assert abs(d["yaw_turn_mock"] - d["yaw_turn_px4"]) < ANGLE_REL * abs(d["yaw_turn_px4"]), report
    for name in ("climb", "descent"):
        assert abs(d[f"{name}_vz_mock"] - d[f"{name}_vz_px4"]) < VZ_ABS_M_S, report
    for name in ("est_pos_wander", "est_vel_rms", "est_tilt_rms_deg"):
        px, mk = d[f"{name}_px4"], d[f"{name}_mock"]
        assert px > 0, report
        assert 1 / EST_FACTOR < mk / px < EST_FACTOR, f"{name}: {report}"
    assert d["climb_height_px4"] > 1.0, report
    rel = abs(d["climb_height_mock"] - d["climb_height_px4"]) / d["climb_height_px4"]
    assert rel < HEIGHT_REL, report


def _fly_hover_rms_m(connect: str, log_dir: Path, *extra: str) -> float:
    """``vt-offboard fly --trajectory hover`` for 15 s at its defaults; the RMS tracking error
    against the reported estimate from its flight log."""
    rc = main(
        [
            "fly",
            "--connect",
            connect,
            "--arm",
            "--trajectory",
            "hover",
            "--duration",
            "15",
            "--log",
            str(log_dir),
            *extra,
        ]
    )
    assert rc == 0, f"the flight on {connect} did not complete (exit {rc})"
    return float(read_flight_log(log_dir / "flight.npz").meta["report"]["rms_error_m"])


@pytest.mark.skipif(px4_missing_reason() is not None, reason=px4_missing_reason() or "")
def test_the_bridge_tracks_the_mock_about_as_well_as_px4(tmp_path: Path) -> None:
    """The bridge's hover tracking error on the mock at its defaults is within a factor of 2.5
    of its error on PX4 SIH (against each one's reported estimate, the bridge's defaults): the
    mock no longer flatters the law. Measured: 15.3 cm on the mock (lockstep, the same every
    run), 13.7–22.9 cm on PX4 at 1x on a loaded machine. With the paper preset: 108 cm on the
    mock, 107 cm on PX4, and 0.5 cm on ``MockConfig.ideal()`` (the former mock's behaviour, 200x
    better than PX4)."""
    # at the supervisor's own stale limit (0.2 s), at the priority a busy companion computer's
    # bridge is told to run at (--realtime): the flight is free-running against PX4's clock
    with (
        start_px4(tmp_path / "px4", instance=6, speed=1.0, tries=4) as px4,
        realtime_priority(),
    ):
        rms_px4 = _fly_hover_rms_m(px4.connect, tmp_path / "log_px4")
    cfg = MockConfig(bind=("127.0.0.1", 0), target=None, speedup=2.0, lockstep=True)
    with SitlMock(cfg) as mock:
        host, port = mock.address
        rms_mock = _fly_hover_rms_m(f"udpout:{host}:{port}", tmp_path / "log_mock", "--lockstep")
    report = f"hover RMS: mock {rms_mock * 100:.1f} cm, PX4 {rms_px4 * 100:.1f} cm"
    assert rms_px4 > 0.01, report
    assert 0.4 < rms_mock / rms_px4 < 2.5, report
