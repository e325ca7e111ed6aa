"""MAVLink telemetry → one timestamped state estimate, in the autopilot's clock (NED/FRD).

Sources: ATTITUDE_QUATERNION (attitude and body rates), ATTITUDE (rates; attitude when no
quaternion stream), LOCAL_POSITION_NED, ODOMETRY (preferred when present; PX4 sends its velocity
in the body frame FRD, which is rotated to NED here), HIGHRES_IMU (specific force, for the hover
thrust estimator), HEARTBEAT (mode, armed). Times are the autopilot's ``time_boot_ms`` /
``time_usec`` in seconds; :class:`ClockModel` maps the local monotonic clock onto it, so staleness
and the trajectory clock follow a simulator's speed-up.

A sample that is non-finite, has a non-unit quaternion, or is older than the one held is refused
and counted (``rejected``); a jump of the clock backwards by more than a second is a reboot.
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from pymavlink.dialects.v20 import common as mavlink

from vt_offboard.frames import q_wxyz_from_euler_ned, rotate_frd_to_ned_floats


def _finite(*values: float) -> bool:
    """Every value finite (what ``np.all(np.isfinite(...))`` says, on plain floats)."""
    return all(map(math.isfinite, values))


Array = NDArray[np.float64]
Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]
_UNIX_US = 1e15  # time_usec above this is UNIX time, not time since boot


@dataclass
class ClockModel:
    """``t_autopilot ≈ t_last + rate · (wall − wall_last)``; ``rate`` is the simulator speed-up.

    ``lockstep``: the autopilot's (simulated) clock advances only when we answer its attitude
    samples, so its time is the latest sample's, never extrapolated from the wall clock and not
    the stamp of whatever else of the next instant arrived first: what the bridge does then
    depends on the samples alone, not on how busy the machine is or how packets are grouped.
    """

    t_last_s: float | None = None
    wall_last_s: float = 0.0
    rate: float = 1.0
    lockstep: bool = False
    t_sample_s: float | None = None
    wall_sample_s: float = 0.0
    #: lockstep: after this long (wall s) without a sample the clock extrapolates again, so that
    #: an autopilot that stopped sending still shows as stale
    lockstep_guard_s: float = 1.0
    _anchor: tuple[float, float] | None = None

    def observe(self, t_ap_s: float, wall_s: float) -> None:
        """A fresh autopilot timestamp received at the local time ``wall_s``."""
        if self._anchor is None:
            self._anchor = (t_ap_s, wall_s)
        else:
            dt_ap, dt_wall = t_ap_s - self._anchor[0], wall_s - self._anchor[1]
            if dt_wall >= 0.25:
                r = dt_ap / dt_wall
                if 0.05 < r < 1000:
                    self.rate = 0.7 * self.rate + 0.3 * r if self.t_last_s is not None else r
                self._anchor = (t_ap_s, wall_s)
        if self.t_last_s is None or t_ap_s >= self.t_last_s:
            self.t_last_s, self.wall_last_s = t_ap_s, wall_s

    def now(self, wall_s: float) -> float:
        """The autopilot's time now (s since its boot); −inf before any timestamp."""
        if self.t_last_s is None:
            return -math.inf
        if self.lockstep and self.t_sample_s is not None:
            silent = wall_s - self.wall_sample_s
            if silent < self.lockstep_guard_s:
                return self.t_sample_s
            return self.t_sample_s + self.rate * silent
        return self.t_last_s + self.rate * (wall_s - self.wall_last_s)

    def sample(self, t_ap_s: float, wall_s: float) -> None:
        """A new attitude sample (the instant a lockstep autopilot waits at)."""
        self.t_sample_s, self.wall_sample_s = t_ap_s, wall_s

    def reset(self) -> None:
        """Forget everything (after an autopilot reboot)."""
        self.t_last_s, self._anchor, self.rate, self.t_sample_s = None, None, 1.0, None


@dataclass(slots=True)
class Estimate:
    """The latest accepted samples, NED/FRD, each with its autopilot time (s). Vectors are
    tuples of Python floats: the control cycle reads them as floats, and a small numpy array
    costs more to make and to index than the arithmetic done with it."""

    t_att_s: float = -math.inf
    q_wxyz: Quat = (1.0, 0.0, 0.0, 0.0)
    t_rates_s: float = -math.inf
    rates_frd: Vec3 = (0.0, 0.0, 0.0)
    t_pos_s: float = -math.inf
    position_ned: Vec3 = (0.0, 0.0, 0.0)
    velocity_ned: Vec3 = (0.0, 0.0, 0.0)
    position_source: str = ""
    t_imu_s: float = -math.inf
    accel_frd: Vec3 = (0.0, 0.0, 0.0)

    @property
    def has_attitude(self) -> bool:
        """At least one attitude sample."""
        return self.t_att_s > -math.inf

    @property
    def has_position(self) -> bool:
        """At least one position sample."""
        return self.t_pos_s > -math.inf


