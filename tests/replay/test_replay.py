"""Replay: real logs no one here wrote, our own logs reproduced to 1e-9, known-error metrics."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from vt_offboard.cli import main
from vt_offboard.control import paper_controller
from vt_offboard.errors import UnknownLogFormat
from vt_offboard.flightlog import write_flight_log
from vt_offboard.replay.readers import detect_format, read_log
from vt_offboard.replay.report import analyse

SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "logs"
REAL_LOGS = [
    "pyulog__sample_px4_events.ulg",
    "pyulog__sample_log_small.ulg",
    "uavlogviewer__vtol.tlog",
    "pymavlink__test.BIN",
]


def _shared(name: str) -> Path:
    path = SHARED / name
    if not path.exists():
        pytest.skip(f"shared log {path} not present")
    return path


@pytest.mark.parametrize("name", REAL_LOGS)
def test_real_logs_produce_a_report(name: str, tmp_path: Path) -> None:
    src = _shared(name)
    renamed = tmp_path / "log.data"  # the format comes from the content, not the suffix
    shutil.copy(src, renamed)
    rc = main(["replay", str(renamed), "--out", str(tmp_path / "out")])
    assert rc == 0
    m = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert m["samples"] > 10
    assert np.isfinite(m["tracking_rms_norm_m"])
    assert (tmp_path / "out" / "report.html").stat().st_size > 20_000
    assert (tmp_path / "out" / "fig2.png").exists()


def test_formats_are_detected_from_content() -> None:
    assert detect_format(_shared("pyulog__sample_px4_events.ulg")) == "ulog"
    assert detect_format(_shared("uavlogviewer__vtol.tlog")) == "tlog"
    assert detect_format(_shared("pymavlink__test.BIN")) == "bin"


def test_unknown_format_is_a_clear_error(tmp_path: Path) -> None:
    junk = tmp_path / "flight.ulg"
    junk.write_bytes(b"this is not a flight log at all" * 10)
    with pytest.raises(UnknownLogFormat, match="not a known log format"):
        read_log(junk)
    assert main(["replay", str(junk), "--out", str(tmp_path / "o"), "--no-plots"]) == 2


def test_truncated_logs_give_what_can_be_read(tmp_path: Path) -> None:
    src = _shared("pyulog__sample_px4_events.ulg").read_bytes()
    cut = tmp_path / "cut.ulg"
    cut.write_bytes(src[: len(src) // 2])
    data = read_log(cut)
    assert data.attitude is not None and 50 < len(data.attitude) < 622
    tl = _shared("uavlogviewer__vtol.tlog").read_bytes()
    cut2 = tmp_path / "cut.tlog"
    cut2.write_bytes(tl[: len(tl) // 3] + b"\xfd\x09\x00garbage")
    d2 = read_log(cut2)
    assert d2.position is not None and len(d2.position) > 100


def test_missing_topics_are_reported() -> None:
    data = read_log(_shared("pyulog__sample_log_small.ulg"))
    assert any("trajectory_setpoint missing" in n for n in data.notes)
    bin_data = read_log(_shared("pymavlink__test.BIN"))
    assert bin_data.rates is None
    assert any("rates" in n for n in bin_data.notes)


def test_replay_of_our_own_log_gives_hand_worked_law_values(tmp_path: Path) -> None:
    """A flight log of four cycles whose law values are known without the code: the reference
    state of equations.md ('Reference values'), the state 1 m east of a hover worked by hand in
    tests/numerics/test_law.py, a hover on the reference, and a fallback cycle (T = NaN), which
    replay must skip. The logged law columns hold garbage: replay re-evaluates the law."""
    pi = math.pi
    z3 = [0.0, 0.0, 0.0]
    rows = {  # name: (t_traj_s, p, v, n, ω, g, ġ, g̈)
        "paper t=0": (
            0.0,
            [0, 0, -1.0],
            [-2.0, 0, 0],
            [0, 0, 1.0],
            z3,
            [-2.0, pi / 4, 9.81],
            [2 - 3 * pi**2 / 8, -3 * pi / 8, 0.0],
            [-2 + 3 * pi**2 / 4, pi * (16 - pi**2) / 32, 0.0],
        ),
        "fallback": (0.01, z3, z3, [0, 0, 1.0], z3, [0, 0, 9.81], z3, z3),
        "1 m east": (0.02, [1.0, 0, 0], z3, [0, 0, 1.0], z3, [0, 0, 9.81], z3, z3),
        "hover": (0.03, z3, z3, [0, 0, 1.0], z3, [0, 0, 9.81], z3, z3),
    }
    names = ("p", "v", "n", "omega", "g", "g_dot", "g_ddot")
    cols: dict[str, np.ndarray] = {}
    t_traj = np.array([r[0] for r in rows.values()])
    cols["t_traj_s"] = t_traj
    cols["t_s"] = 100.0 + t_traj
    cols["action"] = np.array([0.0, 1.0, 0.0, 0.0])
    for k, name in enumerate(names):
        vals = np.array([r[1 + k] for r in rows.values()], dtype=float)
        for i, ax in enumerate("xyz"):
            cols[f"{name}_{ax}"] = vals[:, i]
    p_ref = np.array([[0, 0, 1.0], [0, 0, 1.0], [5, 5, 1.0], [5, 5, 1.0]])
    pos = p_ref + np.array([r[1] for r in rows.values()])
    for i, ax in enumerate("xyz"):
        cols[f"p_ref_{ax}"], cols[f"pos_{ax}"] = p_ref[:, i], pos[:, i]
        cols[f"tau_{ax}"] = cols[f"omega_cl_{ax}"] = np.full(4, 123.0)
    cols.update(T=np.array([42.0, np.nan, 42.0, 42.0]), V=np.full(4, -1.0), W=np.full(4, -1.0))
    cols["xi"] = np.full(4, 9.0)
    path = write_flight_log(tmp_path / "flight.npz", cols, {"source": "test"})
    _, rep, met = analyse(path, paper_controller())
    assert_close = np.testing.assert_allclose
    assert_close(rep.t_s, [0.0, 0.02, 0.03], atol=1e-15)  # the fallback row is skipped
    assert_close(rep.position_enu, pos[[0, 2, 3]], atol=1e-15)
    assert_close(rep.reference_enu, p_ref[[0, 2, 3]], atol=1e-15)
    law = rep.law
    # equations.md: T^cl(0) = 10.033607, τ^cl(0) = (−1.773614, 4.442249, 0), V_x(0) = 112.768442
    # 1 m east (test_law.py): T = 9.81, ξ = 2.59677e-4, V = 0.5455350, W = 1.4345967
    # hover on the reference: T = g = 9.81, τ = 0, V = W = ξ = 0
    assert_close(law.thrust, [10.033607, 9.81, 9.81], atol=1e-6)
    assert_close(law.tau[0], [-1.773614, 4.442249, 0.0], atol=1e-6)
    assert_close(law.tau[2], [0.0, 0.0, 0.0], atol=1e-12)
    assert_close(law.V, [112.768442, 0.5455350, 0.0], atol=1e-6)
    assert_close(law.W[1:], [1.4345967, 0.0], atol=1e-6)
    assert_close(law.xi[1:], [2.59677e-4, 0.0], atol=1e-9)
    assert_close(law.omega_cl[1], [0.0, -0.2649909, 0.0], atol=1e-7)
    # metrics over the three cycles: p_x = (0, 1, 0), p_z = (−1, 0, 0): RMS √(1/3) each
    assert met["samples"] == 3
    assert met["tracking_rms_m"]["x"] == pytest.approx(math.sqrt(1 / 3), abs=1e-12)
    assert met["tracking_rms_m"]["y"] == pytest.approx(0.0, abs=1e-15)
    assert met["tracking_rms_m"]["z"] == pytest.approx(math.sqrt(1 / 3), abs=1e-12)
    assert met["tracking_rms_norm_m"] == pytest.approx(math.sqrt(2 / 3), abs=1e-12)
    assert met["max_tilt_deg"] == pytest.approx(0.0, abs=1e-12)


def test_px4_ulog_replay_against_pyulog_read_here() -> None:
    """The recorded PX4 SITL flight (takeoff to 2.2 m, RTL, land) read here with pyulog and
    converted by hand: position NED (x, y, z) → ENU (y, x, −z); the thrust axis is the body up
    axis, −(third column of R(q)) in NED: n_ned = −(2(xz + wy), 2(yz − wx), 1 − 2(x² + y²)),
    then → ENU. Both are interpolated linearly at the replay's 50 Hz times (n between attitude
    samples 48 ms apart: a second-order difference from the replay's quaternion nlerp)."""
    from pyulog import ULog

    path = _shared("pyulog__sample_px4_events.ulg")
    u = ULog(str(path), ["vehicle_attitude", "vehicle_local_position"])
    att = u.get_dataset("vehicle_attitude").data
    lp = u.get_dataset("vehicle_local_position").data
    ta, tp = att["timestamp"] * 1e-6, lp["timestamp"] * 1e-6
    w, x, y, z = (att[f"q[{i}]"].astype(float) for i in range(4))
    n_ned = -np.column_stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])
    n_enu_raw = np.column_stack([n_ned[:, 1], n_ned[:, 0], -n_ned[:, 2]])

    _, rep, met = analyse(path, paper_controller(), rate_hz=50.0)
    t0 = max(ta[0], tp[0])
    t = t0 + rep.t_s
    assert rep.t_s[0] == 0.0
    np.testing.assert_allclose(np.diff(rep.t_s), 0.02, atol=1e-6)
    assert t[-1] <= min(ta[-1], tp[-1])
    pos = np.column_stack([np.interp(t, tp, lp[k]) for k in ("y", "x", "z")]) * [1, 1, -1]
    vel = np.column_stack([np.interp(t, tp, lp[k]) for k in ("vy", "vx", "vz")]) * [1, 1, -1]
    np.testing.assert_allclose(rep.position_enu, pos, atol=1e-6)
    np.testing.assert_allclose(rep.position_enu[:, 2].max(), 2.16, atol=0.01)  # 2.16 m up
    n = np.column_stack([np.interp(t, ta, n_enu_raw[:, i]) for i in range(3)])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    np.testing.assert_allclose(rep.n, n, atol=1e-5)
    assert np.max(np.abs(rep.n[:, :2])) > 5e-3  # tilts are there to get the signs of
    tilt = np.degrees(np.arccos(np.clip(n[:, 2], -1, 1)))
    assert met["max_tilt_deg"] == pytest.approx(tilt.max(), abs=0.01)
    # the hold-point or setpoint reference aside, v = velocity − ṗ_ref and ṗ_ref = 0 here
    np.testing.assert_allclose(rep.v, vel, atol=1e-6)
    dt_att = np.median(np.diff(ta))
    assert met["telemetry"]["attitude"]["rate_hz"] == pytest.approx(1 / dt_att, rel=1e-6)


