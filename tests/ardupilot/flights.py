"""``vt-offboard fly`` against ArduCopter SITL, and the figures of a flight from ArduCopter's log.

One ArduCopter boot serves a sequence of flights (:func:`fly`), each ``vt-offboard fly`` in a
subprocess on SERIAL0 while the tests' ground station (:mod:`tests.ardupilot.gcs`) on SERIAL1
watches, and acts where a test says (``pilot``). Between flights the vehicle is brought back to
the ground and disarmed, by ArduCopter's own LAND after our hand-over, or, when a flight left it
in the air, by the ground station's LAND (said in :attr:`Flight.notes`); a flight is never flown
again.

:func:`route_figures` measures a flight from the dataflash log alone, against the reference the
bridge was asked to fly (rebuilt from the anchor and the settings in its ``flight.npz``): RMS
error against EKF3's estimate (``XKF1`` core 0, the LOCAL_POSITION_NED the bridge flew on) and
against the simulator's truth (``SIM2``, moved into the EKF origin's frame by the offset between
the two while the vehicle stood at arming: they have different origins).

:func:`fly_ardupilot_cascade` flies ArduCopter's own position controller along the same
reference (GUIDED, SET_POSITION_TARGET_LOCAL_NED with position, velocity and acceleration), for
the benchmark: :class:`CascadeFlight` is measured by the same :func:`route_figures`.
"""

from __future__ import annotations

import math
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray
from pymavlink.dialects.v20 import common as mavlink

from tests.ardupilot.gcs import GUIDED, LAND, GroundStation, mode_name
from tests.ardupilot.records import Dataflash
from tests.ardupilot.sitl import ArduCopterSitl
from tests.peers.cascade import reference_ned, send_reference_target
from tests.peers.tlog import TlogFrame, read_tlog
from vt_offboard.config import build_controller, build_trajectory
from vt_offboard.flight import Anchor, FlightConfig, FlightLaw
from vt_offboard.flightlog import read_flight_log
from vt_offboard.frames import enu_to_ned
from vt_offboard.mavlink import offboard
from vt_offboard.mavlink.link import Link, open_transport
from vt_offboard.mavlink.session import Session

Array = NDArray[np.float64]

#: ArduPilot time is exact at -s 4 (README: the whole flight gave the same numbers in ArduPilot
#: time as at -s 1, with setpoints paced at 50 Hz of ArduPilot time)
SPEED = 4.0
#: fly's --rate-hz, in ArduPilot's time: the README's -s 4 check flew at 50 Hz (200 Hz of wall
#: time); 100 Hz would be 400 Hz of wall time each way on a shared 2-core machine
RATE_HZ = 50.0
#: instances 3-5 are this folder's (README: every port +10·N)
INSTANCE = 3
OURS, GCS_ID = 245, 255  # the bridge's MAVLink system id (its default), the ground station's
EXIT_OK, EXIT_REFUSED, EXIT_TAKEN_OVER = 0, 5, 7
#: ArduPilot seconds a landing may take, from 1-2 m (README: 4.4 s to touch-down, 2.1 s more to
#: the disarm), with room
LANDING_AP_S = 40.0