@dataclass
class Heartbeat:
    """The autopilot's last HEARTBEAT."""

    wall_s: float
    autopilot: int
    vehicle_type: int
    base_mode: int
    custom_mode: int
    system_status: int
    #: the autopilot's time when it arrived (its latest timestamp then; s)
    t_ap_s: float = -math.inf

    @property
    def armed(self) -> bool:
        """MAV_MODE_FLAG_SAFETY_ARMED."""
        return bool(self.base_mode & 128)


#: MAVLink message ids of :meth:`Telemetry.redundant_streams`
MSG_ATTITUDE = mavlink.MAVLINK_MSG_ID_ATTITUDE
MSG_LOCAL_POSITION_NED = mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED
#: the rate (Hz) the bridge asks for a redundant stream: kept for the logs and ground tools
REDUNDANT_STREAM_HZ = 10.0

#: ODOMETRY is the position source while its last sample is at most this old (s, autopilot time)
#: when a LOCAL_POSITION_NED arrives; older, LOCAL_POSITION_NED takes over
ODOMETRY_PREFERRED_S = 0.5

#: local time (s) a clock that went back must stay back before it is taken for a reboot
REBOOT_CONFIRM_S = 0.05


class Telemetry:
    """Feeds on messages from one autopilot (system/component) and keeps the estimate."""

    def __init__(
        self, target_system: int, target_component: int = 1, lockstep: bool = False
    ) -> None:
        self.target_system = target_system
        self.target_component = target_component
        self.est = Estimate()
        self.clock = ClockModel(lockstep=lockstep)
        self.heartbeat: Heartbeat | None = None
        self.rejected: collections.Counter[str] = collections.Counter()
        self.foreign = 0
        self.reboots = 0
        self.last_reject_reason = ""
        self._seen_quaternion_t = -math.inf  # autopilot time of the last quaternion sample
        self.last_wall_s = -math.inf  # local time of the last message from the autopilot
        #: messages of the autopilot that arrived, and that never did (sequence-number gaps)
        self.rx_seen = 0
        self.rx_lost = 0
        self._last_seq = -1
        self._max_t = -math.inf
        #: local time a clock that went back was first seen, until it is believed (:meth:`_time`)
        self._went_back: float | None = None

    def redundant_streams(self) -> list[int]:
        """Streams that only repeat what a preferred one brings, now (MAVLink message ids):
        ATTITUDE while ATTITUDE_QUATERNION flows (its rates are the same samples' and its angles
        are not used), LOCAL_POSITION_NED while ODOMETRY is the position source (it is then
        decoded and dropped). Both flowing: a sample within the last 0.5 s of the autopilot's
        time. The bridge slows these (:data:`REDUNDANT_STREAM_HZ`): less to send, receive and
        decode every cycle on both ends of the link."""
        t = self._max_t
        out = []
        if t - self._seen_quaternion_t <= 0.5:
            out.append(MSG_ATTITUDE)
        e = self.est
        if e.position_source == "ODOMETRY" and t - e.t_pos_s <= 0.5:
            out.append(MSG_LOCAL_POSITION_NED)
        return out

    def heartbeat_age_s(self, wall_s: float) -> float:
        """Age of the last HEARTBEAT in the autopilot's time (s; inf before the first).

        The autopilot's time now minus its time when the HEARTBEAT came: its own timestamps
        carry it, and the clock model's speed estimate only scales the time since its last
        message (a burst of late packets that inflates the estimate cannot fake a lost link).
        Without a timestamp yet, the wall-clock age scaled by that speed; a lockstep autopilot
        that stops talking also stops its clock, so there the wall-clock age counts too."""
        hb = self.heartbeat
        if hb is None:
            return math.inf
        if not math.isfinite(hb.t_ap_s):
            return (wall_s - hb.wall_s) * self.clock.rate
        ap_age = self.clock.now(wall_s) - hb.t_ap_s
        if self.clock.lockstep and wall_s - self.last_wall_s >= 1.0:
            return max(ap_age, wall_s - hb.wall_s)
        return ap_age

    def link_age_s(self, wall_s: float) -> float:
        """Time since the autopilot's last message of any kind (s; inf before the first): the
        link is alive while the autopilot talks, whichever of its messages get through (at 1 Hz
        alone, a link losing 35 % of its datagrams misses three HEARTBEATs in a row every
        minute or so). In the autopilot's time as far as the clock model knows its speed; a
        lockstep autopilot that stops talking also stops its clock, so there wall time counts."""
        if not math.isfinite(self.last_wall_s):
            return math.inf
        silent = max(wall_s - self.last_wall_s, 0.0)
        return silent if self.clock.lockstep else silent * max(self.clock.rate, 1.0)

    def _reject(self, kind: str, why: str) -> bool:
        self.rejected[kind] += 1
        self.last_reject_reason = f"{kind}: {why}"
        return False

    def _time(self, kind: str, t_s: float, wall_s: float, held_s: float) -> bool:
        """Accept a sample time: not older than what is held; a jump back is a reboot.

        The clock going back by more than a second is believed only when it stays back: samples
        of the new clock for ``REBOOT_CONFIRM_S`` of local time, with none of the old clock in
        between. One stray or forged sample from the past (a replayed datagram
        from the autopilot's address) is refused and forgets nothing; a rebooted autopilot,
        which sends only its new clock, is believed after that short wait.
        """
        if not math.isfinite(t_s):
            return self._reject(kind, "non-finite time")
        if t_s < self._max_t - 1.0:
            back = self._went_back
            if back is None:
                self._went_back = back = wall_s
            if wall_s - back < REBOOT_CONFIRM_S:
                return self._reject(kind, "from the past (a reboot, or a stray sample)")
            self.reboots += 1
            self.last_reject_reason = (
                f"{kind}: autopilot clock went back {self._max_t - t_s:.1f} s (reboot)"
            )
            self.est = Estimate()
            self.clock.reset()
            self._seen_quaternion_t = -math.inf
            self._max_t = -math.inf
            held_s = -math.inf
        self._went_back = None  # a sample of the clock we follow: what went back was a stray
        if t_s <= held_s:
            return self._reject(kind, "out of order or repeated")
        self._max_t = max(self._max_t, t_s)
        self.clock.observe(t_s, wall_s)
        return True

    def update(self, msg: Any, wall_s: float) -> str | None:
        """Take one message; returns its kind when it brought a new attitude sample."""
        if msg.get_srcSystem() != self.target_system:
            self.foreign += 1
            return None
        # link quality: MAVLink's 8-bit sequence number counts what never arrived; the autopilot
        # numbers every frame it sends on a link, whichever of its components it is from
        seq = msg.get_seq()
        if self._last_seq >= 0:
            self.rx_lost += (seq - self._last_seq - 1) & 0xFF
        self._last_seq = seq
        self.rx_seen += 1
        if msg.get_srcComponent() != self.target_component:
            self.foreign += 1
            return None
        kind = msg.get_type()
        self.last_wall_s = wall_s
        e = self.est
        if kind == "ATTITUDE_QUATERNION":
            # the checks on plain floats (a small numpy array costs microseconds per call)
            q1, q2, q3, q4 = msg.q1, msg.q2, msg.q3, msg.q4
            r1, r2, r3 = msg.rollspeed, msg.pitchspeed, msg.yawspeed
            if not _finite(q1, q2, q3, q4, r1, r2, r3):
                self._reject(kind, "non-finite")
                return None
            norm = math.sqrt(q1 * q1 + q2 * q2 + q3 * q3 + q4 * q4)
            if abs(norm - 1.0) > 1e-2:
                self._reject(kind, f"quaternion norm {norm:.3f}")
                return None
            t = msg.time_boot_ms * 1e-3
            # Seen before the order check: the ATTITUDE of the same instant may have come first
            # and taken the sample; were this not noted, the bridge would keep flying on Euler
            # angles (ATTITUDE) for good, or not, by the order of the first packets.
            self._seen_quaternion_t = max(self._seen_quaternion_t, t)
            if not self._time(kind, t, wall_s, self.est.t_att_s):
                return None
            e = self.est
            e.t_att_s, e.q_wxyz = t, (q1 / norm, q2 / norm, q3 / norm, q4 / norm)
            e.t_rates_s, e.rates_frd = t, (float(r1), float(r2), float(r3))
            self.clock.sample(t, wall_s)
            return "ATTITUDE_QUATERNION"
        if kind == "ATTITUDE":
            fields = (msg.roll, msg.pitch, msg.yaw, msg.rollspeed, msg.pitchspeed, msg.yawspeed)
            if not _finite(*fields):
                self._reject(kind, "non-finite")
                return None
            roll, pitch, yaw, p, q, r = map(float, fields)
            t = msg.time_boot_ms * 1e-3
            # no quaternion stream for 0.5 s of the autopilot's time: attitude from the Euler angles
            use_att = t - self._seen_quaternion_t > 0.5
            if not self._time(kind, t, wall_s, self.est.t_rates_s):
                return None
            e = self.est
            e.t_rates_s, e.rates_frd = t, (p, q, r)
            if use_att:
                qw, qx, qy, qz = q_wxyz_from_euler_ned(roll, pitch, yaw).tolist()
                e.t_att_s, e.q_wxyz = t, (qw, qx, qy, qz)
                self.clock.sample(t, wall_s)
                return "ATTITUDE"
            return None
        if kind == "LOCAL_POSITION_NED":
            # ODOMETRY is preferred while it flows; once it stops (a link budget that turned it
            # off, an autopilot that dropped it) LOCAL_POSITION_NED takes over again
            if (
                e.position_source == "ODOMETRY"
                and msg.time_boot_ms * 1e-3 - e.t_pos_s <= ODOMETRY_PREFERRED_S
            ):
                return None
            fields = (msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz)
            if not _finite(*fields):
                self._reject(kind, "non-finite")
                return None
            x, y, z, vx, vy, vz = map(float, fields)
            t = msg.time_boot_ms * 1e-3
            if not self._time(kind, t, wall_s, e.t_pos_s):
                return None
            e = self.est
            e.t_pos_s, e.position_ned, e.velocity_ned = t, (x, y, z), (vx, vy, vz)
            e.position_source = kind
            return None
        if kind == "ODOMETRY":
            self._odometry(msg, wall_s)
            return None
        if kind == "HIGHRES_IMU":
            ax, ay, az = msg.xacc, msg.yacc, msg.zacc
            if _finite(ax, ay, az) and msg.time_usec < _UNIX_US:
                e.t_imu_s, e.accel_frd = msg.time_usec * 1e-6, (float(ax), float(ay), float(az))
            return None
        if kind == "HEARTBEAT":
            t_ap = self.clock.t_last_s
            self.heartbeat = Heartbeat(
                wall_s,
                msg.autopilot,
                msg.type,
                msg.base_mode,
                msg.custom_mode,
                msg.system_status,
                -math.inf if t_ap is None else t_ap,
            )
        return None

    def _odometry(self, msg: Any, wall_s: float) -> None:
        """ODOMETRY: the pose in MAV_FRAME_LOCAL_NED only; the velocity in LOCAL_NED or the body.

        MAV_FRAME_LOCAL_FRD (20) is earth-fixed with its forward axis at an arbitrary heading
        (PX4's POSE_FRAME_FRD, e.g. a vision system's frame): nothing in the message gives that
        heading, so it can be neither read as north/east nor converted; it is refused.
        """
        kind = "ODOMETRY"
        local_ned, body = 1, (8, 12)  # MAV_FRAME_LOCAL_NED; MAV_FRAME_BODY_NED, _BODY_FRD
        if msg.frame_id != local_ned or msg.child_frame_id not in (local_ned, *body):
            names = {0: "GLOBAL", 1: "LOCAL_NED", 4: "LOCAL_ENU", 8: "BODY_NED", 12: "BODY_FRD"}
            names.update({20: "LOCAL_FRD", 21: "LOCAL_FLU"})
            if msg.frame_id != local_ned:
                name = names.get(msg.frame_id, "?")
                why = f"frame_id {msg.frame_id} (MAV_FRAME_{name}): the pose must be LOCAL_NED"
            else:
                name = names.get(msg.child_frame_id, "?")
                why = (
                    f"child_frame_id {msg.child_frame_id} (MAV_FRAME_{name}): the velocity must be"
                    " LOCAL_NED or in the body (BODY_FRD, BODY_NED)"
                )
            self._reject(kind, why)
            return
        if msg.time_usec >= _UNIX_US:
            self._reject(kind, "UNIX time stamps: using LOCAL_POSITION_NED")
            return
        if not _finite(msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz):
            self._reject(kind, "non-finite")
            return
        pos: Vec3 = (float(msg.x), float(msg.y), float(msg.z))
        vel: Vec3 = (float(msg.vx), float(msg.vy), float(msg.vz))
        if msg.child_frame_id in body:  # velocity in the body: rotate it to NED
            qw, qx, qy, qz = map(float, msg.q)
            norm = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)  # NaN if any is
            if not abs(norm - 1) < 1e-2:  # (NaN: not finite)
                self._reject(kind, "body velocity without a valid quaternion")
                return
            vel = rotate_frd_to_ned_floats((qw / norm, qx / norm, qy / norm, qz / norm), vel)
        t = msg.time_usec * 1e-6
        if not self._time(
            kind, t, wall_s, self.est.t_pos_s if self.est.position_source == kind else -math.inf
        ):
            return
        e = self.est
        e.t_pos_s, e.position_ned, e.velocity_ned, e.position_source = t, pos, vel, kind
        return