def test_ardupilot_tlog_replay_against_pymavlink_read_here() -> None:
    """The ArduPlane quadplane tlog (a fixed-wing: large tilts) read here message by message with
    pymavlink: ATTITUDE Euler angles → the thrust axis by the textbook ZYX matrix, whose third
    column is (cψ sθ cφ + sψ sφ, sψ sθ cφ − cψ sφ, cθ cφ) in NED, n = −that, then → ENU;
    LOCAL_POSITION_NED → ENU (y, x, −z). Interpolated at the replay's 10 Hz times."""
    from pymavlink import mavutil

    path = _shared("uavlogviewer__vtol.tlog")
    mlog = mavutil.mavlogfile(str(path), robust_parsing=True)
    att, pos = [], []
    target = None
    while (m := mlog.recv_match(type=["HEARTBEAT", "ATTITUDE", "LOCAL_POSITION_NED"])) is not None:
        kind = m.get_type()
        if kind == "HEARTBEAT":
            if target is None and m.autopilot != 8 and m.type not in (6, 18):
                target = m.get_srcSystem()
            continue
        if target is not None and m.get_srcSystem() != target:
            continue  # another system's (before the first HEARTBEAT: taken, as the reader does)
        if kind == "ATTITUDE":
            att.append((m.time_boot_ms / 1000, m.roll, m.pitch, m.yaw))
        else:
            pos.append((m.time_boot_ms / 1000, m.x, m.y, m.z))
    mlog.close()
    A, P = np.array(att), np.array(pos)
    A, P = A[np.argsort(A[:, 0], kind="stable")], P[np.argsort(P[:, 0], kind="stable")]
    phi, th, psi = A[:, 1], A[:, 2], A[:, 3]
    cph, sph, cth, sth, cps, sps = (
        np.cos(phi),
        np.sin(phi),
        np.cos(th),
        np.sin(th),
        np.cos(psi),
        np.sin(psi),
    )
    z_ned = np.column_stack([cps * sth * cph + sps * sph, sps * sth * cph - cps * sph, cth * cph])
    n_raw = np.column_stack([-z_ned[:, 1], -z_ned[:, 0], z_ned[:, 2]])  # −z_body: NED → ENU

    _, rep, met = analyse(path, paper_controller(), rate_hz=10.0)
    t = max(A[0, 0], P[0, 0]) + rep.t_s
    want = np.column_stack([np.interp(t, P[:, 0], P[:, k]) for k in (2, 1, 3)]) * [1, 1, -1]
    np.testing.assert_allclose(rep.position_enu, want, atol=1e-4)
    n = np.column_stack([np.interp(t, A[:, 0], n_raw[:, i]) for i in range(3)])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    # the replay interpolates quaternions (nlerp), this test interpolates n: equal to second order
    # (in turns of a fixed-wing between attitude samples the two differ by up to a few 0.01)
    assert np.median(np.abs(rep.n - n)) < 1e-4
    assert np.percentile(np.abs(rep.n - n), 99) < 0.05
    assert np.max(np.abs(rep.n[:, :2])) > 0.3  # tilted hard enough to see every sign
    for i in (0, 1):
        big = np.abs(n[:, i]) > 0.1
        assert np.mean(np.sign(rep.n[big, i]) == np.sign(n[big, i])) > 0.99, f"n_{'xy'[i]} sign"
    tilt = np.degrees(np.arccos(np.clip(n_raw[:, 2], -1, 1)))
    inside = (A[:, 0] >= t[0]) & (A[:, 0] <= t[-1])
    assert met["max_tilt_deg"] == pytest.approx(tilt[inside].max(), abs=1.0)


