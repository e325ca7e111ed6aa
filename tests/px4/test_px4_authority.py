"""The pilot always wins, against the real PX4 v1.16 SIH: when the vehicle leaves OFFBOARD for a
reason the bridge did not command (a ground station's mode switch, a kill switch), ``vt-offboard
fly`` sends no further setpoint and no command, and exits 7 ("taken over"); and its own
hand-over at the end of a route leaves no silence PX4 could take for a lost link, also over a
link that loses a third of its datagrams each way.

The verdicts come from what PX4 did and said, never from our code about itself:

- PX4's ULog (pyulog): ``vehicle_status`` (nav_state, arming_state, failsafe; each mode change
  at its ``nav_state_timestamp``), ``failsafe_flags``, and ``vehicle_command`` (every command
  PX4 received, with the system that sent it: ours is 245, the ground station's 255);
- PX4's HEARTBEATs, heard by the ground station on PX4's GCS link;
- the bytes our tlog recorded (``DIR/flight.tlog``, pymavlink's reader): what we sent, and when
  relative to PX4's HEARTBEATs there. Its clock is wall time: PX4's time is mapped onto it by
  the ``time_boot_ms`` PX4's own messages carried (:class:`tests.peers.tlog.BootClock`), and a
  wall-time span becomes PX4 time by PX4's measured speed there, so the loop-period limits are
  in PX4's time at any ``-s``.

Each test flies once, on a fresh PX4 (instances 7–9, out of the other PX4 tests' way), PX4 and
the bridge at nice −10 where permitted; a failed flight is reported, never flown again. The
ground station is a second MAVLink client (system 255, MAV_TYPE_GCS) on PX4's GCS link
(:mod:`tests.px4.gcs`). Every wait has a deadline. Skipped, with the reason, where
``../shared/peers/px4-sitl`` is absent. About 45 s each.
"""

from __future__ import annotations

import itertools
import socket
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink
from pyulog import ULog  # type: ignore[import-untyped]

from tests.lossy_relay import LossyRelay
from tests.peers.tlog import BootClock, TlogFrame, autopilot_heartbeats, read_tlog, sent_by
from tests.px4.gcs import PX4_MAIN_AUTO, PX4_MAIN_OFFBOARD, PX4_SUB_LOITER, GroundStation, px4_mode
from tests.px4.records import (
    ARMING_ARMED,
    NAV_AUTO_LAND,
    NAV_AUTO_LOITER,
    NAV_OFFBOARD,
    StatusChange,
    px4_commands,
    px4_timeline,
    topic,
)
from tests.px4.sitl import Px4Sitl, px4_missing_reason, realtime_prefix, start_px4
from vt_offboard.flightlog import read_flight_log

pytestmark = [
    pytest.mark.px4,
    pytest.mark.skipif(px4_missing_reason() is not None, reason=str(px4_missing_reason())),
]

SPEED = 1.0  # real time: the tlog's wall clock and PX4's agree but for the measured drift
NICE = -10
#: ``fly``'s --rate-hz (its default): one loop period is 1 / RATE_HZ of PX4's time
RATE_HZ = 100.0
OURS, GCS_ID = 245, 255  # the bridge's MAVLink system id (its default), the ground station's
EXIT_TAKEN_OVER = 7
DURATION_S, TAKEOFF_S = 12.0, 5.0  # the paper route's time, after fly's default 5 s transfer
#: when the pilot acts: PX4 seconds after arming, on the route (past the transfer and the ramp)
PILOT_AT_S = TAKEOFF_S + 5.0
#: what ``fly`` sends that is not a HEARTBEAT counts as "sent" (setpoints, commands, requests)
HEARTBEAT = "HEARTBEAT"


@dataclass
class Watch:
    """What the ground station heard during a flight: PX4's HEARTBEATs (PX4 s, custom_mode,
    base_mode) and the results of its commands."""

    heartbeats: list[tuple[float, int, int]] = field(default_factory=list)
    acks: dict[str, int] = field(default_factory=dict)


