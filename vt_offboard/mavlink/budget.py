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
listed order, toward their wishes. When even the law at its minimum rate with the floors does
not fit, :func:`plan_link` refuses (ConfigError) with the smallest baud that would carry it.

The minimum rate comes from the flight preset's delay margin (:mod:`vt_offboard.mavlink.delay`):
a slow link needs a higher rate than a fast one, and a link whose frames alone eat the margin is
refused.

The streams depend on the autopilot (:func:`streams_for`): the estimator's status is PX4's
ESTIMATOR_STATUS or ArduPilot's EKF_STATUS_REPORT (msg 193, ardupilotmega only), with a floor of
1 Hz so that the estimator gate (:mod:`vt_offboard.mavlink.health`, an estimate invalid for
1 s) works over a slow link too. Before the link opens the autopilot may be unknown
(``--autopilot auto``): the plan is then made for the autopilot whose streams cost more, and
made again for the one the HEARTBEAT names (:func:`worst_case_autopilot`).

Wire size (:func:`frame_bytes`): header 10 + the full payload of pymavlink's message class
(extensions included; MAVLink 2 drops trailing zero bytes, so a real frame is often shorter and
this is the conservative figure) + CRC 2 (+ 13 when signed), from pymavlink's ardupilotmega
dialect (common and ArduPilot's own messages; the sizes of common's are the same in both). A
SiK radio's air link is time-shared between the directions; what is budgeted here is each
direction's serial side.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega
from pymavlink.dialects.v20 import common as mavlink

from vt_offboard.errors import ConfigError
from vt_offboard.mavlink.delay import (
    AUTOPILOT_EXTRA_DELAY_S,
    DELAY_MARGIN_S,
    RATE_FLOOR_HZ,
    link_delay_s,
    min_rate_for_delay,
)

HEADER_BYTES = 10
CRC_BYTES = 2
SIGNATURE_BYTES = 13
#: UART rates a radio or a flight controller's port is commonly set to, for the refusal's advice
STANDARD_BAUDS = (9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 921600, 1500000)
DEFAULT_SHARE = 0.6
M = mavlink


def frame_bytes(msg_id: int, signed: bool = False) -> int:
    """MAVLink 2 wire size of message ``msg_id`` with its full payload (see the module
    docstring): ``10 + payload + 2`` (``+ 13`` signed). HEARTBEAT: 10 + 9 + 2 = 21."""
    cls = ardupilotmega.mavlink_map.get(msg_id)  # common's messages and ArduPilot's
    if cls is None:
        raise ConfigError(
            f"message id {msg_id} is in neither pymavlink's common nor its ardupilotmega dialect"
        )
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