@pytest.mark.parametrize(
    ("heading_deg", "err_enu"),
    [
        # p = pos − (pos₀ + Rz(yaw_enu) (1, 2, 3)) = −Rz(yaw_enu) (1, 2, 3), yaw_enu = 90° − ψ:
        (90.0, (-1.0, -2.0, -3.0)),  # facing east: Rz(0) = I
        (0.0, (2.0, -1.0, -3.0)),  # facing north: Rz(90°) (1, 2) = (−2, 1)
        # facing 30°: Rz(60°) (1, 2) = (0.5 − 2 · 0.8660, 0.8660 + 2 · 0.5) = (−1.2321, 1.8660)
        (30.0, (2 * math.sqrt(3) / 2 - 0.5, -(math.sqrt(3) / 2 + 1.0), -3.0)),
    ],
)
def test_replay_anchors_a_given_trajectory_at_the_first_sample(
    tmp_path: Path, heading_deg: float, err_enu: tuple[float, float, float]
) -> None:
    """A vehicle holding still at NED (1, 2, −3) with heading ψ, replayed against a held route
    point (1, 2, 3) (1 m ahead, 2 m left, 3 m up of the first sample): the error is constant and
    worked out by hand above."""
    import struct

    from pymavlink.dialects.v20 import common as m

    from vt_offboard.trajectory import Setpoint

    h = math.radians(heading_deg) / 2
    q = (math.cos(h), 0.0, 0.0, math.sin(h))
    mav = m.MAVLink(None, srcSystem=1, srcComponent=1)
    frames = []
    for k in range(100):
        t_ms = 1000 + 20 * k
        msgs = [mav.heartbeat_encode(2, 12, 129, 6 << 16, 4)] if k % 50 == 0 else []
        msgs += [
            mav.attitude_quaternion_encode(t_ms, *q, 0.0, 0.0, 0.0),
            mav.local_position_ned_encode(t_ms, 1.0, 2.0, -3.0, 0.0, 0.0, 0.0),
        ]
        stamp = struct.pack(">Q", int((1_700_000_000.0 + t_ms / 1000) * 1e6))
        frames.extend(stamp + msg.pack(mav) for msg in msgs)
    path = tmp_path / "still.tlog"
    path.write_bytes(b"".join(frames))
    _, rep, met = analyse(path, paper_controller(), rate_hz=50.0, trajectory=Setpoint((1, 2, 3)))
    np.testing.assert_allclose(rep.p, np.tile(err_enu, (len(rep.p), 1)), atol=1e-6)
    for i, ax in enumerate("xyz"):
        assert met["tracking_rms_m"][ax] == pytest.approx(abs(err_enu[i]), abs=1e-6)