@dataclass
class Flight:
    """One run of ``vt-offboard fly``: its exit, output and log directory, ArduPilot's time from
    its start to the disarm after it, what the ground station heard and did meanwhile."""

    name: str
    args: tuple[str, ...]
    returncode: int
    output: str
    log_dir: Path
    t_start_s: float  # ArduPilot s, as the ground station last heard it when fly started
    t_end_s: float  # ArduPilot s when the vehicle was on the ground and disarmed again
    #: ArduCopter's HEARTBEATs the ground station heard meanwhile: (ArduPilot s, mode, base_mode)
    heartbeats: list[tuple[float, int, int]]
    #: what the ground station did (ArduPilot s as it last heard it just before): name -> time
    events: dict[str, float] = field(default_factory=dict)
    acks: dict[str, int] = field(default_factory=dict)
    #: what went wrong on the test's side of the flight (fly exited early, …): empty when nothing
    problem: str = ""
    notes: list[str] = field(default_factory=list)

    @cached_property
    def log(self) -> Any:
        """The bridge's flight log (``flight.npz``); None when it wrote none."""
        try:
            return read_flight_log(self.log_dir)
        except Exception:  # the verdicts say what is missing
            return None

    @property
    def report(self) -> dict[str, Any]:
        """The flight report in ``flight.npz``'s meta (empty when there is none)."""
        return dict(self.log.meta.get("report", {})) if self.log is not None else {}

    @cached_property
    def tlog(self) -> list[TlogFrame]:
        """Every frame of our tlog (``flight.tlog``), pymavlink's reader."""
        path = self.log_dir / "flight.tlog"
        return read_tlog(path) if path.is_file() else []

    def anchor(self) -> Anchor:
        """Where and when (ArduPilot s) the route was anchored, from ``flight.npz``."""
        if self.log is None or "anchor" not in self.log.meta:
            raise AssertionError(f"{self.name}: no anchor in the flight log\n{self.output[-2000:]}")
        a = self.log.meta["anchor"]
        return Anchor(tuple(a["origin_enu"]), float(a["yaw_enu"]), float(a["t0_s"]))

    def takeoff_s(self) -> float:
        """The transfer before the route (s), as flown."""
        return float(self.log.meta["flight"]["takeoff_s"])

    def describe(self) -> str:
        """What a failed verdict shows: exit, outcome and reason, notes, fly's last words."""
        r = self.report
        return (
            f"{self.name}: fly exit {self.returncode}, outcome {r.get('outcome')!r} "
            f"({r.get('reason')!r}); {'; '.join([self.problem, *self.notes]).strip('; ')}\n"
            f"fly said: {self.output[-2500:]}"
        )

    def reference_ned(self, t_s: Array) -> Array:
        """The reference position (NED in EKF3's origin frame, m) at ArduPilot times ``t_s``."""
        trajectory = self.args[self.args.index("--trajectory") + 1]
        fc = self.log.meta["flight"]
        takeoff, ramp = float(fc["takeoff_s"]), float(fc["ramp_s"])
        return reference_ned({"name": trajectory}, takeoff, ramp, self.anchor(), t_s)


Pilot = Callable[[GroundStation, "subprocess.Popen[bytes]", Flight], None]


def fly(
    sitl: ArduCopterSitl,
    name: str,
    args: tuple[str, ...],
    log_dir: Path,
    pilot: Pilot | None = None,
    route_s: float = 30.0,
) -> Flight:
    """``vt-offboard fly --arm`` with ``args`` on ``sitl``'s SERIAL0, its ground station
    watching (and ``pilot`` acting, if given); then, until the vehicle is disarmed on the
    ground. ``route_s``: ArduPilot seconds the flight should take at most (its deadlines)."""
    gcs = sitl.gcs
    assert gcs is not None
    cmd = [
        sys.executable,
        *("-m", "vt_offboard.cli", "fly", "--connect", sitl.connect, "--autopilot", "ardupilot"),
        *("--arm", "--rate-hz", f"{RATE_HZ:g}", "--no-plots", "--quiet"),
        # the supervisor's stale limit is in ArduPilot's time: at -s 4 its default 0.2 s would
        # be 50 ms of wall time, a scheduling hiccup on a loaded machine; 0.8 s keeps 0.2 s
        *("--stale-s", f"{0.2 * sitl.speed:g}"),
        *("--log", str(log_dir)),
        *args,
    ]
    hb0 = len(gcs.heard.heartbeat_log)
    out_path = log_dir.with_name(log_dir.name + ".out")
    flight = Flight(name, args, -1, "", log_dir, gcs.ap_time_s(), math.nan, [])
    with out_path.open("wb") as out:
        proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT)
        try:
            if pilot is not None:
                try:
                    pilot(gcs, proc, flight)
                except AssertionError as exc:  # the flight's failure, for its test to show
                    flight.problem = str(exc)
            gcs.wait_exit(proc, route_s / sitl.speed + 60.0)
        finally:
            if proc.poll() is None:
                proc.kill()
                flight.notes.append("fly did not exit in time: killed")
            flight.returncode = proc.wait(timeout=30)
    flight.output = out_path.read_text(errors="replace")
    _back_on_the_ground(sitl, gcs, flight)
    flight.t_end_s = gcs.ap_time_s()
    flight.heartbeats = gcs.heard.heartbeat_log[hb0:]
    return flight


