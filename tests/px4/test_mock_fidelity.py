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
* position: the height gained over the climb within 10 % of PX4's (``HEIGHT_REL``).

Measured here (PX4 v1.16 SIH, 1x; mock at its defaults, 2x): rate RMS differences 0.02–0.07 rad/s
against PX4's 0.40–0.45 (4–15 %), yaw 0.002–0.007 rad/s; doublet excursions 0.172–0.183 rad
against 0.175–0.179; heading change 1.136 against 1.135 rad; climb −2.42 against −2.42 m/s,
descent 1.24 against 1.25 m/s; height 7.57 against 7.57 m. ``MockConfig.ideal()`` fails it as
it should: yaw rate 31 % (no MC_YAW_TQ_CUTOFF, no SIH_KDW), climb −7.5 m/s, descent still
climbing (no drag), height 19.7 m.

It needs PX4 (``../shared/peers/px4-sitl``) and skips with the launcher's reason without it. PX4
instance numbers 6–9 only, a working directory under a pytest tmp dir, PX4 stopped by its pid.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink import mavutil
from pyulog import ULog  # type: ignore[import-untyped]

from sitl_mock.endpoint import MockConfig
from sitl_mock.mock import SitlMock
from tests.px4.sitl import px4_missing_reason, start_px4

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


def _euler(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1, 1))
    yaw = np.unwrap(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))
    return np.column_stack([roll, pitch, yaw])


def _grid(t_src: np.ndarray, cols: np.ndarray, t: np.ndarray) -> np.ndarray:
    return np.column_stack([np.interp(t, t_src, cols[:, i]) for i in range(cols.shape[1])])


def fly_sequence(conn: Any, target_system: int, timeout_s: float = 120.0) -> float:
    """Arm in OFFBOARD and play :data:`SEQUENCE` keyed to the autopilot's clock; returns the
    autopilot time (s) at which arming was accepted. Ends with a forced disarm."""
    deadline = time.monotonic() + timeout_s
    M = mavutil.mavlink
    state = {"t_boot": -1.0, "armed": False}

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
    return t_arm


def px4_response(workdir: Path) -> Response:
    """Fly :data:`SEQUENCE` on a fresh PX4 SIH (instances 6–9) and read its ground truth."""
    with start_px4(workdir, instance=6, speed=1.0, tries=4) as px4:
        conn = mavutil.mavlink_connection(px4.connect, source_system=245, dialect="common")
        try:
            t_arm = fly_sequence(conn, target_system=px4.instance + 1)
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
    return Response(
        t,
        _grid(rel(av["timestamp"]), rates, t),
        _grid(rel(at["timestamp"]), _euler(q), t),
        _grid(rel(lp["timestamp"]), pos, t),
        _grid(rel(lp["timestamp"]), vel, t),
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
            t_arm = fly_sequence(conn, target_system=cfg.system_id)
        finally:
            conn.close()
    data = np.genfromtxt(truth, delimiter=",", names=True)
    ts = data["t_s"] - t_arm
    t = np.arange(0.0, END_S, 0.02)
    q = np.column_stack([data[k] for k in ("qw", "qx", "qy", "qz")])
    return Response(
        t,
        _grid(ts, np.column_stack([data[k] for k in ("p_frd", "q_frd", "r_frd")]), t),
        _grid(ts, _euler(q), t),
        _grid(ts, np.column_stack([data[k] for k in ("x_ned", "y_ned", "z_ned")]), t),
        _grid(ts, np.column_stack([data[k] for k in ("vx_ned", "vy_ned", "vz_ned")]), t),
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
    assert d["climb_height_px4"] > 1.0, report
    rel = abs(d["climb_height_mock"] - d["climb_height_px4"]) / d["climb_height_px4"]
    assert rel < HEIGHT_REL, report
