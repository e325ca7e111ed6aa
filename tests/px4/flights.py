"""Flights against PX4 SIH and their figures from PX4's own ULog (shared by tests and benchmarks).

Two ways to fly one route on a running :class:`~tests.px4.sitl.Px4Sitl`:

- :func:`fly_ours`: ``vt-offboard fly`` in a subprocess (the paper's law, SET_ATTITUDE_TARGET);
- :func:`fly_px4_cascade`: PX4's own position controller, fed SET_POSITION_TARGET_LOCAL_NED with
  position, velocity and acceleration along the *same* reference (the bridge's anchor, transfer
  and ramp: :class:`vt_offboard.flight.FlightLaw`'s reference), yaw held at the start heading.

Both return the reference actually flown, in PX4's clock (s since boot) and NED, and the ULog PX4
wrote; :func:`ulog_figures` then measures the flight from the ULog alone: RMS error against
PX4's estimate (``vehicle_local_position``) and against the simulator's truth
(``vehicle_local_position_groundtruth``, shifted by the mean estimate − truth offset while at
rest before arming: the two frames have different origins), and the largest true tilt.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from pymavlink.dialects.v20 import common as mavlink
from pyulog import ULog

from tests.peers.cascade import reference_ned, send_reference_target
from tests.px4.sitl import Px4Sitl, realtime_prefix
from vt_offboard.config import build_controller, build_trajectory
from vt_offboard.flight import Anchor, FlightConfig, FlightLaw
from vt_offboard.mavlink import offboard
from vt_offboard.mavlink.link import Link, open_transport
from vt_offboard.mavlink.session import Session

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Route:
    """One route as ``vt-offboard fly`` options, and the window (route clock, s) it is judged on."""

    name: str
    args: tuple[str, ...]
    duration_s: float
    window_s: tuple[float, float]

    def trajectory_settings(self) -> dict[str, Any]:
        """The keyword arguments of :func:`build_trajectory` these options mean."""
        opts = dict(zip(self.args[::2], self.args[1::2], strict=True))
        name = opts.get("--trajectory", "paper")
        return {
            "name": name,
            "waypoints_file": opts.get("--waypoints"),
            "altitude_m": float(opts.get("--altitude", 1.0)),
            "radius_m": float(opts.get("--radius", 1.0)),
            "period_s": float(opts.get("--period", 10.0)),
            "speed_m_s": float(opts.get("--speed", 0.5)),
        }


def routes(workdir: Path) -> dict[str, Route]:
    """The benchmark's routes: hover, the paper's, a waypoint route, a figure-eight."""
    wp = workdir / "route.txt"
    wp.parent.mkdir(parents=True, exist_ok=True)
    wp.write_text("0 0 1\n2 0 1.5\n2 2 1\n0 2 1.5\n0 0 1\n", encoding="utf-8")
    return {
        "hover": Route("hover", ("--trajectory", "hover"), 20.0, (10.0, 20.0)),
        "paper": Route("paper", ("--trajectory", "paper"), 25.0, (15.0, 25.0)),
        "waypoints": Route(
            "waypoints",
            # 11.8 s through the points, 2.0 m/s at most; then 4 s of hold at the end
            ("--trajectory", "waypoints", "--waypoints", str(wp), "--speed", "0.7"),
            16.0,
            (0.0, 16.0),
        ),
        # x = 2 sin(ωt), y = 1 sin(2ωt), period 10 s: 1.78 m/s at the crossing
        "lissajous": Route(
            "lissajous",
            ("--trajectory", "lissajous", "--radius", "2", "--period", "10"),
            20.0,
            (5.0, 20.0),
        ),
    }


@dataclass
class Flight:
    """A flown route: where and when it was anchored (PX4's local frame and clock), the settings
    that rebuild its reference, the ULog, and what the flyer reported."""

    anchor: Anchor
    trajectory: dict[str, Any]
    takeoff_s: float
    ramp_s: float
    ulog: Path
    window_s: tuple[float, float]
    report: dict[str, Any] = field(default_factory=dict)

    def reference_ned(self, t_px4_s: Array) -> Array:
        """The reference position (NED, m) at PX4 times (s since boot)."""
        return reference_ned(self.trajectory, self.takeoff_s, self.ramp_s, self.anchor, t_px4_s)


@dataclass(frozen=True)
class Figures:
    """What the ULog says of a flight over its window (m, degrees)."""

    rms_estimate_m: float
    rms_truth_m: float
    max_tilt_deg: float
    estimate_vs_truth_m: float
    samples: int


def _newest_ulog(px4: Px4Sitl) -> Path:
    """The ULog of this flight: PX4 logs from boot (one instance flies once), closed when the
    vehicle disarms or PX4 stops."""
    logs = px4.ulogs()
    if not logs:
        raise RuntimeError(f"PX4 wrote no ULog in {px4.workdir}")
    return logs[-1]


def fly_ours(
    px4: Px4Sitl,
    route: Route,
    workdir: Path,
    extra: tuple[str, ...] = (),
    timeout_s: float = 240.0,
    nice: int = 0,
    flight_log: bool = True,
) -> Flight:
    """``vt-offboard fly --arm --wait-landed`` along ``route`` (its Bridge, in a subprocess:
    :mod:`tests.px4.fly_bridge`, at ``nice`` where permitted); stops PX4 to close its ULog.

    ``flight_log``: as a user flies, with our flight log (``--log``) in
    ``workdir/ours-ROUTE-log`` (the report's ``log_path``); False: ``--no-log``."""
    out = workdir / f"ours-{route.name}.json"
    log = ("--log", str(workdir / f"ours-{route.name}-log")) if flight_log else ("--no-log",)
    cmd = [
        *realtime_prefix(nice),
        sys.executable,
        "-m",
        "tests.px4.fly_bridge",
        str(out),
        "--connect",
        px4.connect,
        "--arm",
        "--wait-landed",
        "--duration",
        f"{route.duration_s:g}",
        # 50 Hz of PX4's clock (100 Hz of wall time at 2x): a third less CPU than the default
        # 100 Hz, which matters on a loaded 2-core machine; PX4's ~90 ms rate delay dominates
        "--rate-hz",
        "50",
        # the supervisor's stale limit is in PX4's time: at 2x, the default 0.2 s would be 0.1 s
        # of wall time, a scheduling hiccup on a loaded machine; 0.4 s keeps 0.2 s of wall time
        "--stale-s",
        f"{0.2 * px4.speed:g}",
        *log,
        *route.args,
        *extra,
    ]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s, check=False)
    px4.stop()
    if r.returncode != 0 or not out.is_file():
        raise RuntimeError(f"the flight failed ({r.returncode}):\n{r.stdout}\n{r.stderr[-3000:]}")
    data = json.loads(out.read_text(encoding="utf-8"))
    return Flight(
        Anchor(
            tuple(data["anchor"]["origin_enu"]), data["anchor"]["yaw_enu"], data["anchor"]["t0_s"]
        ),
        data["trajectory"],
        float(data["flight"]["takeoff_s"]),
        float(data["flight"]["ramp_s"]),
        _newest_ulog(px4),
        route.window_s,
        data["report"],
    )


def fly_px4_cascade(
    px4: Px4Sitl,
    route: Route,
    takeoff_s: float = 5.0,
    ramp_s: float = 4.0,
    rate_hz: float = 50.0,
    timeout_s: float = 240.0,
    drag_ff_per_s: float = 0.0,
) -> Flight:
    """PX4's own cascade along ``route``: SET_POSITION_TARGET_LOCAL_NED with p, v, a; yaw held.

    The reference is the bridge's (anchored at the vehicle, x along its heading; the same
    transfer and ramp), streamed at ``rate_hz`` in PX4's clock; then AUTO.LAND until disarmed.
    ``drag_ff_per_s`` (1/s): the drag feed-forward added to the acceleration
    (:func:`tests.peers.cascade.send_reference_target`; SIH_KDV / SIH_MASS = 1 is SIH's drag).
    """
    ctrl = build_controller(g=9.80665)
    traj = build_trajectory(**route.trajectory_settings())  # type: ignore[arg-type]
    law = FlightLaw(ctrl, traj, FlightConfig(takeoff_s=takeoff_s, ramp_s=ramp_s))
    link = Link(open_transport(px4.connect), system_id=246)
    s = Session(link)
    try:
        s.discover(10.0)
        assert s.telem is not None
        s.set_interval(mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 50.0)
        s.set_interval(mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, 50.0)
        deadline = time.monotonic() + 10.0
        while not (s.telem.est.has_position and s.telem.est.has_attitude):
            if time.monotonic() > deadline:
                raise RuntimeError("PX4 sent no position estimate")
            s.spin(0.02)
        e = s.telem.est
        t_start = s.telem.clock.now(time.monotonic())
        law.start(t_start, e.position_ned, e.q_wxyz)
        yaw_ned = math.pi / 2 - law.anchor.yaw_enu if law.anchor else 0.0
        state = {"next": -math.inf, "flying": False, "t0": t_start}
        t_end = route.duration_s + takeoff_s

        def send(_new: bool, _recv: float, wall: float) -> None:
            assert s.telem is not None
            assert s.info is not None
            now = s.telem.clock.now(wall)
            if now < state["next"]:
                return
            state["next"] = now + 1.0 / rate_hz
            if not state["flying"]:
                # hold the start point until armed: the clock starts at arming (as the bridge's)
                law.start(now, e.position_ned, e.q_wxyz)
            send_reference_target(s, law, now, yaw_ned, drag_ff_per_s)

        s.on_pass = send
        end = time.monotonic() + 1.2 / max(s.telem.clock.rate, 1e-3)
        while time.monotonic() < end:
            s.spin(0.005)
        offboard.set_offboard_mode(s, "px4")
        offboard.arm(s)
        state["flying"] = True
        deadline = time.monotonic() + timeout_s
        while True:
            s.spin(0.005)
            now = s.telem.clock.now(time.monotonic())
            assert law.anchor is not None
            if now - law.anchor.t0_s >= t_end:
                break
            if time.monotonic() > deadline:
                raise RuntimeError("the PX4 cascade flight did not finish in time")
            hb = s.telem.heartbeat
            flying = hb is not None and hb.armed and offboard.is_offboard("px4", hb.custom_mode)
            if hb is not None and now - law.anchor.t0_s > 3.0 and not flying:
                mode = offboard.mode_name("px4", hb.custom_mode)
                raise RuntimeError(f"PX4 left the flight (armed {hb.armed}, mode {mode})")
        s.on_pass = None
        offboard.request_mode(s, "px4", "land")
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline:
            s.spin(0.02)
            hb = s.telem.heartbeat
            if hb is not None and not hb.armed:
                break
    finally:
        link.close()
    px4.stop()
    assert law.anchor is not None
    return Flight(
        law.anchor,
        route.trajectory_settings(),
        takeoff_s,
        ramp_s,
        _newest_ulog(px4),
        route.window_s,
    )


def _topic(ulog: ULog, name: str) -> dict[str, Array]:
    for d in ulog.data_list:
        if d.name == name and d.multi_id == 0:
            return d.data  # type: ignore[no-any-return]
    raise KeyError(f"topic {name} not in the ULog")


def _tilt_deg(att: dict[str, Array]) -> Array:
    """Angle between the body z axis and the vertical (deg) of ``q`` (FRD → NED)."""
    x, y = att["q[1]"], att["q[2]"]
    return np.degrees(np.arccos(np.clip(1 - 2 * (x * x + y * y), -1.0, 1.0)))


def ulog_figures(flight: Flight) -> Figures:
    """RMS error against the estimate and the truth over the window, max tilt (from the ULog)."""
    u = ULog(str(flight.ulog))
    est = _topic(u, "vehicle_local_position")
    tru = _topic(u, "vehicle_local_position_groundtruth")
    att = _topic(u, "vehicle_attitude_groundtruth")
    armed = _topic(u, "actuator_armed")
    t_arm = float(armed["timestamp"][np.argmax(armed["armed"] > 0)]) * 1e-6
    te, tt = est["timestamp"] * 1e-6, tru["timestamp"] * 1e-6
    pe = np.stack([est[k] for k in "xyz"], axis=1).astype(float)
    pt = np.stack([tru[k] for k in "xyz"], axis=1).astype(float)
    # the two frames' origins differ: align by the mean offset at rest before arming
    rest = (te < t_arm - 0.5) & (te > te[0] + 1.0)
    if rest.sum() < 10:
        rest = te < t_arm
    pt_at_e = np.stack([np.interp(te[rest], tt, pt[:, i]) for i in range(3)], axis=1)
    offset = (pe[rest] - pt_at_e).mean(axis=0)
    # the window on the route's clock, in PX4's: t_route = t − t0 − takeoff
    w0, w1 = (w + flight.anchor.t0_s + flight.takeoff_s for w in flight.window_s)
    sel = (te >= w0) & (te <= w1)
    t_px4 = te[sel]
    if not sel.any():
        nan = math.nan
        return Figures(nan, nan, nan, nan, 0)
    ref = flight.reference_ned(t_px4)
    est_at = pe[sel]
    tru_at = np.stack([np.interp(t_px4, tt, pt[:, i]) for i in range(3)], axis=1) + offset
    err_e = np.linalg.norm(est_at - ref, axis=1)
    err_t = np.linalg.norm(tru_at - ref, axis=1)
    ta = att["timestamp"] * 1e-6
    tilt = _tilt_deg(att)[(ta >= t_arm) & (ta <= w1)]
    return Figures(
        float(np.sqrt(np.mean(err_e**2))),
        float(np.sqrt(np.mean(err_t**2))),
        float(tilt.max()) if tilt.size else math.nan,
        float(np.sqrt(np.mean(np.sum((est_at - tru_at) ** 2, axis=1)))),
        int(sel.sum()),
    )