#: The streams beside the law's that every autopilot is asked for, in the order they share what
#: the law leaves. The autopilot's HEARTBEAT cannot be turned off (the link-loss check needs
#: it); the landed state (EXTENDED_SYS_STATE) and health (SYS_STATUS, BATTERY_STATUS) have
#: floors; the GPS fix (GPS_RAW_INT: the GPS gate passes on the estimator's absolute position
#: without it), the setpoint echo (ATTITUDE_TARGET: another controller's setpoints show there),
#: the IMU (the hover thrust filter) and ATTITUDE (redundant with ATTITUDE_QUATERNION) go when
#: there is no room. The estimator's status is the autopilot's own (:data:`ESTIMATOR_STREAMS`).
DEFAULT_STREAMS: tuple[StreamWish, ...] = (
    StreamWish(M.MAVLINK_MSG_ID_HEARTBEAT, 1.0, 1.0),
    StreamWish(M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 5.0, 2.0),
    StreamWish(M.MAVLINK_MSG_ID_SYS_STATUS, 2.0, 1.0),
    StreamWish(M.MAVLINK_MSG_ID_BATTERY_STATUS, 1.0, 0.5),
    StreamWish(M.MAVLINK_MSG_ID_GPS_RAW_INT, 2.0, 0.0),
    StreamWish(M.MAVLINK_MSG_ID_ATTITUDE_TARGET, 10.0, 0.0),
    StreamWish(M.MAVLINK_MSG_ID_HIGHRES_IMU, 50.0, 0.0),
    StreamWish(M.MAVLINK_MSG_ID_ATTITUDE, 10.0, 0.0),
)
#: The estimator's status, each autopilot its own (the bridge's ``ESTIMATOR_STATUS_ID``): PX4's
#: ESTIMATOR_STATUS (54 B), ArduPilot's EKF_STATUS_REPORT (38 B). Asked for at 5 Hz as over UDP,
#: never below 1 Hz: the in-flight gate lands on an estimate invalid for 1 s.
ESTIMATOR_STREAMS: dict[str, StreamWish] = {
    "px4": StreamWish(M.MAVLINK_MSG_ID_ESTIMATOR_STATUS, 5.0, 1.0),
    "ardupilot": StreamWish(ardupilotmega.MAVLINK_MSG_ID_EKF_STATUS_REPORT, 5.0, 1.0),
}
AUTOPILOTS = tuple(ESTIMATOR_STREAMS)
#: PX4 v1.16 streams STATUSTEXT on every link at 20 Hz and counts it (66 B) against a serial
#: link's data rate whenever its topic exists, texts or none (``mavlink status streams`` on a
#: 57600 pty: STATUSTEXT 20 Hz x 66 B budgeted, none sent): asked for at 1 Hz, what a text needs.
PX4_STATUSTEXT = StreamWish(M.MAVLINK_MSG_ID_STATUSTEXT, 1.0, 1.0)
#: PX4 v1.16's onboard-mode default streams that the bridge does not read (``mavlink_main.cpp``'s
#: ``streams_mode_onboard``, less what the plan asks for). PX4 counts each whose topic exists
#: against a serial link's data rate even when it sends nothing (measured, ``mavlink status
#: streams`` on a 57600 pty while ``fly`` flew: POSITION_TARGET_GLOBAL_INT 10 Hz x 63 B,
#: HOME_POSITION, VIBRATION, TIME_ESTIMATE_TO_TARGET, CURRENT_MODE, LINK_NODE_STATUS, with
#: STATUSTEXT 20 Hz x 66 B, took 2.1 kB/s of its 2880: every stream ran at 0.58 of its rate,
#: the law's 26 Hz at 15). Over a planned link they are stopped (SET_MESSAGE_INTERVAL −1).
#: By id: some are not in pymavlink's dialects (8, 290, 291, 380, 435, 436).
PX4_DEFAULTS_OFF: tuple[int, ...] = (
    2, 4, 8, 25, 29, 33, 36, 49, 62, 65, 74, 85, 87, 106, 111, 124, 132, 141, 225, 231, 241,
    242, 246, 250, 251, 254, 265, 281, 284, 285, 290, 291, 330, 339, 350, 360, 380, 435, 436,
    12901, 12904, 12918, 12920,
)  # fmt: skip
#: The autopilot's own default streams stopped over a planned link.
DEFAULTS_OFF: dict[str, tuple[int, ...]] = {"px4": PX4_DEFAULTS_OFF, "ardupilot": ()}


def streams_for(autopilot: str) -> tuple[StreamWish, ...]:
    """The streams beside the law's that ``autopilot`` (``px4``/``ardupilot``) is asked for:
    :data:`DEFAULT_STREAMS` with its estimator's status after the health floors."""
    est = ESTIMATOR_STREAMS.get(autopilot)
    if est is None:
        raise ConfigError(f"no link plan for autopilot {autopilot!r}: px4 or ardupilot")
    base = DEFAULT_STREAMS
    own = (est, PX4_STATUSTEXT) if autopilot == "px4" else (est,)
    return (*base[:4], *own, *base[4:])


#: PX4 sends a serial link's streams within its data rate, ``MAV_x_RATE`` B/s, 0 by default:
#: half the line (``baud / 20``, "1/2 of bandwidth by default" in PX4's mavlink_main.cpp; the
#: console says "data rate: 2880 B/s on /dev/... @ 57600B"), and slows *every* stream alike
#: (its ``rate_mult``, never above 1 without flow control) when what they would send exceeds
#: it, the law's too. The downlink is planned within that share, no more than ``share``.
PX4_SERIAL_DATA_RATE_SHARE = 0.5