@dataclass
class Flight:
    """One flight: fly's exit code and output, PX4's ULogs, our tlog, the ground station's."""

    returncode: int
    stderr: str
    ulog: ULog
    ulogs: list[Path]
    tlog: list[TlogFrame]
    px4_system: int
    log_dir: Path
    watch: Watch

    def outcome(self) -> str:
        """The flight report's outcome in ``flight.npz`` (what went wrong when there is none)."""
        try:
            return str(read_flight_log(self.log_dir).meta["report"]["outcome"])
        except Exception as exc:  # the verdict says what it found
            return f"<no report: {exc}>"


def _fly_command(connect: str, log_dir: Path, duration_s: float) -> list[str]:
    return [
        *realtime_prefix(NICE),
        sys.executable,
        *("-m", "vt_offboard.cli", "fly", "--connect", connect, "--arm"),
        *("--trajectory", "paper", "--duration", f"{duration_s:g}"),
        *("--rate-hz", f"{RATE_HZ:g}", "--stale-s", f"{0.2 * SPEED:g}"),
        *("--log", str(log_dir)),
    ]


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _flight(
    tmp_path: Path,
    pilot: Callable[[GroundStation, subprocess.Popen[bytes], Watch], None],
    relay_loss: float | None = None,
    duration_s: float = DURATION_S,
) -> Flight:
    """Fly the paper route once on a fresh PX4 with a ground station beside it; ``pilot`` acts
    (or only watches) and must leave the vehicle disarmed. PX4 is stopped (its ULog closed)."""
    log_dir = tmp_path / "fly"
    with start_px4(tmp_path, instance=7, speed=SPEED, tries=3, nice=NICE) as px4:
        relay = _relay(px4, relay_loss) if relay_loss is not None else None
        connect = f"udpin:127.0.0.1:{relay.client[1]}" if relay and relay.client else px4.connect
        err_path = tmp_path / "fly.err"
        watch = Watch()
        returncode: int | None = None
        try:
            with GroundStation(px4.instance) as gcs, err_path.open("wb") as err:

                def note(m: Any, _wall: float) -> None:
                    if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1:
                        watch.heartbeats.append((gcs.px4_time_s(), m.custom_mode, m.base_mode))

                gcs.on_message = note
                gcs.wait("PX4's HEARTBEAT", lambda h: h.heartbeats > 0, 20.0)
                proc = subprocess.Popen(
                    _fly_command(connect, log_dir, duration_s),
                    # the test's own working directory (tests/conftest.py), never the checkout
                    stdout=subprocess.DEVNULL,
                    stderr=err,
                )
                try:
                    pilot(gcs, proc, watch)
                finally:
                    if proc.poll() is None:
                        proc.kill()
                    returncode = proc.wait(timeout=30)
        finally:
            if relay is not None:
                relay.close()
                print(f"relay: {relay.counts}")
        px4.stop()
        stderr = err_path.read_text(errors="replace")
        ulogs = px4.ulogs()
        px4_system = px4.instance + 1
    if not ulogs:
        pytest.fail(f"PX4 wrote no ULog; fly said:\n{stderr[-3000:]}")
    assert returncode is not None
    ulog = ULog(str(ulogs[0]), ["vehicle_status", "vehicle_command", "failsafe_flags"])
    tlog = log_dir / "flight.tlog"
    frames = read_tlog(tlog) if tlog.is_file() else []
    return Flight(returncode, stderr, ulog, ulogs, frames, px4_system, log_dir, watch)


def _relay(px4: Px4Sitl, loss: float) -> LossyRelay:
    """A seeded relay between fly (udpin on a free port) and PX4's onboard link: it listens
    where PX4 sends (14540+N) and sends to where PX4 listens (14580+N)."""
    return LossyRelay(
        upstream=("127.0.0.1", 14580 + px4.instance),
        loss_up=loss,
        loss_down=loss,
        seed=20240607,
        autopilot_side=("127.0.0.1", px4.offboard_port),
        client=("127.0.0.1", _free_udp_port()),
    ).start()


