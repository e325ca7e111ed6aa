"""Facts about who controls a PX4 v1.16 SIH vehicle, measured (``python -m
benchmarks.probe_px4_authority [attitude-target|second-client|kill9] [--instance N]``).

- ``attitude-target``: our own minimal offboard client (a plain socket and pymavlink's codec,
  system 245) flies 6 s of SET_ATTITUDE_TARGET body rates + thrust (type_mask 128, what ``fly``
  sends) and 6 s of attitude + thrust (type_mask 7), after asking ATTITUDE_TARGET at 50 Hz and
  HEARTBEAT at 5 Hz with SET_MESSAGE_INTERVAL; it compares each ATTITUDE_TARGET PX4 sent with
  the setpoints it had sent (bit-exact match, and the delay from our send to its arrival);
- ``second-client``: ``vt-offboard fly`` flies the paper route (with ``--log``); mid-route a
  second client (system 246, udpout to PX4's 14580+N) sends 1 s of its own SET_ATTITUDE_TARGET
  (a 0.5 rad/s yaw rate); from fly's tlog: whether PX4 kept sending to fly, the longest gap in
  its telemetry, and whose rates ATTITUDE_TARGET carried; from the second's socket: what PX4
  sent it;
- ``kill9``: ``vt-offboard fly`` is SIGKILLed mid-route; PX4's parameters (COM_OBL_RC_ACT,
  COM_OF_LOSS_T, NAV_RCL_ACT, COM_RC_IN_MODE) and its ULog timeline (nav_state, failsafe) from
  our last setpoint (fly's tlog, mapped to PX4's time) until it disarms.

Each run starts its own PX4 (instance 8 by default) at real time and stops it by its pid.
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mavlink
from pyulog import ULog  # type: ignore[import-untyped]

from tests.peers.sitl import REPO
from tests.peers.tlog import BootClock, read_tlog, sent_by
from tests.px4.gcs import PX4_MAIN_OFFBOARD, GroundStation, px4_mode
from tests.px4.records import px4_commands, px4_timeline
from tests.px4.sitl import start_px4

OURS = 245


def _fly(connect: str, log_dir: Path, duration_s: float) -> list[str]:
    return [
        sys.executable,
        *("-m", "vt_offboard.cli", "fly", "--connect", connect, "--arm"),
        *("--trajectory", "paper", "--duration", f"{duration_s:g}", "--log", str(log_dir)),
    ]


# -- attitude-target -------------------------------------------------------------------------------
def attitude_target(workdir: Path, instance: int) -> None:
    """Fly our own client; compare PX4's ATTITUDE_TARGET with what we sent."""
    with start_px4(workdir, instance=instance) as px4:
        c = GroundStation(
            px4.instance,
            system_id=OURS,
            component_id=191,
            port=14580 + px4.instance,
            bind_port=14540 + px4.instance,
            mav_type=mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
        )
        sent: list[tuple[float, int, tuple[float, ...], tuple[float, ...], float]] = []
        got: list[tuple[float, Any]] = []
        hb_walls: list[float] = []
        st: dict[str, float] = {"z": math.nan, "vz": 0.0, "roll": 0.0, "pitch": 0.0, "yaw": 0.0}

        def note(m: Any, wall: float) -> None:
            t = m.get_type()
            if t == "ATTITUDE_TARGET":
                got.append((wall, m))
            elif t == "LOCAL_POSITION_NED":
                st["z"], st["vz"] = m.z, m.vz
            elif t == "ATTITUDE":
                st["roll"], st["pitch"], st["yaw"] = m.roll, m.pitch, m.yaw
            elif t == "HEARTBEAT" and m.get_srcComponent() == 1:
                hb_walls.append(wall)

        c.on_message = note
        c.wait("PX4's HEARTBEAT", lambda h: h.heartbeats > 0, 20)
        r83 = c.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (83.0, 20000.0))
        r0 = c.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (0.0, 200000.0))
        print(f"SET_MESSAGE_INTERVAL ATTITUDE_TARGET 50 Hz: result {r83}; HEARTBEAT 5 Hz: {r0}")
        c.wait("a position", lambda _h: math.isfinite(st["z"]), 20)
        z_ref = st["z"] - 1.0

        def send(type_mask: int, t_phase: float) -> None:
            err, vz = st["z"] - z_ref, st["vz"]
            thrust = min(max(0.5 + 0.12 * err + 0.10 * vz, 0.1), 0.9)
            if type_mask == 128:
                rates = (-3 * st["roll"] + 0.2 * math.sin(math.pi * t_phase), -3 * st["pitch"], 0.0)
                q = (1.0, 0.0, 0.0, 0.0)
            else:
                roll = math.radians(3.0) * math.sin(math.pi * t_phase)
                yaw = st["yaw"]
                cr, sr, cy, sy = (
                    math.cos(roll / 2),
                    math.sin(roll / 2),
                    math.cos(yaw / 2),
                    math.sin(yaw / 2),
                )
                q = (cr * cy, sr * cy, -sr * sy, cr * sy)  # yaw then roll (ZYX, pitch 0)
                rates = (0.0, 0.0, 0.0)
            c.mav.set_attitude_target_send(
                max(0, c.heard.time_boot_ms),
                px4.instance + 1,
                1,
                type_mask,
                list(q),
                *rates,
                thrust,
            )
            f32 = np.float32
            sent.append(
                (
                    time.monotonic(),
                    type_mask,
                    tuple(float(f32(x)) for x in q),
                    tuple(float(f32(x)) for x in rates),
                    float(f32(thrust)),
                )
            )

        def stream(type_mask: int, seconds: float) -> None:
            t0 = c.px4_time_s()
            while c.px4_time_s() - t0 < seconds:
                send(type_mask, c.px4_time_s() - t0)
                c.spin(0.01)

        # pre-stream idle, OFFBOARD, arm, climb, then the two phases
        t0 = c.px4_time_s()
        while c.px4_time_s() - t0 < 1.0:
            c.mav.set_attitude_target_send(0, px4.instance + 1, 1, 128, [1, 0, 0, 0], 0, 0, 0, 0.0)
            c.spin(0.01)
        print("OFFBOARD:", c.command(mavlink.MAV_CMD_DO_SET_MODE, (1.0, 6.0)))
        print("ARM:", c.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1.0,)))
        sent.clear()
        got.clear()
        hb_walls.clear()
        walls = {"start": time.monotonic()}
        stream(128, 4.0)
        walls["128"] = time.monotonic()
        stream(128, 6.0)
        walls["7"] = time.monotonic()
        stream(7, 6.0)
        walls["end"] = time.monotonic()
        print("LAND:", c.land())
        c.wait("disarmed", lambda h: not h.armed, 60)
        c.close()
        px4.stop()
    hb_dt = np.diff(hb_walls)
    print(f"HEARTBEAT interval after asking 5 Hz: median {np.median(hb_dt) * 1e3:.0f} ms")
    for name, (a, b) in {
        "128": (walls["128"], walls["7"]),
        "7": (walls["7"], walls["end"]),
    }.items():
        mine = [s for s in sent if a - 1.0 <= s[0] <= b]
        theirs = [(w, m) for w, m in got if a + 0.5 <= w <= b]
        stamps = [m.time_boot_ms for _, m in theirs]
        rate = (len(theirs) - 1) / (theirs[-1][0] - theirs[0][0]) if len(theirs) > 1 else 0.0
        print(
            f"type_mask {name}: {len(theirs)} ATTITUDE_TARGET at {rate:.1f} Hz (arrival), "
            f"{len(set(stamps))} distinct time_boot_ms, "
            f"type_masks {sorted({m.type_mask for _, m in theirs})}"
        )
        for label, key in (("rates", 3), ("q", 2), ("thrust", 4)):
            lags, dev = [], []
            for w, m in theirs:
                val = (
                    (m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate)
                    if key == 3
                    else tuple(m.q)
                    if key == 2
                    else m.thrust
                )
                before = [s for s in mine if s[0] <= w]
                match = [s for s in before if s[key] == val]
                if match:
                    lags.append(w - match[-1][0])
                if before:
                    last = before[-1][key]
                    dev.append(np.max(np.abs(np.subtract(val, last))))
            print(
                f"  {label}: bit-exact equal to one we sent in {len(lags)}/{len(theirs)}; "
                + (
                    f"delay send→arrival {np.min(lags) * 1e3:.1f}/{np.median(lags) * 1e3:.1f}/"
                    f"{np.max(lags) * 1e3:.1f} ms (min/median/max); "
                    if lags
                    else ""
                )
                + (
                    f"|PX4's − our last| max {np.max(dev):.2e}, median {np.median(dev):.2e}"
                    if dev
                    else ""
                )
            )