def autopilot_downlink_share(autopilot: str, share: float = DEFAULT_SHARE) -> float | None:
    """The downlink's share of a serial link for ``autopilot`` where it is not ``share``: PX4's
    default serial data rate (:data:`PX4_SERIAL_DATA_RATE_SHARE`) when below it; None else."""
    if autopilot == "px4" and share > PX4_SERIAL_DATA_RATE_SHARE:
        return PX4_SERIAL_DATA_RATE_SHARE
    return None


def worst_case_autopilot(signed: bool = False) -> str:
    """The autopilot whose streams' floors cost the most bytes (the plan for an autopilot not
    known yet, ``--autopilot auto``: a link that carries it carries either; PX4's, whose
    downlink is also the narrower, :func:`autopilot_downlink_share`)."""

    def floors(kind: str) -> float:
        return sum(w.floor_hz * frame_bytes(w.msg_id, signed) for w in streams_for(kind))

    return max(AUTOPILOTS, key=floors)


#: Where the law's position may come from, preferred first (ODOMETRY carries the velocity in
#: the same sample; LOCAL_POSITION_NED is a sixth of its size).
POSITION_STREAMS = (M.MAVLINK_MSG_ID_ODOMETRY, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED)
#: The rate of a position stream the law does not fly on (the bridge's REDUNDANT_STREAM_HZ).
SPARE_POSITION_HZ = 10.0


#: What an autopilot sends that is no stream (answers, its announcements, events, missions):
#: never asked to stop. Everything else it sends unasked is a stream of its link's defaults.
NOT_STREAMS = frozenset(
    {
        M.MAVLINK_MSG_ID_HEARTBEAT,
        M.MAVLINK_MSG_ID_COMMAND_ACK,
        M.MAVLINK_MSG_ID_COMMAND_LONG,
        M.MAVLINK_MSG_ID_COMMAND_INT,
        M.MAVLINK_MSG_ID_STATUSTEXT,
        M.MAVLINK_MSG_ID_PARAM_VALUE,
        M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
        300,  # PROTOCOL_VERSION (not in pymavlink's common either)
        410,  # EVENT, CURRENT_EVENT_SEQUENCE, RESPONSE_EVENT_ERROR: PX4's events protocol
        411,  # (development.xml, not in pymavlink's common)
        413,
        M.MAVLINK_MSG_ID_MISSION_ACK,
        M.MAVLINK_MSG_ID_MISSION_COUNT,
        M.MAVLINK_MSG_ID_MISSION_REQUEST,
        M.MAVLINK_MSG_ID_MISSION_REQUEST_INT,
        M.MAVLINK_MSG_ID_MISSION_ITEM_INT,
        M.MAVLINK_MSG_ID_SETUP_SIGNING,
    }
)


def unasked_streams(seen_msg_ids: Iterable[int], plan: LinkPlan) -> list[int]:
    """The streams the autopilot sends that ``plan`` did not ask for (its link's defaults: PX4's
    onboard mode sends some forty, GLOBAL_POSITION_INT at 50 Hz among them), to be stopped:
    they share the link with the planned ones, and PX4 slows *every* stream alike to fit its
    serial data rate, the law's too. Sorted, without :data:`NOT_STREAMS`."""
    return sorted(
        i for i in set(seen_msg_ids) if i not in plan.stream_rates_hz and i not in NOT_STREAMS
    )