def _back_on_the_ground(sitl: ArduCopterSitl, gcs: GroundStation, flight: Flight) -> None:
    """Until the vehicle is disarmed; one left in the air in another mode than LAND (a failed
    flight) is landed by the ground station first, and that is noted."""
    gcs.spin(1.5 / sitl.speed + 0.1)  # the next HEARTBEAT (1 Hz of ArduPilot's time)
    if gcs.heard.armed and gcs.heard.custom_mode != LAND:
        flight.notes.append(
            f"fly left the vehicle armed in {mode_name(gcs.heard.custom_mode)}: "
            "the ground station landed it"
        )
        flight.events.setdefault("gcs_land", gcs.ap_time_s())
        flight.acks.setdefault("gcs_land", gcs.set_mode(LAND))
    gcs.wait(
        f"the disarm after {flight.name}",
        lambda h: not h.armed,
        LANDING_AP_S / sitl.speed + 20.0,
    )


def wait_armed_guided(gcs: GroundStation, proc: subprocess.Popen[bytes], timeout_s: float) -> float:
    """Until ArduCopter's HEARTBEAT says armed in GUIDED (fly has the vehicle); ArduPilot's time
    then. AssertionError when fly exits first."""
    return gcs.wait_flying(
        proc,
        "armed in GUIDED",
        lambda h: h.armed and h.custom_mode == GUIDED,
        timeout_s,
        before="the vehicle was flying",
    )


class Flown(Protocol):
    """What :func:`route_figures` and :func:`armed_at` need of a flight, ours or ArduCopter's."""

    name: str
    t_start_s: float
    t_end_s: float

    def anchor(self) -> Anchor:
        """Where and when (ArduPilot s) the route was anchored."""
        ...

    def takeoff_s(self) -> float:
        """The transfer before the route (s)."""
        ...

    def reference_ned(self, t_s: Array) -> Array:
        """The reference position (NED in EKF3's origin frame, m) at ArduPilot times."""
        ...


@dataclass
class CascadeFlight:
    """ArduCopter's own controller along a route (:func:`fly_ardupilot_cascade`)."""

    name: str
    trajectory: dict[str, Any]
    anchor_: Anchor
    takeoff: float
    ramp_s: float
    t_start_s: float  # ArduPilot s: the client saw the estimate, before GUIDED and arming
    t_end_s: float  # ArduPilot s: disarmed after the landing

    def anchor(self) -> Anchor:
        """Where and when (ArduPilot s) the route was anchored (route clock 0 at t0 + takeoff)."""
        return self.anchor_

    def takeoff_s(self) -> float:
        """The transfer before the route (s), as in the reference."""
        return self.takeoff

    def reference_ned(self, t_s: Array) -> Array:
        """The reference position (NED in EKF3's origin frame, m) at ArduPilot times ``t_s``."""
        return reference_ned(self.trajectory, self.takeoff, self.ramp_s, self.anchor_, t_s)