# -- second-client ---------------------------------------------------------------------------
def second_client(workdir: Path, instance: int) -> None:
    """fly flies; a second client (system 246) injects 1 s of setpoints mid-route."""
    log_dir = workdir / "fly"
    with start_px4(workdir, instance=instance) as px4, GroundStation(px4.instance) as gcs:
        gcs.wait("PX4's HEARTBEAT", lambda h: h.heartbeats > 0, 20)
        proc = subprocess.Popen(_fly(px4.connect, log_dir, 15.0), cwd=REPO, stderr=subprocess.PIPE)
        gcs.wait("armed in OFFBOARD", lambda h: h.armed and h.mode[0] == PX4_MAIN_OFFBOARD, 90)
        gcs.wait_px4_s(9.0, 30)
        other = GroundStation(
            px4.instance,
            system_id=246,
            component_id=191,
            port=14580 + px4.instance,
            mav_type=mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
        )
        other.spin(0.0)  # its HEARTBEAT first, as a client would
        gcs.spin(0.05)
        t0 = gcs.px4_time_s()
        print(f"second client: setpoints from PX4 time {t0:.3f} s for 1 s")
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            other.mav.set_attitude_target_send(
                0, px4.instance + 1, 1, 128, [1, 0, 0, 0], 0.0, 0.0, 0.5, 0.5
            )
            other.spin(0.02)
        other.spin(2.0)
        gcs.spin(0.1)
        t1 = t0 + 1.0
        print(
            f"second client: stopped at {t1:.3f} s; it heard {sum(other.heard.counts.values())} "
            f"messages: {dict(sorted(other.heard.counts.items()))}"
        )
        other.close()
        _, err = proc.communicate(timeout=120)
        print(f"fly exit {proc.returncode}: {err.decode()[-400:]}")
        gcs.wait("disarmed", lambda h: not h.armed, 60)
        px4.stop()
        ulog = px4.ulogs()[0]
    fr = read_tlog(log_dir / "flight.tlog")
    clock = BootClock(fr, instance + 1)
    rx = [f for f in fr if f.src_system == instance + 1]
    aq_arr = np.array([f.wall_s for f in rx])
    for lo, hi, what in (
        (t0 - 3, t0, "before"),
        (t0, t1 + 0.5, "during"),
        (t1 + 0.5, t1 + 3, "after"),
    ):
        wlo, whi = clock.wall_at(lo), clock.wall_at(hi)
        w = aq_arr[(aq_arr >= wlo) & (aq_arr < whi)]
        gap = np.max(np.diff(w)) if len(w) > 1 else math.nan
        print(
            f"fly's messages from PX4 {what}: {len(w)} in {hi - lo:.1f} s, "
            f"longest gap {gap * 1e3:.0f} ms"
        )
    at = [f for f in rx if f.type == "ATTITUDE_TARGET"]
    ours = [
        (f.wall_s, (f.msg.body_roll_rate, f.msg.body_pitch_rate, f.msg.body_yaw_rate))
        for f in sent_by(fr, OURS, ("SET_ATTITUDE_TARGET",))
    ]
    for f in at:
        t = clock.boot_at(f.wall_s)
        if t0 - 0.5 <= t <= t1 + 0.5:
            rates = (f.msg.body_roll_rate, f.msg.body_pitch_rate, f.msg.body_yaw_rate)
            mine = any(r == rates for w, r in ours if f.wall_s - 0.05 <= w <= f.wall_s)
            print(f"  ATTITUDE_TARGET at {t:.3f}: rates {np.round(rates, 3)} ours {mine}")
    u = ULog(str(ulog), ["vehicle_status", "vehicle_command"])
    print("PX4 states:", [(round(s.t_s, 2), s.nav_state, s.arming_state) for s in px4_timeline(u)])