def _name(msg_id: int) -> str:
    return str(ardupilotmega.mavlink_map[msg_id].msgname)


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
    #: the autopilot whose streams were planned (``px4``/``ardupilot``)
    autopilot: str = "px4"
    #: the downlink's share where it is not ``share`` (PX4's serial data rate), else None
    downlink_share: float | None = None
    #: the autopilot's default streams to stop (:data:`DEFAULTS_OFF`), asked after the plan's
    streams_off: tuple[int, ...] = ()

    @property
    def budget_bytes_s(self) -> float:
        """What the uplink may use (and the downlink, without a ``downlink_share``): ``share``
        of the capacity."""
        return self.share * self.capacity_bytes_s

    @property
    def downlink_budget_bytes_s(self) -> float:
        """What the downlink may use."""
        down = self.share if self.downlink_share is None else self.downlink_share
        return down * self.capacity_bytes_s

    def __str__(self) -> str:
        cap = self.capacity_bytes_s
        limited = not math.isinf(cap)
        head = (
            f"link: {cap:.0f} B/s (= {cap * 10:.0f} baud), {self.share:.0%} share = "
            f"{self.budget_bytes_s:.0f} B/s each way"
            if limited
            else "link: unlimited (UDP)"
        )
        if limited and self.downlink_share is not None:
            head += (
                f" (downlink {self.downlink_share:.0%} = {self.downlink_budget_bytes_s:.0f} B/s: "
                f"{self.autopilot}'s serial data rate)"
            )

        def used(b: float, budget: float) -> str:
            return f"{b:.0f} of {budget:.0f} B/s" if limited else f"{b:.0f} B/s"

        sp, hb = M.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET, M.MAVLINK_MSG_ID_HEARTBEAT
        up = ", ".join(
            f"{_name(i)} {hz:g} Hz x {self.frame_sizes[i]} B"
            for i, hz in ((sp, self.setpoint_rate_hz), (hb, self.heartbeat_rate_hz))
        )
        down = ", ".join(
            f"{_name(i)} {hz:g} Hz" + (f" x {self.frame_sizes[i]} B" if hz else " (off)")
            for i, hz in self.stream_rates_hz.items()
        )
        if self.streams_off:
            down += f"; {len(self.streams_off)} of {self.autopilot}'s default streams off"
        return (
            f"{head}\nuplink   {used(self.uplink_bytes_s, self.budget_bytes_s)}: {up}\n"
            f"downlink {used(self.downlink_bytes_s, self.downlink_budget_bytes_s)}: {down}"
        )


def _floor_hz(x: float) -> float:
    """Rates are planned in whole hertz below the asked one (a clean SET_MESSAGE_INTERVAL)."""
    return float(math.floor(x + 1e-9))


def _refusal(
    cap: float,
    position_msg_ids: Sequence[int],
    size: dict[int, int],
    best_rate: Callable[[int, float], float],
    least_rate: Callable[[int, float], float],
    min_rate_hz: float | None,
) -> str:
    """Why a link of ``cap`` B/s cannot carry the law, and the least baud that would (on the
    cheapest position stream): one line."""
    pos = min(position_msg_ids, key=lambda i: size[i])
    need_hz, got_hz = least_rate(pos, cap), best_rate(pos, cap)
    sp_b, att_b = (
        size[M.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET],
        size[M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION],
    )
    head = f"link of {cap:.0f} B/s ({cap * 10:.0f} baud) cannot carry the law: "
    if min_rate_hz is not None:
        why = f"its minimum is {min_rate_hz:g} Hz"
    else:
        link_ms = 1e3 * link_delay_s(cap, att_b + size[pos], sp_b)
        left_ms = 1e3 * (DELAY_MARGIN_S - AUTOPILOT_EXTRA_DELAY_S) - link_ms
        why = (
            f"the flight preset's delay margin of {DELAY_MARGIN_S * 1e3:.0f} ms (the loop delay "
            f"at which it still tracks, benchmarks/bench_delay_margin.py), less "
            f"{AUTOPILOT_EXTRA_DELAY_S * 1e3:.0f} ms of the autopilot's rate loop and "
            f"{link_ms:.0f} ms of this link's frames (attitude and {_name(pos)} down, the "
            "setpoint up), "
            + (
                f"leaves {left_ms:.0f} ms for half a period of the setpoint: at least "
                f"{need_hz:g} Hz"
                if math.isfinite(need_hz)
                else "leaves nothing for the setpoint's period: no rate will do"
            )
        )
    carries = f"; the link's bytes carry {max(got_hz, 0.0):g} Hz" if math.isfinite(need_hz) else ""

    def fits(baud: int) -> bool:
        c = baud / 10.0
        return best_rate(pos, c) >= least_rate(pos, c)

    lo, hi = 1, 100_000_000  # the least baud that fits, by bisection (fitting grows with baud)
    while lo < hi:
        mid = (lo + hi) // 2
        lo, hi = (lo, mid) if fits(mid) else (mid + 1, hi)
    standard = next((b for b in STANDARD_BAUDS if b >= lo), None)
    return (
        head
        + why
        + carries
        + f": at least {lo} baud"
        + (f" (the next standard rate: {standard})" if standard is not None else "")
    )


