"""``vt-offboard shadow`` beside the real PX4 v1.16 SIH (issue 21, item 6): another offboard
program flies PX4 by SET_POSITION_TARGET_LOCAL_NED on its onboard link (position, velocity and
acceleration along a climb and a circle: PX4's own position controller flies it), and shadow
listens on PX4's GCS link for 15 s, as it would beside a ground station.

Ports (``../shared/peers/px4-sitl/px4-sih``'s start-up script, ``px4-rc.mavlink``): instance N
serves its onboard link on 14580+N and sends it to 14540+N, but to **14549 for N > 9**; its GCS
link serves 18570+N and sends to **14550 for every N**. Instance 10's onboard port would be
14550 itself; this test takes instance 11 or 12 (MAVLink system N+1). The flying client talks
first to 14580+N (PX4 then answers it, wherever it listens). Shadow listens on 14550 with
``--target-system`` (other PX4 instances of other tests also send their GCS link there); where
another process holds 14550, on the same GCS link by talking first (``udpout:127.0.0.1:18570+N``).

Verdicts from PX4's ULog (pyulog): ``vehicle_command`` holds no command from our system (245),
and ``vehicle_status.nav_state`` never changed while shadow ran (OFFBOARD throughout); from our
tlog (pymavlink's reader): nothing of ours but HEARTBEAT, SET_MESSAGE_INTERVAL and
PARAM_REQUEST_READ; from the client's own reference: the reference shadow ran on (PX4's
position setpoint) is the client's route. Plus exit 0 and both files. Skipped, with the reason,
where ``../shared/peers/px4-sitl`` is absent. About a minute.
"""

from __future__ import annotations

import errno
import math
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink
from pyulog import ULog  # type: ignore[import-untyped]

from tests.peers.sitl import REPO
from tests.peers.tlog import read_tlog, sent_by
from tests.px4.records import NAV_OFFBOARD, px4_commands, px4_timeline
from tests.px4.sitl import px4_missing_reason, realtime_prefix, start_px4
from vt_offboard.config import build_controller, build_trajectory
from vt_offboard.flight import FlightConfig, FlightLaw
from vt_offboard.flightlog import read_flight_log
from vt_offboard.frames import enu_to_ned
from vt_offboard.mavlink import offboard
from vt_offboard.mavlink.link import Link, open_transport
from vt_offboard.mavlink.session import Session
from vt_offboard.replay.shadow import comparison_lines

pytestmark = [
    pytest.mark.px4,
    pytest.mark.skipif(px4_missing_reason() is not None, reason=str(px4_missing_reason())),
]

NICE = -10
OURS, CLIENT = 245, 246
SHADOW_S = 15.0
TAKEOFF_S, RAMP_S = 5.0, 4.0
#: shadow starts this long (PX4 s) after arming: past the take-off transfer, into the circle
SHADOW_AT_S = TAKEOFF_S + 2.0
ALLOWED = {"HEARTBEAT", "COMMAND_LONG", "PARAM_REQUEST_READ"}
SET_MESSAGE_INTERVAL = 511


