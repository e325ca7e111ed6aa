"""The autopilot's clock in a ``.tlog``: every message placed on it, timestamped or not.

A ``.tlog`` stamps each frame with the recorder's wall time (UNIX µs); the autopilot stamps its
own messages with its boot time (``time_boot_ms``, ``time_usec``). The two clocks run at one
fixed ratio only when the autopilot runs in real time: a sped-up simulator runs faster, a
lockstep one at an irregular pace (it waits for the offboard computer). So a message without
a timestamp (HEARTBEAT, STATUSTEXT, COMMAND_ACK) is placed through a map built from the
autopilot's timestamped messages themselves: tlog wall time → autopilot time, monotone and
piecewise linear between consecutive timestamped messages (:meth:`AutopilotClock.place`).

What the map handles:

- the boot time going back and staying back: a new *segment*, with a map of its own. A reboot
  (back to a time the autopilot could have reached since its last stamp) is shifted to follow
  the previous boot by the wall time between them, so the times stay one timeline (the first
  boot's are its boot times); a clock that merely stepped back (ArduPilot SITL's did, by 1.4 s)
  keeps its stamps;
- the wrap of 32-bit stamps (``time_boot_ms`` every 49.7 days, a ``uint32`` ``time_usec``
  such as SERVO_OUTPUT_RAW's every 71.6 min): unwrapped to the value nearest the clock so far;
- a stamp that disagrees with the ones after it (a stale HOME_POSITION, a corrupt value): an
  outlier, kept out of the map (its message keeps its own time);
- ``time_usec`` in UNIX time rather than boot time: not a boot time, so not a stamp (the
  message is placed like an untimed one); SYSTEM_TIME's ``time_unix_usec`` is never read;
- messages before the first stamp of a segment or after its last: extrapolated at the
  segment's mean pace (autopilot seconds per wall second).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

#: a step of the boot time larger than this (either way) is checked against the stamps after
#: it: real (a reboot, a gap in the log) when they are all nearer to it than to the clock before
#: it, else an outlier. Streams of one autopilot lag each other by far less (tens of ms); a
#: stale stamp (HOME_POSITION's) is far older; a smaller step is taken as it is
JUMP_S = 1.0
#: how many stamps after a step decide it
CONFIRM = 3
#: ``time_usec`` at or above this is UNIX time, not boot time (1e15 µs: 31.7 years of uptime)
UNIX_US = 1e15
_MS_WRAP_S = 2.0**32 / 1e3  # uint32 ms
_US_WRAP_S = 2.0**32 / 1e6  # uint32 µs


def boot_stamp(msg: Any, cache: dict[type, tuple[str, float, float] | None]) -> tuple[float, float]:
    """``(boot time in s, wrap period in s or 0)`` of a pymavlink message's own stamp, or
    ``(nan, 0)`` without a boot-relative one: ``time_boot_ms`` first, else ``time_usec`` when
    below :data:`UNIX_US` (and not 0, MAVLink's 'unknown'). ``cache`` holds, per message class,
    which field and its scale and wrap, read once from the class's field types."""
    cls = type(msg)
    if cls not in cache:
        types = dict(
            zip(getattr(msg, "fieldnames", ()), getattr(msg, "fieldtypes", ()), strict=False)
        )
        if "time_boot_ms" in types:
            cache[cls] = (
                "time_boot_ms",
                1e-3,
                _MS_WRAP_S if types["time_boot_ms"] == "uint32_t" else 0.0,
            )
        elif "time_usec" in types:
            cache[cls] = (
                "time_usec",
                1e-6,
                _US_WRAP_S if types["time_usec"] == "uint32_t" else 0.0,
            )
        else:
            cache[cls] = None
    how = cache[cls]
    if how is None:
        return math.nan, 0.0
    name, scale, wrap_s = how
    raw = getattr(msg, name, None)
    if raw is None or (name == "time_usec" and not 0 < raw < UNIX_US):
        return math.nan, 0.0
    return float(raw) * scale, wrap_s


@dataclass
class AutopilotClock:
    """The (tlog wall time → autopilot time) map of one ``.tlog``.

    Feed it every stamped message in file order (:meth:`stamp`), then :meth:`build` it with the
    autopilot's source; then :meth:`time_of` gives a stamped message's time and :meth:`place`
    an unstamped one's, both on one monotone timeline in seconds (the first boot's clock)."""

    _index: list[int] = field(default_factory=list)
    _wall_s: list[float] = field(default_factory=list)
    _value_s: list[float] = field(default_factory=list)
    _wrap_s: list[float] = field(default_factory=list)
    _source: list[int] = field(default_factory=list)
    #: after build(): per stamp, its time on the timeline
    _t_s: Array = field(default_factory=lambda: np.zeros(0))
    #: after build(): the map's points (clock stamps, not outliers), by segment
    _segments: list[tuple[Array, Array, Array]] = field(default_factory=list)
    #: after build(): per segment, the shift of its boot times onto the timeline
    _offsets: list[float] = field(default_factory=list)
    #: after build(): per segment, whether it follows the previous one on the timeline (a
    #: reboot) rather than overlapping it (a clock that stepped back)
    _follows: list[bool] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def stamp(self, index: int, wall_s: float, value_s: float, wrap_s: float, source: int) -> int:
        """Record a message's own boot time ``value_s`` (wrapping every ``wrap_s``, 0 never);
        ``index`` its place in the file, ``source`` its ``sys * 256 + comp``. Returns an id for
        :meth:`time_of`."""
        self._index.append(index)
        self._wall_s.append(wall_s)
        self._value_s.append(value_s)
        self._wrap_s.append(wrap_s)
        self._source.append(source)
        return len(self._index) - 1

    def __len__(self) -> int:
        return len(self._index)

    def build(self, source: int | None) -> None:
        """Segments, unwrapping, outliers and the map, from the stamps of ``source`` (the
        autopilot's ``sys * 256 + comp``; None: the most frequent source). The other sources'
        stamps (the offboard computer's SET_ATTITUDE_TARGET, another component) are not in the
        map; their times are unwrapped and shifted as the autopilot's around them."""
        n = len(self._index)
        self._t_s = np.full(n, math.nan)
        self._segments, self._offsets, self._follows = [], [], []
        if not n:
            return
        src = np.asarray(self._source)
        if source is None or not np.any(src == source):
            values, counts = np.unique(src, return_counts=True)
            source = int(values[np.argmax(counts)])
        is_clock = src == source
        clock_ids = np.flatnonzero(is_clock)
        value = np.asarray(self._value_s)
        wrap = np.asarray(self._wrap_s)
        # wall time monotone: the recorder's clock may step back (an NTP correction)
        wall = np.maximum.accumulate(np.asarray(self._wall_s))

        def unwrapped(i: int, ref: float | None) -> float:
            if wrap[i] <= 0 or ref is None:
                return float(value[i])
            k = max(0, round((ref - value[i]) / wrap[i]))  # the turn nearest the clock so far
            return float(value[i] + k * wrap[i])

        seg = np.zeros(n, dtype=int)  # each stamp's segment
        u = np.zeros(n)  # each stamp's boot time, unwrapped
        in_map = np.zeros(n, dtype=bool)
        ref: float | None = None  # the clock so far (the largest accepted stamp of the segment)
        first: tuple[float, float] = (0.0, 0.0)  # the segment's first map point (wall, boot time)
        last_wall = 0.0  # the segment's last map point's wall time
        reboots = [False]  # per segment: it began with a reboot (else with the clock stepping back)
        back_s: list[float] = []  # how far the clock stepped back, where it was no reboot
        nxt = 0  # position in clock_ids of the next clock stamp
        outliers = 0
        for i in range(n):
            seg[i] = len(reboots) - 1
            if not is_clock[i]:
                u[i] = unwrapped(i, ref)
                continue
            nxt += 1
            ui = unwrapped(i, ref)
            if ref is None or abs(ui - ref) <= JUMP_S:
                if ref is None:
                    first = (float(wall[i]), ui)
                ref = ui if ref is None else max(ref, ui)
                u[i], in_map[i], last_wall = ui, True, float(wall[i])
                continue
            # a jump: real when the next stamps agree with it rather than with the clock so far.
            # Back to a time the autopilot could have reached since the last stamp (at the pace
            # so far): a reboot, whose clock restarts unwrapping; else the clock stepped back.
            span = last_wall - first[0]
            pace = (ref - first[1]) / span if span > 0 else 1.0
            reboot = ui < ref and value[i] <= pace * (wall[i] - last_wall) + JUMP_S
            fresh = float(value[i]) if reboot else ui
            after = clock_ids[nxt : nxt + CONFIRM]
            agree = len(after) > 0
            for j in after:
                uj = unwrapped(j, None if reboot else ref)
                agree = agree and abs(uj - fresh) < abs(uj - ref)
            if not agree:
                u[i] = ui  # an outlier: its own time, but not the clock's
                outliers += 1
                continue
            if fresh < ref:  # the boot time went back and stayed back: a new segment
                if not reboot:
                    back_s.append(ref - fresh)
                reboots.append(reboot)
                seg[i] = len(reboots) - 1
                first = (float(wall[i]), fresh)
            ref, u[i], in_map[i], last_wall = fresh, fresh, True, float(wall[i])
        # the map per segment: wall and boot time, made monotone (streams lag each other); a
        # reboot's segment follows the previous one by the wall time between them
        offset = 0.0
        for k, reboot in enumerate(reboots):
            pts = np.flatnonzero(in_map & (seg == k))  # never empty: a segment starts with one
            a = np.maximum.accumulate(u[pts])
            if reboot:
                w_prev, t_prev = self._segments[-1][1][-1], self._segments[-1][2][-1]
                offset = t_prev + (wall[pts[0]] - w_prev) - a[0]
            idx = np.asarray(self._index)[pts].astype(float)
            self._segments.append((idx, wall[pts], a + offset))
            self._offsets.append(offset)
            self._follows.append(reboot)
        self._t_s = u + np.asarray(self._offsets)[seg]
        if sum(reboots):
            self.notes.append(
                f"the autopilot rebooted {sum(reboots)} time(s) (its boot time restarted): each "
                "boot's times follow the previous one's by the tlog's wall time between them"
            )
        if back_s:
            self.notes.append(
                f"the autopilot's clock stepped back {len(back_s)} time(s) without a reboot (by "
                f"up to {max(back_s):.3g} s): its times are kept as stamped"
            )
        if outliers:
            self.notes.append(
                f"{outliers} autopilot time stamp(s) disagreeing with the ones after them "
                f"(by over {JUMP_S:g} s): not used to place the untimed messages"
            )

    def time_of(self, stamp_id: int) -> float:
        """A stamped message's time on the timeline (after :meth:`build`)."""
        return float(self._t_s[stamp_id])

    def place(self, index: int, wall_s: float) -> float:
        """An unstamped message's time: its wall time interpolated in the map between the map
        points before and after it in the file (file order breaks ties of wall time, which a
        lockstep flight has: many autopilot stamps within one µs of wall time); before the
        first or after the last point of its segment, extrapolated at the segment's mean pace.
        Between two segments, it belongs to the one nearer in wall time. NaN without a map."""
        segs = self._segments
        if not segs:
            return math.nan
        k = 0
        while k + 1 < len(segs) and index > segs[k][0][-1]:
            k += 1  # now index <= the last point of segment k, or k is the last segment
        if k > 0 and index < segs[k][0][0]:
            gap_before = wall_s - segs[k - 1][1][-1]
            gap_after = segs[k][1][0] - wall_s
            if gap_before < gap_after:
                k -= 1
        idx, wall, t = segs[k]
        j = int(np.searchsorted(idx, index))  # idx[j - 1] < index <= idx[j]
        if 0 < j < len(idx):
            w0, w1, t0, t1 = wall[j - 1], wall[j], t[j - 1], t[j]
            if w1 <= w0:
                return float(t0)  # a tie: the autopilot time known when it arrived
            frac = min(1.0, max(0.0, (wall_s - w0) / (w1 - w0)))
            return float(t0 + frac * (t1 - t0))
        pace = (t[-1] - t[0]) / (wall[-1] - wall[0]) if wall[-1] > wall[0] else 1.0
        if j == 0:
            # not before its boot (boot time 0), nor before the previous boot's last time
            floor = max(self._offsets[k], segs[k - 1][2][-1] if self._follows[k] else -math.inf)
            return float(max(floor, t[0] - pace * max(0.0, wall[0] - wall_s)))
        return float(t[-1] + pace * max(0.0, wall_s - wall[-1]))
