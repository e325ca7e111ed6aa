"""The link budget (issue 20): which rates a link of a given capacity can carry, both ways.

Pure: no socket, no clock. From a capacity in bytes/s (a UART's ``baud / 10``, 8N1; a
``--link-bytes-per-s`` for UDP through a radio bridge; None or ∞ for plain UDP) and each
message's MAVLink 2 wire size, :func:`plan_link` picks

* the setpoint rate (SET_ATTITUDE_TARGET) and our HEARTBEAT, for the uplink;
* the rate to request for each stream, for the downlink: the ones the law flies on (the
  attitude quaternion and a position stream) at the setpoint rate, the others between a floor
  and what the bridge would like,

so that each direction uses at most ``share`` of the capacity (60 % by default: the rest is for
command acknowledgements, parameters, STATUSTEXT and a radio's own overhead). Order of claims:
the floors first, then the setpoint rate (up to the asked one), then the other streams, in their
listed order, toward their wishes. When even the law at ``min_rate_hz`` with the floors does not
fit, :func:`plan_link` refuses (ConfigError) with the smallest baud that would carry it.

Wire size (:func:`frame_bytes`): header 10 + the full payload of pymavlink's message class
(extensions included; MAVLink 2 drops trailing zero bytes, so a real frame is often shorter and
this is the conservative figure) + CRC 2 (+ 13 when signed). A SiK radio's air link is
time-shared between the directions; what is budgeted here is each direction's serial side.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink

from vt_offboard.errors import ConfigError

HEADER_BYTES = 10
CRC_BYTES = 2
SIGNATURE_BYTES = 13
#: UART rates a radio or a flight controller's port is commonly set to, for the refusal's advice
STANDARD_BAUDS = (9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 921600, 1500000)
DEFAULT_SHARE = 0.6
DEFAULT_MIN_RATE_HZ = 20.0

M = mavlink


def frame_bytes(msg_id: int, signed: bool = False) -> int:
    """MAVLink 2 wire size of message ``msg_id`` with its full payload (see the module
    docstring): ``10 + payload + 2`` (``+ 13`` signed). HEARTBEAT: 10 + 9 + 2 = 21."""
    cls = mavlink.mavlink_map.get(msg_id)
    if cls is None:
        raise ConfigError(f"message id {msg_id} is not in pymavlink's common dialect")
    size: int = cls.unpacker.size
    return HEADER_BYTES + size + CRC_BYTES + (SIGNATURE_BYTES if signed else 0)


def capacity_bytes_s(baud: int | None = None, link_bytes_per_s: float | None = None) -> float:
    """A link's capacity: ``link_bytes_per_s`` if given (UDP through a radio bridge), else a
    UART's ``baud / 10`` (8N1: a start bit, 8 data bits, a stop bit), else ∞ (plain UDP)."""
    if link_bytes_per_s is not None:
        if not link_bytes_per_s > 0:
            raise ConfigError(f"--link-bytes-per-s must be > 0, got {link_bytes_per_s}")
        return float(link_bytes_per_s)
    if baud is not None:
        if baud <= 0:
            raise ConfigError(f"baud must be > 0, got {baud}")
        return baud / 10
    return math.inf


@dataclass(frozen=True, slots=True)
class StreamWish:
    """A stream the bridge asks for that the law does not fly on: the rate it would like and
    the least it accepts (0: may be turned off, the bridge then asks the autopilot to stop it)."""

    msg_id: int
    wish_hz: float
    floor_hz: float = 0.0

    def __post_init__(self) -> None:
        if not 0 <= self.floor_hz <= self.wish_hz:
            raise ConfigError(
                f"stream {self.msg_id}: need 0 <= floor_hz <= wish_hz, got "
                f"{self.floor_hz} and {self.wish_hz}"
            )