def _gcs_connect(instance: int) -> str:
    """udpin:0.0.0.0:14550 where it can be bound; else the GCS link, talking first."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("0.0.0.0", 14550))
        except OSError as exc:
            if exc.errno != errno.EADDRINUSE:
                raise
            return f"udpout:127.0.0.1:{18570 + instance}"
    return "udpin:0.0.0.0:14550"


def test_shadow_on_the_gcs_link_beside_an_offboard_flight_commands_nothing(
    tmp_path: Path,
) -> None:
    log_dir = tmp_path / "shadow"
    traj = build_trajectory("circle", radius_m=1.0, period_s=12.0, altitude_m=2.0)
    law = FlightLaw(
        build_controller(g=9.80665), traj, FlightConfig(takeoff_s=TAKEOFF_S, ramp_s=RAMP_S)
    )
    with start_px4(tmp_path, instance=11, speed=1.0, tries=2, nice=NICE) as px4:
        system = px4.instance + 1
        link = Link(open_transport(f"udpout:127.0.0.1:{14580 + px4.instance}"), system_id=CLIENT)
        s = Session(link)
        proc: subprocess.Popen[bytes] | None = None
        err_path = tmp_path / "shadow.err"
        out_path = tmp_path / "shadow.out"
        connect = _gcs_connect(px4.instance)
        try:
            s.discover(20.0)
            assert s.telem is not None and s.info is not None
            assert s.info.system_id == system
            s.set_interval(mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 50.0)
            s.set_interval(mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, 50.0)
            deadline = time.monotonic() + 20.0
            while not (s.telem.est.has_position and s.telem.est.has_attitude):
                assert time.monotonic() < deadline, "PX4 sent no position estimate"
                s.spin(0.02)
            e = s.telem.est
            state = {"next": -math.inf, "flying": 0.0}

            def send(_new: bool, _recv: float, wall: float) -> None:
                """The client's setpoint, 50 Hz of PX4's clock: p, v, a along the route."""
                assert s.telem is not None
                now = s.telem.clock.now(wall)
                if now < state["next"]:
                    return
                state["next"] = now + 0.02
                if not state["flying"]:
                    law.start(now, e.position_ned, e.q_wxyz)  # the clock starts at arming
                ref = law.reference(now)
                assert law.anchor is not None
                yaw_ned = math.pi / 2 - law.anchor.yaw_enu
                p, v, a = (enu_to_ned(x) for x in (ref.position, ref.velocity, ref.acceleration))
                s.link.send(
                    s.link.mav.set_position_target_local_ned_encode(
                        max(0, int(now * 1000)),
                        system,
                        1,
                        mavlink.MAV_FRAME_LOCAL_NED,
                        mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE,
                        *(float(x) for x in (*p, *v, *a)),
                        float(yaw_ned),
                        0.0,
                    )
                )

            s.on_pass = send
            end = time.monotonic() + 1.5
            while time.monotonic() < end:
                s.spin(0.005)
            offboard.set_offboard_mode(s, "px4")
            offboard.arm(s)
            state["flying"] = 1.0
            assert law.anchor is not None
            t_arm = law.anchor.t0_s
            deadline = time.monotonic() + 120.0
            with err_path.open("wb") as err, out_path.open("wb") as out:
                while True:
                    s.spin(0.005)
                    assert time.monotonic() < deadline, "the shadowed flight did not finish"
                    now = s.telem.clock.now(time.monotonic())
                    hb = s.telem.heartbeat
                    if now - t_arm > 3.0:
                        assert hb is not None and hb.armed, "PX4 disarmed during the flight"
                        assert offboard.is_offboard("px4", hb.custom_mode), "PX4 left OFFBOARD"
                    if proc is None and now - t_arm >= SHADOW_AT_S:
                        proc = subprocess.Popen(
                            [
                                *realtime_prefix(NICE),
                                sys.executable,
                                *("-m", "vt_offboard.cli", "shadow", "--connect", connect),
                                *("--target-system", str(system)),
                                *("--duration", f"{SHADOW_S:g}", "--log", str(log_dir)),
                            ],
                            cwd=REPO,
                            stdout=out,
                            stderr=err,
                        )
                    if proc is not None and proc.poll() is not None:
                        break
            s.on_pass = None
            offboard.request_mode(s, "px4", "land")
            deadline = time.monotonic() + 60.0
            while time.monotonic() < deadline:
                s.spin(0.02)
                hb = s.telem.heartbeat
                if hb is not None and not hb.armed:
                    break
        finally:
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait(10)
            link.close()
            px4.stop()
        ulogs = px4.ulogs()
    stderr = err_path.read_text(errors="replace")
    stdout = out_path.read_text(errors="replace")
    print(f"shadow --connect {connect}:\n{stdout}")
    assert proc is not None and proc.returncode == 0, stderr[-3000:]
    assert (log_dir / "flight.npz").is_file() and (log_dir / "flight.tlog").is_file()
    lg = read_flight_log(log_dir / "flight.npz")
    t = lg.columns["t_s"]
    t0, t1 = float(t[0]), float(t[-1])
    assert t1 - t0 >= SHADOW_S - 0.2
    # PX4's verdict: no command of ours, and its mode never changed while shadow ran
    assert ulogs, "PX4 wrote no ULog"
    ulog = ULog(str(ulogs[0]), ["vehicle_status", "vehicle_command"])
    ours = [c for c in px4_commands(ulog) if c.source_system == OURS]
    assert [c for c in ours if c.command != SET_MESSAGE_INTERVAL] == [], ours
    timeline = px4_timeline(ulog)
    before = [c for c in timeline if c.t_s <= t0]
    assert before and before[-1].nav_state == NAV_OFFBOARD, before[-3:]
    during = [c for c in timeline if t0 < c.t_s <= t1]
    assert during == [], during
    # our tlog: nothing of ours but what shadow may send
    frames = read_tlog(log_dir / "flight.tlog")
    mine = sent_by(frames, OURS)
    assert {f.type for f in mine} <= ALLOWED
    assert all(f.msg.command == SET_MESSAGE_INTERVAL for f in mine if f.type == "COMMAND_LONG")
    # the reference shadow ran on is PX4's setpoint, i.e. the client's route
    law_rows = lg.columns["action"] == 0
    assert law_rows.mean() > 0.9
    ref_client = np.array([law.reference(float(x)).position for x in t[law_rows]])
    err = np.linalg.norm(lg.vec("p_ref")[law_rows] - ref_client, axis=1)
    assert float(np.sqrt(np.mean(err**2))) < 0.1, float(np.sqrt(np.mean(err**2)))
    # the comparison: PX4's ATTITUDE_TARGETs at 50 Hz on the GCS link, and a sane thrust
    cmp = lg.meta.get("shadow", {})
    from vt_offboard.replay.shadow import compare

    result = compare(lg.columns, cmp)
    print("\n".join(comparison_lines(result)))
    assert result["compared"] > 0.8 * SHADOW_S * 50
    assert abs(result["thrust_diff"]["mean"]) < 0.1
    assert 0.4 < result["thrust_autopilot_mean"] < 0.6