def plan_link(
    capacity: float | None,
    rate_hz: float,
    *,
    min_rate_hz: float | None = None,
    share: float = DEFAULT_SHARE,
    signed: bool = False,
    heartbeat_hz: float = 1.0,
    autopilot: str = "px4",
    streams: Sequence[StreamWish] | None = None,
    position_msg_ids: Sequence[int] = POSITION_STREAMS,
    downlink_share: float | None = None,
) -> LinkPlan:
    """The rates a link of ``capacity`` bytes/s (None or ∞: unlimited) carries within ``share``
    each way (the downlink within ``downlink_share`` where given:
    :func:`autopilot_downlink_share`), the law flown at ``rate_hz`` or as near as fits, never
    below ``min_rate_hz`` (None: the delay margin's, :func:`min_rate_for_delay`, for the
    position stream flown on); ConfigError naming the smallest baud that would do. ``streams``:
    the others asked for (default: :func:`streams_for` ``autopilot``). See the module
    docstring."""
    if streams is None:
        streams = streams_for(autopilot)
    cap = math.inf if capacity is None else float(capacity)
    if not cap > 0:
        raise ConfigError(f"link capacity must be > 0 B/s, got {capacity}")
    if not 0 < share <= 1:
        raise ConfigError(f"link share must be in (0, 1], got {share}")
    if downlink_share is not None and not 0 < downlink_share <= 1:
        raise ConfigError(f"downlink share must be in (0, 1], got {downlink_share}")
    down_share = share if downlink_share is None else downlink_share
    if min_rate_hz is not None and not 0 < min_rate_hz <= rate_hz:
        raise ConfigError(f"need 0 < min_rate_hz <= rate_hz, got {min_rate_hz} and {rate_hz}")
    if min_rate_hz is None and not rate_hz >= RATE_FLOOR_HZ:
        raise ConfigError(
            f"need rate_hz >= {RATE_FLOOR_HZ:g} Hz (the least setpoint rate on any link), "
            f"got {rate_hz}"
        )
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
    down_budget = down_share * cap
    sp_b, hb_b, att_b = (
        size[M.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET],
        size[M.MAVLINK_MSG_ID_HEARTBEAT],
        size[M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION],
    )
    up_fixed = heartbeat_hz * hb_b
    down_fixed = sum(s.floor_hz * size[s.msg_id] for s in streams)

    def best_rate(pos: int, c: float = cap) -> float:
        """The highest setpoint rate (≤ rate_hz) the floors leave room for on a link of ``c``
        B/s, flying on ``pos``."""
        per_sample_down = att_b + size[pos]
        r = min((down_share * c - down_fixed) / per_sample_down, (share * c - up_fixed) / sp_b)
        return rate_hz if r >= rate_hz else _floor_hz(r)

    def least_rate(pos: int, c: float = cap) -> float:
        """The least rate the law may fly at on ``pos`` over a link of ``c`` B/s."""
        if min_rate_hz is not None:
            return min_rate_hz
        return min_rate_for_delay(c, att_b + size[pos], sp_b)

    rates = {pos: best_rate(pos) for pos in position_msg_ids}
    ok = [pos for pos in position_msg_ids if rates[pos] >= least_rate(pos)]
    first = position_msg_ids[0]
    if not ok:
        raise ConfigError(_refusal(cap, position_msg_ids, size, best_rate, least_rate, min_rate_hz))
    position = first if first in ok and rates[first] >= rate_hz else max(ok, key=rates.__getitem__)
    r = rates[position]
    plan_rates: dict[int, float] = {M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: r, position: r}
    down = down_fixed + r * (att_b + size[position])
    spares = [s for s in streams if s.msg_id not in plan_rates]
    spares += [StreamWish(i, SPARE_POSITION_HZ) for i in position_msg_ids if i != position]
    for s in spares:  # in order: each takes what fits of its wish, beyond its floor
        b = size[s.msg_id]
        room = down_budget - down + s.floor_hz * b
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
        autopilot=autopilot,
        downlink_share=downlink_share,
        streams_off=tuple(i for i in DEFAULTS_OFF.get(autopilot, ()) if i not in plan_rates),
    )