#: The streams beside the law's, in the order they share what the law leaves. The autopilot's
#: HEARTBEAT cannot be turned off (the link-loss check needs it); the landed state
#: (EXTENDED_SYS_STATE) and health (SYS_STATUS, BATTERY_STATUS) have floors; the IMU (the hover
#: thrust filter) and ATTITUDE (redundant with ATTITUDE_QUATERNION) go when there is no room.
DEFAULT_STREAMS: tuple[StreamWish, ...] = (
    StreamWish(M.MAVLINK_MSG_ID_HEARTBEAT, 1.0, 1.0),
    StreamWish(M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 5.0, 2.0),
    StreamWish(M.MAVLINK_MSG_ID_SYS_STATUS, 2.0, 1.0),
    StreamWish(M.MAVLINK_MSG_ID_BATTERY_STATUS, 1.0, 0.5),
    StreamWish(M.MAVLINK_MSG_ID_HIGHRES_IMU, 50.0, 0.0),
    StreamWish(M.MAVLINK_MSG_ID_ATTITUDE, 10.0, 0.0),
)
#: Where the law's position may come from, preferred first (ODOMETRY carries the velocity in
#: the same sample; LOCAL_POSITION_NED is a sixth of its size).
POSITION_STREAMS = (M.MAVLINK_MSG_ID_ODOMETRY, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED)
#: The rate of a position stream the law does not fly on (the bridge's REDUNDANT_STREAM_HZ).
SPARE_POSITION_HZ = 10.0


def _name(msg_id: int) -> str:
    return str(mavlink.mavlink_map[msg_id].msgname)


@dataclass(frozen=True, slots=True)
class LinkPlan:
    """What :func:`plan_link` decided. ``stream_rates_hz``: msg id → the rate to request with
    SET_MESSAGE_INTERVAL (0: ask the autopilot to stop it, interval −1), in request order."""

    capacity_bytes_s: float
    share: float
    setpoint_rate_hz: float
    heartbeat_rate_hz: float
    attitude_msg_id: int
    position_msg_id: int
    stream_rates_hz: dict[int, float]
    uplink_bytes_s: float
    downlink_bytes_s: float
    signed: bool = False
    frame_sizes: dict[int, int] = field(default_factory=dict)

    @property
    def budget_bytes_s(self) -> float:
        """What each direction may use: ``share`` of the capacity."""
        return self.share * self.capacity_bytes_s

    def __str__(self) -> str:
        cap = self.capacity_bytes_s
        limited = not math.isinf(cap)
        head = (
            f"link: {cap:.0f} B/s (= {cap * 10:.0f} baud), {self.share:.0%} share = "
            f"{self.budget_bytes_s:.0f} B/s each way"
            if limited
            else "link: unlimited (UDP)"
        )

        def used(b: float) -> str:
            return f"{b:.0f} of {self.budget_bytes_s:.0f} B/s" if limited else f"{b:.0f} B/s"

        sp, hb = M.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET, M.MAVLINK_MSG_ID_HEARTBEAT
        up = ", ".join(
            f"{_name(i)} {hz:g} Hz x {self.frame_sizes[i]} B"
            for i, hz in ((sp, self.setpoint_rate_hz), (hb, self.heartbeat_rate_hz))
        )
        down = ", ".join(
            f"{_name(i)} {hz:g} Hz" + (f" x {self.frame_sizes[i]} B" if hz else " (off)")
            for i, hz in self.stream_rates_hz.items()
        )
        return (
            f"{head}\nuplink   {used(self.uplink_bytes_s)}: {up}\n"
            f"downlink {used(self.downlink_bytes_s)}: {down}"
        )


def _floor_hz(x: float) -> float:
    """Rates are planned in whole hertz below the asked one (a clean SET_MESSAGE_INTERVAL)."""
    return float(math.floor(x + 1e-9))