def fly_ardupilot_cascade(
    sitl: ArduCopterSitl,
    name: str,
    trajectory: dict[str, Any],
    duration_s: float,
    takeoff_s: float = 5.0,
    ramp_s: float = 4.0,
    rate_hz: float = RATE_HZ,
    drag_ff_per_s: float = 0.0,
    hold_s: float = 5.0,
) -> CascadeFlight:
    """ArduCopter's own position controller along ``trajectory`` for ``duration_s`` of route
    clock, on SERIAL0 (where ``fly`` would be): GUIDED, arm, 1.5 s at rest (the truth's offset,
    :func:`truth_offset_ned`), NAV_TAKEOFF to the route's start height (position targets are
    ignored while landed: README), then SET_POSITION_TARGET_LOCAL_NED with position, velocity
    and acceleration (:func:`tests.peers.cascade.send_reference_target`) at ``rate_hz`` of
    ArduPilot's time: ``hold_s`` at the route's start point, then the route; then LAND until
    disarmed. The reference is the bridge's (anchored at the vehicle on the ground, x along its
    heading; the same route and ramp); the transfer (``takeoff_s``) is ArduCopter's take-off
    instead, so the route clock starts when the hold ends. RuntimeError when ArduCopter leaves
    the flight or a step does not finish in time."""
    law = FlightLaw(
        build_controller(g=9.80665),
        build_trajectory(**trajectory),
        FlightConfig(takeoff_s=takeoff_s, ramp_s=ramp_s),
    )
    link = Link(open_transport(sitl.connect), system_id=246)
    s = Session(link)
    wall_s = max(60.0, 4 * (duration_s + takeoff_s + hold_s + 40.0) / sitl.speed)
    give_up = time.monotonic() + wall_s

    def spin_until(what: str, done: Callable[[], bool]) -> None:
        while not done():
            if time.monotonic() > give_up:
                raise RuntimeError(f"ArduCopter's own flight: {what} not within {wall_s:.0f} s")
            s.spin(0.005)

    try:
        s.discover(10.0)
        telem = s.telem
        assert telem is not None
        for msg_id in (
            mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
            mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
            mavlink.MAVLINK_MSG_ID_ATTITUDE,
        ):
            s.set_interval(msg_id, 50.0)
        e = telem.est
        spin_until("a position estimate", lambda: e.has_position and e.has_attitude)

        def now() -> float:
            return telem.clock.now(time.monotonic())

        t_start = now()
        ground = law.start(t_start, e.position_ned, e.q_wxyz)
        yaw_ned = math.pi / 2 - ground.yaw_enu
        # the route's start point (route clock 0): its height above the ground point
        start_ned = enu_to_ned(law.reference(t_start + takeoff_s).position)
        climb_m = float(e.position_ned[2] - start_ned[2])
        offboard.set_offboard_mode(s, "ardupilot")
        offboard.arm(s)
        t_arm = now()
        spin_until("1.5 s at rest after arming", lambda: now() >= t_arm + 1.5)
        s.command("NAV_TAKEOFF", mavlink.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, math.nan, 0, 0, climb_m))
        spin_until(
            f"the take-off to {climb_m:.2f} m",
            lambda: e.position_ned[2] <= start_ned[2] + 0.1,
        )
        state = {"next": -math.inf, "route": False}

        def send(_new: bool, _recv: float, wall: float) -> None:
            t = telem.clock.now(wall)
            if t < state["next"]:
                return
            state["next"] = t + 1.0 / rate_hz
            if not state["route"]:
                # hold the route's start point: the route clock starts when the hold ends
                law.anchor = Anchor(ground.origin_enu, ground.yaw_enu, t - takeoff_s)
            send_reference_target(s, law, t, yaw_ned, drag_ff_per_s)

        s.on_pass = send
        t_hold = now()
        spin_until(f"{hold_s:g} s of hold", lambda: now() >= t_hold + hold_s)
        state["route"] = True
        assert law.anchor is not None
        t_route_end = law.anchor.t0_s + takeoff_s + duration_s

        def route_done() -> bool:
            hb = telem.heartbeat
            if hb is not None and not (hb.armed and hb.custom_mode == GUIDED):
                mode = mode_name(hb.custom_mode)
                raise RuntimeError(f"ArduCopter left the flight (armed {hb.armed}, mode {mode})")
            return now() >= t_route_end

        spin_until("the route", route_done)
        s.on_pass = None
        offboard.request_mode(s, "ardupilot", "land")
        spin_until(
            "the disarm after LAND",
            lambda: telem.heartbeat is not None and not telem.heartbeat.armed,
        )
        t_end = now()
        anchor = law.anchor
    finally:
        link.close()
    return CascadeFlight(name, trajectory, anchor, takeoff_s, ramp_s, t_start, t_end)


@dataclass(frozen=True)
class Figures:
    """A flight over a window of its route, from the dataflash log (m)."""

    rms_estimate_m: float
    rms_truth_m: float
    rms_estimate_vs_truth_m: float
    max_estimate_vs_truth_m: float
    samples: int
    window_s: tuple[float, float]  # ArduPilot s


