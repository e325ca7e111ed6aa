"""The mock's one clock: simulated time on a grid of physics steps, its pacing against the wall
clock, and the lockstep state.

Simulated time is ``ticks / physics_hz`` exactly (never a running sum of ``dt``), so that
``time_boot_ms`` and ``time_usec`` are exact integer functions of the step count. Telemetry is
sent on the steps that fall on a whole millisecond (every 2nd at 400 Hz, a 5 ms grain): a
sample's ``time_boot_ms`` is then its exact time and its ``time_usec`` agrees with it. A stream's
period is no whole number of grains (30 Hz is 40/3 steps): it is kept exactly, and each message
goes on the first grain at or after its exact due time (:class:`sitl_mock.streams.StreamTable`),
so the average rate is the one asked. The wall clock only
paces a free-running mock (:class:`ClockStats`) and times lockstep answers; no message carries it.
"""

from __future__ import annotations

import collections
import math
import time
from dataclasses import dataclass, field
from fractions import Fraction

#: the largest denominator of a stream's period in steps: an asked rate or interval with up to
#: six decimals is kept exactly, and the due times stay machine-sized integers
PERIOD_DENOMINATOR_MAX = 1_000_000


class StepGrid:
    """Physics steps at ``physics_hz`` and the whole-millisecond grain telemetry lives on."""

    __slots__ = ("dt", "grain", "hz")

    def __init__(self, physics_hz: float) -> None:
        self.hz = int(physics_hz)
        self.dt = 1.0 / self.hz
        #: physics steps per whole-millisecond grain (2 at 400 Hz, 1 at 1 kHz)
        self.grain = self.hz // math.gcd(self.hz, 1000)

    def period_of_hz(self, rate_hz: float) -> Fraction:
        """A stream's period at ``rate_hz`` (> 0) in physics steps, exactly (30 Hz at 400 Hz:
        40/3); at least one grain (a faster stream, or an infinite rate, goes on every grain)."""
        if rate_hz == math.inf:
            return Fraction(self.grain)
        return self._at_least_a_grain(Fraction(self.hz) / Fraction(rate_hz))

    def period_of_us(self, interval_us: float) -> Fraction:
        """A stream's period of ``interval_us`` (> 0, finite; MAV_CMD_SET_MESSAGE_INTERVAL's) in
        physics steps: in whole microseconds, truncated as PX4 keeps a stream's interval (an
        ``int``; the command's float32 param carries 1e6 / 26 as 38461.54), then exactly
        (38461 µs at 400 Hz: 38461/2500 steps); at least one grain."""
        return self._at_least_a_grain(Fraction(int(interval_us) * self.hz, 1_000_000))

    def _at_least_a_grain(self, steps: Fraction) -> Fraction:
        return max(Fraction(self.grain), steps.limit_denominator(PERIOD_DENOMINATOR_MAX))

    def grain_after(self, tick: int) -> int:
        """The first whole-millisecond step after ``tick``."""
        g = self.grain
        return (tick // g + 1) * g

    def t_s(self, tick: int) -> float:
        """Simulated seconds at ``tick`` (exact, not a running sum)."""
        return tick / self.hz

    def t_ms(self, tick: int) -> int:
        """``time_boot_ms`` at ``tick``."""
        return tick * 1000 // self.hz

    def t_us(self, tick: int) -> int:
        """``time_usec`` at ``tick``."""
        return tick * 1_000_000 // self.hz

    def tick_of_ms(self, t_ms: int) -> int:
        """The step of a whole-millisecond sample (exact: samples fall on whole milliseconds)."""
        return t_ms * self.hz // 1000


class ClockStats:
    """The simulated clock against the wall clock: the pacing schedule of a free-running mock,
    the real-time factor it achieves, and the wall time it gave up when it fell behind."""

    def __init__(self, speedup: float) -> None:
        self.speedup = speedup
        self.wall0 = 0.0
        self.sim_s = 0.0  # simulated seconds run (across reboots)
        self.behind_events = 0
        self.behind_s = 0.0  # wall seconds by which the schedule was moved back
        self._origin = 0.0  # wall time at which sim_s would have been 0 on the schedule
        self._wall_last = 0.0
        self._window: collections.deque[tuple[float, float]] = collections.deque(maxlen=8)

    def start(self, wall_s: float) -> None:
        """The simulation starts now."""
        self.wall0 = self._origin = self._wall_last = wall_s
        self._window.append((wall_s, 0.0))

    def due_wall(self, dt_s: float) -> float:
        """The wall time at which the next step of ``dt_s`` is due."""
        return self._origin + (self.sim_s + dt_s) / self.speedup

    def fall_behind(self, wall_s: float, dt_s: float) -> None:
        """Too late for the schedule: move it (simulated time slows; it never skips ahead)."""
        late = wall_s - self.due_wall(dt_s)
        self.behind_events += 1
        self.behind_s += late
        self._origin += late

    def advance(self, dt_s: float, wall_s: float, paced: bool = True) -> None:
        """One step was simulated at ``wall_s``; unpaced (lockstep) steps move the schedule."""
        self.sim_s += dt_s
        self._wall_last = wall_s
        if not paced:
            self._origin = wall_s - self.sim_s / self.speedup
        if wall_s - self._window[-1][0] >= 0.5:
            self._window.append((wall_s, self.sim_s))

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall second since the start (the asked speed-up, or less)."""
        wall = self._wall_last - self.wall0
        return self.sim_s / wall if wall > 0 else math.nan

    @property
    def recent_factor(self) -> float:
        """The same over the last few seconds."""
        (w0, s0), (w1, s1) = self._window[0], (self._wall_last, self.sim_s)
        return (s1 - s0) / (w1 - w0) if w1 > w0 else math.nan


class Take:
    """What lockstep makes of a stamped setpoint (see :meth:`LockstepState.take`)."""

    APPLY, IGNORE, ENGAGE = 0, 1, 2


@dataclass
class LockstepState:
    """Lockstep state: engaged with a controller, the sample awaiting its answer."""

    engaged: bool = False
    phased: bool = False
    awaiting_ms: int | None = None
    sent_wall: float = 0.0
    offboard_at_send: bool = False
    answer_latency_s: collections.deque[float] = field(
        default_factory=lambda: collections.deque(maxlen=20000)
    )
    #: the mock's own turn: wall seconds from an answer taken to the next sample sent (the
    #: setpoint parsed and applied, the steps in between, their telemetry encoded and sent)
    turnaround_s: collections.deque[float] = field(
        default_factory=lambda: collections.deque(maxlen=20000)
    )
    answered_wall: float | None = None

    def take(self, stamp_ms: int, now_ms: int, counters: collections.Counter[str]) -> int:
        """Whether a setpoint stamped ``stamp_ms`` is applied (:class:`Take`). Engaged, only the
        answer to the awaited sample is (one setpoint per sample: a repeat would land at a step
        that depends on the machine's speed). Not engaged, a setpoint that answers a recent
        sample engages (``Take.ENGAGE``: apply it and engage at ``stamp_ms``); one stamped with
        another clock (a client that does not answer samples) is applied and leaves the mock
        free-running."""
        if self.awaiting_ms is not None and stamp_ms == self.awaiting_ms:
            now = self.answered_wall = time.monotonic()
            self.answer_latency_s.append(now - self.sent_wall)
            self.awaiting_ms = None
            counters["lockstep_answers"] += 1
            return Take.APPLY
        if self.engaged:
            counters["lockstep_ignored"] += 1
            return Take.IGNORE
        if 0 <= now_ms - stamp_ms <= 1000:
            return Take.ENGAGE
        counters["lockstep_unstamped"] += 1
        return Take.APPLY

    def sample_sent(self, t_ms: int, offboard: bool) -> None:
        """The attitude sample of ``t_ms`` is on the wire: simulated time waits for its answer."""
        self.awaiting_ms = t_ms
        self.sent_wall = time.monotonic()
        self.offboard_at_send = offboard
        if self.answered_wall is not None:
            self.turnaround_s.append(self.sent_wall - self.answered_wall)
            self.answered_wall = None

    def latency_percentile_ms(self, q: float) -> float:
        """The answer latency's ``q`` quantile (ms; NaN before any answer)."""
        return _percentile_ms(self.answer_latency_s, q)

    def turnaround_percentile_ms(self, q: float) -> float:
        """The mock's turnaround's ``q`` quantile (ms; NaN before any)."""
        return _percentile_ms(self.turnaround_s, q)


def _percentile_ms(values_s: collections.deque[float], q: float) -> float:
    lat = sorted(values_s)
    return lat[min(len(lat) - 1, int(q * len(lat)))] * 1e3 if lat else math.nan