def _wait_armed_offboard(gcs: GroundStation, proc: subprocess.Popen[bytes]) -> float:
    """Until PX4's HEARTBEAT says armed in OFFBOARD (fly has taken the vehicle); PX4's time."""
    return gcs.wait_flying(
        proc,
        "armed in OFFBOARD",
        lambda h: h.armed and h.mode[0] == PX4_MAIN_OFFBOARD,
        90.0,
        before="the vehicle was flying",
    )


def _until_route(gcs: GroundStation, proc: subprocess.Popen[bytes], t_arm: float) -> None:
    """Let the flight reach the route (PILOT_AT_S of PX4's time after arming); fly must still
    be flying then (its exit before the pilot acts is the flight's failure, not the test's)."""
    t_end = t_arm + PILOT_AT_S
    gcs.wait_flying(
        proc,
        "the route",
        lambda h: h.time_boot_ms / 1000 >= t_end,
        4 * PILOT_AT_S / SPEED + 10.0,
        before="the pilot acted",
    )


def _land_and_disarm(gcs: GroundStation) -> None:
    """The pilot lands it (NAV_LAND) and waits for PX4 to disarm (60 s of wall time at most)."""
    if not gcs.heard.armed:
        return
    assert gcs.land() == mavlink.MAV_RESULT_ACCEPTED, "PX4 refused the ground station's LAND"
    gcs.wait("disarmed after the ground station's LAND", lambda h: not h.armed, 60.0)


def _first_cmd_from(
    flight: Flight, system: int, command: int, after_s: float = 0.0
) -> float | None:
    for c in px4_commands(flight.ulog):
        if c.source_system == system and c.command == command and c.t_s >= after_s:
            return c.t_s
    return None


def _states_between(tl: list[StatusChange], t0: float, t1: float) -> list[StatusChange]:
    """The state in force at ``t0`` and every state entered in (t0, t1)."""
    before = [s for s in tl if s.t_s <= t0]
    return ([before[-1]] if before else []) + [s for s in tl if t0 < s.t_s < t1]


def _sent_after(flight: Flight, wall_s: float, what: str) -> list[TlogFrame]:
    """What we sent (anything but our HEARTBEAT) more than one loop period (PX4 time) after
    ``wall_s``; the limit is converted to wall time by PX4's measured speed there."""
    clock = BootClock(flight.tlog, flight.px4_system)
    period_wall_s = 1.0 / (RATE_HZ * clock.rate_at(clock.boot_at(wall_s)))
    late = [
        f
        for f in sent_by(flight.tlog, OURS)
        if f.type != HEARTBEAT and f.wall_s > wall_s + period_wall_s
    ]
    if late:
        kinds = sorted({f.type for f in late})
        print(
            f"sent after {what}: {len(late)} frames ({', '.join(kinds)}), the first "
            f"{(late[0].wall_s - wall_s) * 1e3:.1f} ms and the last "
            f"{(late[-1].wall_s - wall_s) * 1e3:.1f} ms after it (wall)"
        )
    return late


def _describe(flight: Flight, t0: float) -> str:
    tl = [s for s in px4_timeline(flight.ulog) if s.t_s >= t0 - 2.0]
    cmds = [c for c in px4_commands(flight.ulog) if c.t_s >= t0 - 2.0]
    return (
        f"fly exit {flight.returncode}; PX4's states from {t0 - 2.0:.2f} s: "
        + ", ".join(
            f"{s.t_s:.2f}:{s.nav_state}/{s.arming_state}{'F' if s.failsafe else ''}" for s in tl
        )
        + "; commands PX4 received: "
        + ", ".join(f"{c.t_s:.2f}:{c.command} from {c.source_system}" for c in cmds)
        + f"\nfly said: {flight.stderr[-1500:]}"
    )