def truth_offset_ned(df: Dataflash, t_arm_s: float, rest_s: float = 1.0) -> Array:
    """EKF3's origin frame minus the truth's (home) frame, NED (m): the mean of XKF1 − SIM2 over
    ``rest_s`` of ArduPilot time from ``t_arm_s``, while the vehicle still stands (AssertionError
    when the truth moved by more than 1 cm then: no honest offset)."""
    est = df.msg("XKF1", t_arm_s, t_arm_s + rest_s)
    core0 = est["C"] == 0
    te = est["t_s"][core0]
    pe = np.stack([est[k][core0] for k in ("PN", "PE", "PD")], axis=1)
    tru = df.msg("SIM2", t_arm_s - 0.1, t_arm_s + rest_s + 0.1)
    pt = np.stack([tru[k] for k in ("PN", "PE", "PD")], axis=1)
    if te.size < 3 or pt.shape[0] < 10:
        raise AssertionError(f"too few samples at rest after arming ({te.size} XKF1)")
    moved = float(np.max(np.linalg.norm(pt - pt[0], axis=1)))
    if moved > 0.01:
        raise AssertionError(
            f"the vehicle moved {moved * 100:.1f} cm in its first {rest_s} s armed"
        )
    pt_at = np.stack([np.interp(te, tru["t_s"], pt[:, i]) for i in range(3)], axis=1)
    offset: Array = (pe - pt_at).mean(axis=0)
    return offset


def route_figures(
    flight: Flown, df: Dataflash, t_arm_s: float, window: tuple[float, float]
) -> Figures:
    """RMS error over ``window`` (s of the route's clock: 0 where the route begins, after the
    transfer) against EKF3's estimate and against the truth, and the estimate's error."""
    a = flight.anchor()
    w0, w1 = (w + a.t0_s + flight.takeoff_s() for w in window)
    est = df.msg("XKF1", w0, w1)
    core0 = est["C"] == 0
    te = est["t_s"][core0]
    if te.size == 0:
        nan = math.nan
        return Figures(nan, nan, nan, nan, 0, (w0, w1))
    pe = np.stack([est[k][core0] for k in ("PN", "PE", "PD")], axis=1)
    tru = df.msg("SIM2", w0 - 0.1, w1 + 0.1)
    offset = truth_offset_ned(df, t_arm_s)
    pt = np.stack([np.interp(te, tru["t_s"], tru[k]) for k in ("PN", "PE", "PD")], axis=1) + offset
    ref = flight.reference_ned(te)
    err_e = np.linalg.norm(pe - ref, axis=1)
    err_t = np.linalg.norm(pt - ref, axis=1)
    diff = np.linalg.norm(pe - pt, axis=1)
    return Figures(
        float(np.sqrt(np.mean(err_e**2))),
        float(np.sqrt(np.mean(err_t**2))),
        float(np.sqrt(np.mean(diff**2))),
        float(diff.max()),
        int(te.size),
        (w0, w1),
    )


def max_tilt_deg(df: Dataflash, t0_s: float, t1_s: float) -> float:
    """The largest true tilt (deg) between ``t0_s`` and ``t1_s`` (ArduPilot s): the angle of the
    body z axis from the vertical, ``acos(cos roll · cos pitch)``, from the simulator's ``SIM``
    (nan when there is none)."""
    sim = df.msg("SIM", t0_s, t1_s)
    if sim["t_s"].size == 0:
        return math.nan
    c = np.cos(np.radians(sim["Roll"])) * np.cos(np.radians(sim["Pitch"]))
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))).max())


def armed_at(df: Dataflash, flight: Flown) -> float:
    """When ArduCopter armed for ``flight`` (ArduPilot s): its ARM message (ArmState 1) in the
    flight's time, or where the log begins when it began in it (the log starts at the first
    arming, LOG_DISARMED 0, and the ARM message of that arming precedes it)."""
    arm = df.msg("ARM", flight.t_start_s, flight.t_end_s)
    ups = arm["t_s"][arm["ArmState"] == 1]
    if ups.size:
        return float(ups[0])
    first = df.columns["SIM2"]["t_s"]
    if first.size and flight.t_start_s <= first[0] <= flight.t_end_s:
        return float(first[0])
    raise AssertionError(f"{flight.name}: ArduCopter's log shows no arming in this flight")