# -- kill9 -----------------------------------------------------------------------------------------
def kill9(workdir: Path, instance: int) -> None:
    """fly is SIGKILLed mid-route; what PX4 does, with no RC, until it disarms."""
    log_dir = workdir / "fly"
    with start_px4(workdir, instance=instance) as px4, GroundStation(px4.instance) as gcs:
        gcs.wait("PX4's HEARTBEAT", lambda h: h.heartbeats > 0, 20)
        for name in (
            "COM_OBL_RC_ACT",
            "COM_OF_LOSS_T",
            "NAV_RCL_ACT",
            "COM_RC_IN_MODE",
            "COM_RCL_EXCEPT",
            "NAV_DLL_ACT",
            "COM_FAIL_ACT_T",
        ):
            print(f"{name} = {gcs.read_param_px4(name)}")
        proc = subprocess.Popen(
            _fly(px4.connect, log_dir, 60.0), cwd=REPO, stderr=subprocess.DEVNULL
        )
        gcs.wait("armed in OFFBOARD", lambda h: h.armed and h.mode[0] == PX4_MAIN_OFFBOARD, 90)
        gcs.wait_px4_s(10.0, 30)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(30)
        hbs: list[tuple[float, tuple[int, int], bool]] = []
        gcs.on_message = lambda m, _w: (
            hbs.append((gcs.px4_time_s(), px4_mode(m.custom_mode), bool(m.base_mode & 128)))
            if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1
            else None
        )
        gcs.wait("disarmed", lambda h: not h.armed, 90)
        texts = list(gcs.heard.texts)
        px4.stop()
        ulog = px4.ulogs()[0]
    fr = read_tlog(log_dir / "flight.tlog")
    clock = BootClock(fr, instance + 1)
    last = sent_by(fr, OURS, ("SET_ATTITUDE_TARGET",))[-1]
    t_last = clock.boot_at(last.wall_s)
    print(f"our last setpoint (tlog, mapped): PX4 time {t_last:.3f} s")
    u = ULog(str(ulog), ["vehicle_status", "vehicle_command", "failsafe_flags"])
    for s in px4_timeline(u):
        if s.t_s >= t_last - 1:
            print(
                f"  {s.t_s:.3f} (+{s.t_s - t_last:.3f} s): nav_state {s.nav_state}, "
                f"arming {s.arming_state}, failsafe {s.failsafe}"
            )
    ff = next(d.data for d in u.data_list if d.name == "failsafe_flags")
    lost = ff["timestamp"][np.flatnonzero(ff["offboard_control_signal_lost"])] * 1e-6
    if len(lost):
        print(
            "  failsafe_flags.offboard_control_signal_lost first at "
            f"{lost[0]:.3f} (+{lost[0] - t_last:.3f} s)"
        )
    print("  PX4's HEARTBEATs after the kill:", [(round(t, 2), m, a) for t, m, a in hbs][:12])
    print("  STATUSTEXT on the GCS link:", [t for _, t in texts][-8:])
    print(
        "  commands:", [(round(c.t_s, 2), c.command, c.source_system) for c in px4_commands(u)][-6:]
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("probe", choices=["attitude-target", "second-client", "kill9"])
    ap.add_argument("--instance", type=int, default=8)
    a = ap.parse_args()
    wd = Path(tempfile.mkdtemp(prefix=f"probe-{a.probe}-"))
    print(f"working directory {wd}")
    {"attitude-target": attitude_target, "second-client": second_client, "kill9": kill9}[a.probe](
        wd, a.instance
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