# -- a. the pilot's mode switch ---------------------------------------------------------------
def test_ground_station_hold_mid_route_is_left_alone(tmp_path: Path) -> None:
    """Mid-route a ground station (system 255) switches PX4 to HOLD (DO_SET_MODE 1, 4, 3), as a
    pilot flipping a switch. PX4's ULog must show, from the pilot's command to the ground
    station's own LAND afterwards, HOLD (nav_state 4) and nothing else, in particular no
    AUTO_LAND (18), and no command from us; fly exits 7; and our tlog holds nothing sent (no
    setpoint, no command) later than one loop period after the first HEARTBEAT showing HOLD.
    The ground station then lands the vehicle (NAV_LAND) and waits for PX4 to disarm."""

    def pilot(gcs: GroundStation, proc: subprocess.Popen[bytes], watch: Watch) -> None:
        t_arm = _wait_armed_offboard(gcs, proc)
        _until_route(gcs, proc, t_arm)
        watch.acks["hold"] = gcs.hold()
        gcs.wait_exit(proc, 30.0)
        gcs.wait_px4_s(2.0, 10.0)  # the vehicle is the pilot's: nothing may move it meanwhile
        _land_and_disarm(gcs)

    flight = _flight(tmp_path, pilot)
    assert flight.watch.acks["hold"] == mavlink.MAV_RESULT_ACCEPTED, "PX4 refused the pilot's HOLD"
    t_hold = _first_cmd_from(flight, GCS_ID, mavlink.MAV_CMD_DO_SET_MODE)
    t_land = _first_cmd_from(flight, GCS_ID, mavlink.MAV_CMD_NAV_LAND)
    assert t_hold is not None and t_land is not None, "PX4's ULog lacks the pilot's commands"
    print(_describe(flight, t_hold))
    states = _states_between(px4_timeline(flight.ulog), t_hold, t_land)
    assert states[0].nav_state == NAV_OFFBOARD, f"not in OFFBOARD when the pilot acted: {states}"
    navs_after = [s.nav_state for s in states[1:]]
    assert navs_after[:1] == [NAV_AUTO_LOITER], f"PX4 did not go to HOLD: {navs_after}"
    assert set(navs_after) == {NAV_AUTO_LOITER}, (
        f"after the pilot's HOLD PX4 went through nav_state {navs_after} before the pilot's "
        f"LAND (18 = AUTO_LAND): someone else commanded it"
    )
    ours = [c for c in px4_commands(flight.ulog) if c.source_system == OURS and c.t_s > t_hold]
    assert not ours, f"PX4 received commands from us after the pilot's HOLD: {ours}"
    assert flight.returncode == EXIT_TAKEN_OVER, _describe(flight, t_hold)
    beats = autopilot_heartbeats(flight.tlog, flight.px4_system)
    # PX4 boots in HOLD: the pilot's HOLD is the first one after we flew in OFFBOARD
    flying = next(
        f.wall_s
        for f in beats
        if f.msg.base_mode & 128 and px4_mode(f.msg.custom_mode)[0] == PX4_MAIN_OFFBOARD
    )
    hb_hold = [
        f
        for f in beats
        if f.wall_s > flying and px4_mode(f.msg.custom_mode) == (PX4_MAIN_AUTO, PX4_SUB_LOITER)
    ]
    assert hb_hold, "our tlog holds no HEARTBEAT from PX4 showing HOLD"
    late = _sent_after(flight, hb_hold[0].wall_s, "PX4's first HOLD HEARTBEAT")
    assert not late, f"we kept sending after the pilot's HOLD: {sorted({f.type for f in late})}"
    assert flight.outcome() == "taken_over"