def test_synthetic_log_with_a_known_error_gives_the_known_metrics(tmp_path: Path) -> None:
    """A hover held 0.1 m east and 0.05 m low of a constant setpoint, sampled at 50 Hz."""
    import struct

    from pymavlink.dialects.v20 import common as m

    mav = m.MAVLink(None, srcSystem=1, srcComponent=1)
    frames = []
    t0_unix = 1_700_000_000.0
    for k in range(500):
        t_ms = 1000 + 20 * k
        msgs = [mav.heartbeat_encode(2, 12, 129, 6 << 16, 4)] if k % 50 == 0 else []
        msgs += [
            mav.attitude_quaternion_encode(t_ms, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
            mav.local_position_ned_encode(
                t_ms, 0.0, 0.1, -0.95, 0.0, 0.0, 0.0
            ),  # N 0, E 0.1, 0.95 up
            mav.position_target_local_ned_encode(
                t_ms, 1, 0, 0.0, 0.0, -1.0, 0, 0, 0, 0, 0, 0, 0, 0
            ),
        ]
        stamp = struct.pack(">Q", int((t0_unix + t_ms / 1000) * 1e6))
        frames.extend(stamp + msg.pack(mav) for msg in msgs)
    path = tmp_path / "synthetic.tlog"
    path.write_bytes(b"".join(frames))
    _, rep, met = analyse(path, paper_controller(), rate_hz=50.0)
    assert met["tracking_rms_m"]["x"] == pytest.approx(0.1, abs=1e-6)  # ENU x = east
    assert met["tracking_rms_m"]["y"] == pytest.approx(0.0, abs=1e-9)
    assert met["tracking_rms_m"]["z"] == pytest.approx(0.05, abs=1e-6)
    assert met["max_tilt_deg"] == pytest.approx(0.0, abs=1e-9)
    assert met["telemetry"]["attitude"]["rate_hz"] == pytest.approx(50.0, rel=1e-3)
    assert met["telemetry"]["position"]["max_gap_s"] == pytest.approx(0.02, rel=1e-3)
    assert met["phases"][0]["mode"] == "OFFBOARD"
    assert np.all(rep.p[:, 2] == pytest.approx(-0.05, abs=1e-6))


def test_replay_with_other_gains_changes_the_law_but_not_the_state(tmp_path: Path) -> None:
    """Two cycles through the CLI: the paper's start state (p = (0, 0, −1), v = (−2, 0, 0),
    n = e3) and a hover on the reference. T^cl = g_z + u_z with u_z = −k_p σ(−1; 0.5), where
    σ(−1; 0.5) = −0.5/√1.25 = −0.4472136: paper gains (k_p = 0.5) 9.81 + 0.2236068 = 10.0336068
    (equations.md's T^cl(0)); --gains 1,1,0.5,0.5 gives 9.81 + 0.4472136 = 10.2572136. The
    hover gives 9.81 either way; the tracking error is the log's, p_z = (−1, 0): RMS √½."""
    pi = math.pi
    z3 = [0.0, 0.0, 0.0]
    g0 = [-2.0, pi / 4, 9.81]
    gd0 = [2 - 3 * pi**2 / 8, -3 * pi / 8, 0.0]
    gdd0 = [-2 + 3 * pi**2 / 4, pi * (16 - pi**2) / 32, 0.0]
    rows = [
        ([0, 0, -1.0], [-2.0, 0, 0], [0, 0, 1.0], z3, g0, gd0, gdd0),
        (z3, z3, [0, 0, 1.0], z3, [0, 0, 9.81], z3, z3),
    ]
    cols: dict[str, np.ndarray] = {"t_s": np.array([0.0, 0.01]), "t_traj_s": np.array([0.0, 0.01])}
    cols["action"] = np.zeros(2)
    for k, name in enumerate(("p", "v", "n", "omega", "g", "g_dot", "g_ddot")):
        vals = np.array([r[k] for r in rows], dtype=float)
        for i, ax in enumerate("xyz"):
            cols[f"{name}_{ax}"] = vals[:, i]
    for ax in "xyz":
        cols[f"p_ref_{ax}"] = cols[f"pos_{ax}"] = cols[f"tau_{ax}"] = np.zeros(2)
        cols[f"omega_cl_{ax}"] = np.zeros(2)
    cols.update(T=np.zeros(2), V=np.zeros(2), W=np.zeros(2), xi=np.zeros(2))
    path = write_flight_log(tmp_path / "run.npz", cols, {"source": "test"})
    assert main(["replay", str(path), "--out", str(tmp_path / "a"), "--no-plots"]) == 0
    argv = ["replay", str(path), "--out", str(tmp_path / "b"), "--no-plots"]
    assert main([*argv, "--gains", "1,1,0.5,0.5"]) == 0
    a = json.loads((tmp_path / "a" / "metrics.json").read_text())
    b = json.loads((tmp_path / "b" / "metrics.json").read_text())
    assert a["thrust_cl_range_m_s2"] == pytest.approx([9.81, 10.0336068], abs=1e-7)
    assert b["thrust_cl_range_m_s2"] == pytest.approx([9.81, 10.2572136], abs=1e-7)
    for m in (a, b):  # the flown state is the log's
        assert m["tracking_rms_m"] == pytest.approx({"x": 0.0, "y": 0.0, "z": math.sqrt(0.5)})


def _tlog(path: Path, msgs_at: list[tuple[int, list[object]]]) -> Path:
    """A .tlog of (time_boot_ms, messages) rows, each frame behind its UNIX µs stamp."""
    import struct

    from pymavlink.dialects.v20 import common as m

    mav = m.MAVLink(None, srcSystem=1, srcComponent=1)
    frames = []
    for t_ms, msgs in msgs_at:
        stamp = struct.pack(">Q", int((1_700_000_000.0 + t_ms / 1000) * 1e6))
        frames.extend(stamp + msg.pack(mav) for msg in msgs)  # type: ignore[attr-defined]
    path.write_bytes(b"".join(frames))
    return path


def test_tlog_position_from_the_denser_of_odometry_and_local_position(tmp_path: Path) -> None:
    """ODOMETRY at 50 Hz beside LOCAL_POSITION_NED at 10 Hz (as the bridge slows it once
    ODOMETRY flows): the position is ODOMETRY's, its body-frame velocity turned to NED. Hand-
    worked: yaw 90° (q = (cos 45°, 0, 0, sin 45°)), the nose east: 1 m/s forward (FRD x) is
    1 m/s east (NED y). Both at the same rate (older logs): LOCAL_POSITION_NED, as before."""
    from pymavlink.dialects.v20 import common as m

    mav = m.MAVLink(None, srcSystem=1, srcComponent=1)
    c = math.sqrt(0.5)
    q = [c, 0.0, 0.0, c]

    def rows(lpn_every: int) -> list[tuple[int, list[object]]]:
        out: list[tuple[int, list[object]]] = []
        for k in range(100):
            t_ms = 1000 + 20 * k
            msgs: list[object] = [mav.heartbeat_encode(2, 12, 129, 6 << 16, 4)] if k == 0 else []
            msgs.append(mav.attitude_quaternion_encode(t_ms, *q, 0.0, 0.0, 0.0))
            odo = (1.0, 2.0, -3.0, q, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, [0.0] * 21, [0.0] * 21)
            msgs.append(mav.odometry_encode(t_ms * 1000, 1, 12, *odo))  # LOCAL_NED, BODY_FRD
            if k % lpn_every == 0:
                msgs.append(mav.local_position_ned_encode(t_ms, 5.0, 6.0, -7.0, 0.0, 0.0, 0.5))
            out.append((t_ms, msgs))
        return out

    d = read_log(_tlog(tmp_path / "odo.tlog", rows(lpn_every=5)))
    assert d.position is not None
    assert len(d.position) == 100
    np.testing.assert_allclose(d.position.cols["position_ned"], np.tile([1.0, 2.0, -3.0], (100, 1)))
    np.testing.assert_allclose(
        d.position.cols["velocity_ned"], np.tile([0.0, 1.0, 0.0], (100, 1)), atol=1e-6
    )
    assert any("ODOMETRY" in n for n in d.notes)
    same = read_log(_tlog(tmp_path / "both.tlog", rows(lpn_every=1)))
    assert same.position is not None
    np.testing.assert_allclose(same.position.cols["position_ned"][0], [5.0, 6.0, -7.0])
    np.testing.assert_allclose(same.position.cols["velocity_ned"][0], [0.0, 0.0, 0.5])


def test_ardupilot_bin_replay_against_dfreader_read_here() -> None:
    """The ArduPilot dataflash sample read here record by record with pymavlink's DFReader: ATT
    (Roll, Pitch, Yaw in degrees) → the thrust axis by the textbook ZYX matrix, n = −(its third
    column) in NED, → ENU; NKF1's PN, PE, PD → ENU (PE, PN, −PD). The replay's sample counts,
    rate (1 / the median interval), time span and, at its 10 Hz instants, the position and the
    thrust axis interpolated from those records, must equal what was read here."""
    from pymavlink.DFReader import DFReader_binary

    path = _shared("pymavlink__test.BIN")
    mlog = DFReader_binary(str(path))
    att, kf = [], []
    while (m := mlog.recv_match(type=["ATT", "NKF1"])) is not None:
        if m.get_type() == "ATT":
            att.append((m.TimeUS * 1e-6, *np.radians([m.Roll, m.Pitch, m.Yaw])))
        elif getattr(m, "C", 0) == 0:
            kf.append((m.TimeUS * 1e-6, m.PN, m.PE, m.PD))
    del m  # a message holds a view of DFReader's mmap: close() needs it gone
    mlog.close()
    A, K = np.array(att), np.array(kf)
    phi, th, psi = A[:, 1], A[:, 2], A[:, 3]
    z_ned = np.column_stack(
        [
            np.cos(psi) * np.sin(th) * np.cos(phi) + np.sin(psi) * np.sin(phi),
            np.sin(psi) * np.sin(th) * np.cos(phi) - np.cos(psi) * np.sin(phi),
            np.cos(th) * np.cos(phi),
        ]
    )
    n_raw = np.column_stack([-z_ned[:, 1], -z_ned[:, 0], z_ned[:, 2]])

    _, rep, met = analyse(path, paper_controller(), rate_hz=10.0)
    tel = met["telemetry"]
    assert tel["attitude"]["samples"] == len(A) and tel["position"]["samples"] == len(K)
    assert tel["attitude"]["rate_hz"] == pytest.approx(1 / np.median(np.diff(A[:, 0])), rel=1e-9)
    assert tel["attitude"]["max_gap_s"] == pytest.approx(np.diff(A[:, 0]).max(), rel=1e-9)
    t = max(A[0, 0], K[0, 0]) + rep.t_s
    # the replay's grid stops inside the shorter of the two streams
    assert t[-1] <= min(A[-1, 0], K[-1, 0]) and t[-1] > min(A[-1, 0], K[-1, 0]) - 0.1
    want = np.column_stack([np.interp(t, K[:, 0], K[:, k]) for k in (2, 1, 3)]) * [1, 1, -1]
    # DFReader gives float32 fields; the interpolation of the same float32 values agrees to
    # float64 rounding of a metres-sized figure
    np.testing.assert_allclose(rep.position_enu, want, atol=1e-6)
    n = np.column_stack([np.interp(t, A[:, 0], n_raw[:, i]) for i in range(3)])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    # nlerp of quaternions against a lerp of n: equal to second order in the attitude change
    # between samples 40 ms apart (this log's attitude barely moves between them)
    np.testing.assert_allclose(rep.n, n, atol=1e-4)
    assert np.min(np.max(np.abs(rep.n[:, :2]), axis=0)) > 0.05  # tilted (~6°): signs seen


def test_px4_small_ulog_replay_counts_and_span_against_pyulog() -> None:
    """``pyulog__sample_log_small.ulg`` read here with pyulog: the replay's attitude and position
    sample counts, rates (1 / the median interval) and largest gaps are those of
    ``vehicle_attitude`` and ``vehicle_local_position``, and its grid spans their overlap."""
    from pyulog import ULog

    path = _shared("pyulog__sample_log_small.ulg")
    u = ULog(str(path), ["vehicle_attitude", "vehicle_local_position"])
    ta = u.get_dataset("vehicle_attitude").data["timestamp"] * 1e-6
    tp = u.get_dataset("vehicle_local_position").data["timestamp"] * 1e-6
    _, rep, met = analyse(path, paper_controller(), rate_hz=50.0)
    tel = met["telemetry"]
    for name, ts in (("attitude", ta), ("position", tp)):
        assert tel[name]["samples"] == ts.size, name
        assert tel[name]["rate_hz"] == pytest.approx(1 / np.median(np.diff(ts)), rel=1e-9), name
        assert tel[name]["max_gap_s"] == pytest.approx(np.diff(ts).max(), rel=1e-9), name
    span = min(ta[-1], tp[-1]) - max(ta[0], tp[0])
    assert rep.t_s[0] == 0.0 and span - 0.02 < rep.t_s[-1] <= span