def plan_link(
    capacity: float | None,
    rate_hz: float,
    *,
    min_rate_hz: float = DEFAULT_MIN_RATE_HZ,
    share: float = DEFAULT_SHARE,
    signed: bool = False,
    heartbeat_hz: float = 1.0,
    streams: Sequence[StreamWish] = DEFAULT_STREAMS,
    position_msg_ids: Sequence[int] = POSITION_STREAMS,
) -> LinkPlan:
    """The rates a link of ``capacity`` bytes/s (None or ∞: unlimited) carries within ``share``
    each way, the law flown at ``rate_hz`` or as near as fits, never below ``min_rate_hz``
    (ConfigError naming the smallest baud that would do). See the module docstring."""
    cap = math.inf if capacity is None else float(capacity)
    if not cap > 0:
        raise ConfigError(f"link capacity must be > 0 B/s, got {capacity}")
    if not 0 < share <= 1:
        raise ConfigError(f"link share must be in (0, 1], got {share}")
    if not 0 < min_rate_hz <= rate_hz:
        raise ConfigError(f"need 0 < min_rate_hz <= rate_hz, got {min_rate_hz} and {rate_hz}")
    if not position_msg_ids:
        raise ConfigError("no position stream to fly on")
    size = {
        i: frame_bytes(i, signed)
        for i in (
            M.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET,
            M.MAVLINK_MSG_ID_HEARTBEAT,
            M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
            *position_msg_ids,
            *(s.msg_id for s in streams),
        )
    }
    budget = share * cap
    sp_b, hb_b, att_b = (
        size[M.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET],
        size[M.MAVLINK_MSG_ID_HEARTBEAT],
        size[M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION],
    )
    up_fixed = heartbeat_hz * hb_b
    down_fixed = sum(s.floor_hz * size[s.msg_id] for s in streams)

    def best_rate(pos: int) -> float:
        """The highest setpoint rate (≤ rate_hz) the floors leave room for, flying on ``pos``."""
        per_sample_down = att_b + size[pos]
        r = min((budget - down_fixed) / per_sample_down, (budget - up_fixed) / sp_b)
        return rate_hz if r >= rate_hz else _floor_hz(r)

    rates = {pos: best_rate(pos) for pos in position_msg_ids}
    first = position_msg_ids[0]
    position = first if rates[first] >= rate_hz else max(position_msg_ids, key=rates.__getitem__)
    r = rates[position]
    if r < min_rate_hz:
        cheapest = min(position_msg_ids, key=lambda i: size[i])
        down_need = down_fixed + min_rate_hz * (att_b + size[cheapest])
        up_need = up_fixed + min_rate_hz * sp_b
        need = max(down_need, up_need)
        min_baud = math.ceil(10 * need / share)
        standard = next((b for b in STANDARD_BAUDS if b >= min_baud), None)
        raise ConfigError(
            f"link of {cap:.0f} B/s ({cap * 10:.0f} baud) cannot carry the law at its minimum "
            f"stable {min_rate_hz:g} Hz: the {'downlink' if down_need >= up_need else 'uplink'} "
            f"needs {need:.0f} B/s (attitude and {_name(cheapest)} at {min_rate_hz:g} Hz, the "
            f"streams' floors, the heartbeats), which is {share:.0%} of {need / share:.0f} B/s: "
            f"at least {min_baud} baud"
            + (f" (the next standard rate: {standard})" if standard is not None else "")
        )
    plan_rates: dict[int, float] = {M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: r, position: r}
    down = down_fixed + r * (att_b + size[position])
    spares = [s for s in streams if s.msg_id not in plan_rates]
    spares += [StreamWish(i, SPARE_POSITION_HZ) for i in position_msg_ids if i != position]
    for s in spares:  # in order: each takes what fits of its wish, beyond its floor
        b = size[s.msg_id]
        room = budget - down + s.floor_hz * b
        if s.wish_hz * b <= room:
            hz = s.wish_hz
        else:
            whole = _floor_hz(room / b)
            hz = whole if whole >= max(s.floor_hz, 1.0) else s.floor_hz
        down += (hz - s.floor_hz) * b
        plan_rates[s.msg_id] = hz
    return LinkPlan(
        capacity_bytes_s=cap,
        share=share,
        setpoint_rate_hz=r,
        heartbeat_rate_hz=heartbeat_hz,
        attitude_msg_id=M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
        position_msg_id=position,
        stream_rates_hz=plan_rates,
        uplink_bytes_s=up_fixed + r * sp_b,
        downlink_bytes_s=down,
        signed=signed,
        frame_sizes=size,
    )