# -- b. the pilot's kill switch ----------------------------------------------------------------
def test_ground_station_disarm_in_flight_is_not_undone(tmp_path: Path) -> None:
    """Mid-route a ground station disarms the vehicle in flight (ARM_DISARM 0 with 21196 =
    force), as a kill switch. PX4 must stay disarmed (its HEARTBEATs for 3 s of its time after
    fly exits; no second ULog, which PX4 would start at a new arming), and PX4's ULog shows no
    command from us after the pilot's; fly exits 7; our tlog holds nothing sent later than one
    loop period after the first disarmed HEARTBEAT from PX4."""

    def pilot(gcs: GroundStation, proc: subprocess.Popen[bytes], watch: Watch) -> None:
        t_arm = _wait_armed_offboard(gcs, proc)
        _until_route(gcs, proc, t_arm)
        watch.acks["kill"] = gcs.kill()
        gcs.wait("disarmed", lambda h: not h.armed, 10.0)
        gcs.wait_exit(proc, 30.0)
        gcs.wait_px4_s(3.0, 15.0)

    flight = _flight(tmp_path, pilot)
    assert flight.watch.acks["kill"] == mavlink.MAV_RESULT_ACCEPTED, "PX4 refused the kill switch"
    t_kill = _first_cmd_from(flight, GCS_ID, mavlink.MAV_CMD_COMPONENT_ARM_DISARM)
    assert t_kill is not None, "PX4's ULog lacks the pilot's disarm"
    print(_describe(flight, t_kill))
    tl = px4_timeline(flight.ulog)
    assert [s.arming_state for s in tl if s.t_s < t_kill][-1] == ARMING_ARMED
    after = [s for s in tl if s.t_s >= t_kill]
    assert after and after[0].arming_state != ARMING_ARMED, "PX4 did not disarm at the kill"
    rearmed = [s for s in after if s.arming_state == ARMING_ARMED]
    assert not rearmed, f"PX4 was armed again after the kill: {rearmed}"
    hb_after = [hb for hb in flight.watch.heartbeats if hb[0] > t_kill + 0.5]
    assert len(hb_after) >= 3, "too few PX4 HEARTBEATs heard after the kill"
    assert not any(b & mavlink.MAV_MODE_FLAG_SAFETY_ARMED for _, _, b in hb_after), (
        "a PX4 HEARTBEAT after the kill said armed"
    )
    assert len(flight.ulogs) == 1, f"PX4 started another ULog (a new arming): {flight.ulogs}"
    ours = [c for c in px4_commands(flight.ulog) if c.source_system == OURS and c.t_s > t_kill]
    assert not ours, f"PX4 received commands from us after the kill: {ours}"
    assert flight.returncode == EXIT_TAKEN_OVER, _describe(flight, t_kill)
    hbs = autopilot_heartbeats(flight.tlog, flight.px4_system)
    was_armed = False
    first_disarmed = None
    for f in hbs:
        armed = bool(f.msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        if was_armed and not armed:
            first_disarmed = f
            break
        was_armed = was_armed or armed
    assert first_disarmed is not None, "our tlog holds no disarmed HEARTBEAT after an armed one"
    late = _sent_after(flight, first_disarmed.wall_s, "PX4's first disarmed HEARTBEAT")
    assert not late, f"we kept sending after the kill: {sorted({f.type for f in late})}"
    assert flight.outcome() == "taken_over"


# -- c. our own hand-over over a lossy link ---------------------------------------------------
LOSS = 0.35


def test_hand_over_over_a_lossy_link_leaves_no_gap(tmp_path: Path) -> None:
    """Through a seeded relay dropping 35 % of the datagrams each way, fly flies the paper route
    to its end and hands over (exit 0). While PX4's ULog has it armed in OFFBOARD, our tlog's
    SET_ATTITUDE_TARGETs are never more than 3 loop periods (PX4 time) apart, including the
    hand-over up to PX4's change of mode; and that change is to AUTO_LAND (18) by our command,
    with no offboard-loss failsafe (nav_state 4, vehicle_status.failsafe, failsafe_flags)
    first. The ground station only watches, until PX4 disarms.

    PX4 sends HEARTBEAT at 1 Hz (it refuses SET_MESSAGE_INTERVAL for it), each dropped with
    probability 0.35: 3 in a row are lost with probability 0.35³ ≈ 4 % at each one, so a
    bridge that calls the link lost after 3 s without a HEARTBEAT fails this ~25 s flight
    about half the time (today's did once, exit 4); it must judge the link by everything PX4
    sends."""

    def pilot(gcs: GroundStation, proc: subprocess.Popen[bytes], watch: Watch) -> None:
        _wait_armed_offboard(gcs, proc)
        gcs.wait_exit(proc, 4 * (TAKEOFF_S + DURATION_S) / SPEED + 60.0)
        gcs.wait("disarmed after the hand-over", lambda h: not h.armed, 60.0)

    flight = _flight(tmp_path, pilot, relay_loss=LOSS)
    tl = px4_timeline(flight.ulog)
    flying = [
        i
        for i, s in enumerate(tl)
        if s.nav_state == NAV_OFFBOARD and s.arming_state == ARMING_ARMED
    ]
    assert flying, f"PX4 never flew OFFBOARD armed: {tl}"
    i0 = flying[0]
    i1 = next((i for i in range(i0, len(tl)) if i not in flying), None)
    assert i1 is not None, "PX4's ULog ends in OFFBOARD"
    t_in, t_out, nxt = tl[i0].t_s, tl[i1].t_s, tl[i1]
    print(_describe(flight, t_out))
    assert flight.returncode == 0, _describe(flight, t_out)
    assert nxt.nav_state == NAV_AUTO_LAND and not nxt.failsafe, (
        f"PX4 left OFFBOARD into nav_state {nxt.nav_state} (failsafe {nxt.failsafe}), not our LAND"
    )
    assert not any(s.failsafe for s in tl[i0:i1]), "a failsafe while flying OFFBOARD"
    ff = topic(flight.ulog, "failsafe_flags")
    sel = (ff["timestamp"] * 1e-6 >= t_in) & (ff["timestamp"] * 1e-6 <= t_out)
    assert not ff["offboard_control_signal_lost"][sel].any(), "PX4 saw the offboard signal lost"
    ours = [
        c
        for c in px4_commands(flight.ulog)
        if c.source_system == OURS
        and c.command in (mavlink.MAV_CMD_NAV_LAND, mavlink.MAV_CMD_DO_SET_MODE)
        and t_out - 5.0 <= c.t_s <= t_out + 0.05
    ]
    assert ours, "no LAND (or mode command) from us just before PX4 left OFFBOARD"
    # the gap: from PX4's time to our tlog's, by PX4's stamped messages there
    clock = BootClock(flight.tlog, flight.px4_system)
    w_in, w_out = clock.wall_at(t_in), clock.wall_at(t_out)
    hbs = autopilot_heartbeats(flight.tlog, flight.px4_system)
    first_off = next(
        (
            f
            for f in hbs
            if px4_mode(f.msg.custom_mode)[0] == PX4_MAIN_OFFBOARD
            and f.msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        ),
        None,
    )
    assert first_off is not None, "our tlog holds no HEARTBEAT from PX4 armed in OFFBOARD"
    assert first_off.wall_s >= w_in - 0.005, "the clock map puts OFFBOARD after its HEARTBEAT"
    left = [
        f
        for f in hbs
        if f.wall_s > first_off.wall_s and px4_mode(f.msg.custom_mode)[0] != PX4_MAIN_OFFBOARD
    ]
    assert not left or left[0].wall_s >= w_out - 0.005, "the clock map is late on the hand-over"
    sp = [f.wall_s for f in sent_by(flight.tlog, OURS, ("SET_ATTITUDE_TARGET",))]
    inside = [w for w in sp if w_in <= w <= w_out]
    assert len(inside) > 100, f"only {len(inside)} setpoints while PX4 flew OFFBOARD"
    edges = [w_in, *inside, w_out]
    gaps = [(b - a, a) for a, b in itertools.pairwise(edges)]
    worst, at = max(gaps)
    worst_px4_s = worst * clock.rate_at(clock.boot_at(at))
    print(
        f"{len(inside)} setpoints in OFFBOARD; longest gap {worst_px4_s * 1e3:.1f} ms of PX4 time, "
        f"{w_out - at:.3f} s before PX4 left OFFBOARD"
    )
    assert worst_px4_s <= 3.0 / RATE_HZ, (
        f"a {worst_px4_s * 1e3:.1f} ms gap in our setpoints (> 3 loop periods), "
        f"{w_out - at:.3f} s before PX4 left OFFBOARD"
    )
