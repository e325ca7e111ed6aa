"""The mock's stream table: what is sent, how often (:class:`StreamTable`).

A stream's period and next due time are kept exactly; it is sent on the first whole-millisecond
grain at or after its due time (:class:`StepGrid`), so a sample's ``time_boot_ms`` is its exact
simulated time and the average rate is the one asked. On a step several streams are due, the
ATTITUDE_QUATERNION sample goes last: it is the sample a lockstep controller answers, so
everything of the same instant is already on the wire. Each message is packed by its encoder
(:mod:`sitl_mock.encoders`); the health it reports is :mod:`sitl_mock.health`'s. Both modules'
names are re-exported here (``from sitl_mock.streams import Telemetry, HealthFaults`` works).
"""

from __future__ import annotations

import math
from fractions import Fraction

from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.clock import StepGrid
from sitl_mock.encoders import (
    CAPABILITIES,
    EARTH_R,
    EKF_STATUS_REPORT,
    EPOCH_US,
    HOME_ALT_M,
    HOME_LAT_DEG,
    HOME_LON_DEG,
    SENSORS,
    W_ATTITUDE,
    W_ATTITUDE_QUATERNION,
    W_ATTITUDE_TARGET,
    W_AUTOPILOT_VERSION,
    W_BATTERY_STATUS,
    W_EKF_STATUS_REPORT,
    W_ESTIMATOR_STATUS,
    W_EXTENDED_SYS_STATE,
    W_GLOBAL_POSITION_INT,
    W_GPS_RAW_INT,
    W_HEARTBEAT,
    W_HIGHRES_IMU,
    W_HOME_POSITION,
    W_LOCAL_POSITION_NED,
    W_ODOMETRY,
    W_POSITION_TARGET_LOCAL_NED,
    W_SYS_STATUS,
    W_SYSTEM_TIME,
    Encoder,
    Frame,
    Packed,
    Telemetry,
    heartbeat_fields,
    rate_mode,
)
from sitl_mock.health import (
    ATT,
    BATTERY_CELLS,
    BATTERY_CRITICAL_PCT,
    BATTERY_EMERGENCY_PCT,
    BATTERY_LOW_PCT,
    CELL_EMPTY_V,
    CELL_FULL_V,
    CONST_POS,
    HORIZONTAL,
    POS_H_ABS,
    POS_H_REL,
    POS_V_ABS,
    PRED_ABS,
    PRED_REL,
    VEL_H,
    VEL_V,
    HealthFaults,
    cell_mv,
    charge_state,
    gps_satellites,
    reported_pct,
)
from sitl_mock.modes import ACCEPTED, DENIED, UNSUPPORTED, Flavour

__all__ = [
    "ATT",
    "BATTERY_CELLS",
    "BATTERY_CRITICAL_PCT",
    "BATTERY_EMERGENCY_PCT",
    "BATTERY_LOW_PCT",
    "CAPABILITIES",
    "CELL_EMPTY_V",
    "CELL_FULL_V",
    "CONST_POS",
    "DEFAULT_RATES_HZ",
    "EARTH_R",
    "EKF_STATUS_REPORT",
    "EPOCH_US",
    "FLAVOUR_RATES_HZ",
    "HEARTBEAT",
    "HOME_ALT_M",
    "HOME_LAT_DEG",
    "HOME_LON_DEG",
    "HORIZONTAL",
    "POS_H_ABS",
    "POS_H_REL",
    "POS_V_ABS",
    "PRED_ABS",
    "PRED_REL",
    "SAMPLE",
    "SENSORS",
    "VEL_H",
    "VEL_V",
    "W_ATTITUDE",
    "W_ATTITUDE_QUATERNION",
    "W_ATTITUDE_TARGET",
    "W_AUTOPILOT_VERSION",
    "W_BATTERY_STATUS",
    "W_EKF_STATUS_REPORT",
    "W_ESTIMATOR_STATUS",
    "W_EXTENDED_SYS_STATE",
    "W_GLOBAL_POSITION_INT",
    "W_GPS_RAW_INT",
    "W_HEARTBEAT",
    "W_HIGHRES_IMU",
    "W_HOME_POSITION",
    "W_LOCAL_POSITION_NED",
    "W_ODOMETRY",
    "W_POSITION_TARGET_LOCAL_NED",
    "W_SYSTEM_TIME",
    "W_SYS_STATUS",
    "Encoder",
    "Frame",
    "HealthFaults",
    "Packed",
    "StreamTable",
    "Telemetry",
    "cell_mv",
    "charge_state",
    "default_rates_hz",
    "gps_satellites",
    "heartbeat_fields",
    "rate_mode",
    "reported_pct",
]

M = mavlink
HEARTBEAT = M.MAVLINK_MSG_ID_HEARTBEAT
SAMPLE = M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION

#: PX4's onboard-link default rates (Hz) for what the mock streams.
DEFAULT_RATES_HZ: dict[int, float] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 100.0,
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 50.0,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 30.0,
    M.MAVLINK_MSG_ID_ODOMETRY: 30.0,
    M.MAVLINK_MSG_ID_HIGHRES_IMU: 50.0,
    M.MAVLINK_MSG_ID_ATTITUDE_TARGET: 10.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 5.0,
    M.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 30.0,
    M.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    # PX4's onboard mode: BATTERY_STATUS 0.5 Hz; GPS_RAW_INT at each GPS sample ("unlimited"),
    # the mock's GPS at 8 Hz as its estimator's (sitl_mock.estimator)
    M.MAVLINK_MSG_ID_BATTERY_STATUS: 0.5,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: 8.0,
    # off unless asked for (SET_MESSAGE_INTERVAL): what a ground station or `shadow` asks for
    M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 0.0,
}
#: The estimator's status, each flavour its own: PX4's ESTIMATOR_STATUS (onboard mode 1 Hz);
#: ArduPilot's EKF_STATUS_REPORT (ardupilotmega; streamed with EXTRA3, here at 1 Hz). PX4 has
#: no EKF_STATUS_REPORT, ArduPilot no ESTIMATOR_STATUS: each refuses the other's.
FLAVOUR_RATES_HZ: dict[Flavour, dict[int, float]] = {
    Flavour.PX4: {M.MAVLINK_MSG_ID_ESTIMATOR_STATUS: 1.0},
    Flavour.ARDUPILOT: {EKF_STATUS_REPORT: 1.0},
}


def default_rates_hz(flavour: Flavour) -> dict[int, float]:
    """What the mock streams unasked, as ``flavour``: :data:`DEFAULT_RATES_HZ` and the
    flavour's estimator status."""
    return {**DEFAULT_RATES_HZ, **FLAVOUR_RATES_HZ[flavour]}


class StreamTable:
    """Which message is due on which physics step, per stream in :data:`DEFAULT_RATES_HZ` order:
    its period (physics steps, exact; None: off), its exact next due time and the step it goes
    on (the first whole-millisecond grain at or after the due time, :class:`StepGrid`).

    Each message moves the due time on by the exact period, not to the step it went on, so the
    grain's rounding does not add up: 30 Hz (40/3 steps at 400 Hz) goes 35, 35, 30 ms apart, at
    30 Hz on average. PX4 does the same (``MavlinkStream::update`` moves its last-sent time on by
    the interval, not to the time of sending). Whole-grain periods (100, 50, 20 Hz at 400 Hz) go
    exactly every period. A stream found behind by more than the grain and half a period (steps
    not walked) goes once then and a period later, as PX4's resets its last-sent time to now
    beyond 1.5 intervals: what it missed is not sent."""

    def __init__(
        self,
        grid: StepGrid,
        rates_hz: dict[int, float],
        defaults_hz: dict[int, float] = DEFAULT_RATES_HZ,
    ) -> None:
        self.grid = grid
        #: the streams and their rates unasked (:func:`default_rates_hz`)
        self.defaults_hz = defaults_hz
        self.period: dict[int, Fraction | None] = {
            k: grid.period_of_hz(v) if v > 0 else None for k, v in defaults_hz.items()
        }
        for k, v in rates_hz.items():
            self.period[k] = grid.period_of_hz(v) if v > 0 else None
        #: the step each stream goes on next (a grain: what :meth:`due` compares)
        self.next_tick: dict[int, int] = dict.fromkeys(self.period, 0)
        #: each stream's exact next due time, in steps × its period's denominator (integers, so
        #: the due times never round)
        self._due: dict[int, int] = dict.fromkeys(self.period, 0)
        #: the first step anything is due (before it, :meth:`due` has nothing: the endpoint
        #: skips the call on a quiet step)
        self.soonest = 0
        #: the streams that are on, in ``period``'s order, each with its period's numerator,
        #: denominator and a grain in the denominator's units (what :meth:`due` walks; made
        #: again by :meth:`_refresh`, which every change of ``period`` calls)
        self._active: dict[int, tuple[int, int, int]] = {}
        self._refresh()

    def _refresh(self) -> None:
        """The streams that are on and the first step anything is due (a quiet step costs one
        comparison)."""
        g = self.grid.grain
        self._active = {
            k: (p.numerator, p.denominator, p.denominator * g)
            for k, p in self.period.items()
            if p is not None
        }
        due = [self.next_tick[k] for k in self._active]
        self.soonest = min(due) if due else 1 << 62

    def _go_on_grain(self, mid: int, due: int, den: int) -> None:
        """Stream ``mid`` is next due at ``due`` / ``den`` steps: it goes on the first grain at
        or after that."""
        g = self.grid.grain
        self._due[mid] = due
        self.next_tick[mid] = -(-due // (den * g)) * g

    def reset(self) -> None:
        """A boot: every stream is due at once."""
        self.next_tick = dict.fromkeys(self.period, 0)
        self._due = dict.fromkeys(self.period, 0)
        self.soonest = 0

    def rephase(self, t0: int, tick: int) -> None:
        """Put every stream in phase with step ``t0``: next due at ``t0 + k period`` after
        ``tick`` (lockstep engagement), on the first grain at or after it."""
        for mid, period in self.period.items():
            if period is not None:
                num, den = period.numerator, period.denominator
                k = max(0, -(-(tick + 1 - t0) * den // num))
                self._go_on_grain(mid, t0 * den + k * num, den)
        self._refresh()

    def heartbeat_sent(self, tick: int) -> None:
        """A heartbeat went out at ``tick`` (a mode change): the next is a period later."""
        period = self.period[HEARTBEAT] or Fraction(self.grid.hz)
        num, den = period.numerator, period.denominator
        self._go_on_grain(HEARTBEAT, tick * den + num, den)
        self._refresh()

    def due(self, tick: int, muted: bool) -> tuple[list[int], bool]:
        """The streams due at ``tick`` (their due time moves on) and whether the attitude
        sample is among them; muted, only the heartbeat is sent."""
        if tick < self.soonest:
            return [], False
        out: list[int] = []
        sample = False
        next_tick = self.next_tick
        exact = self._due
        g = self.grid.grain
        soonest = 1 << 62  # :meth:`_refresh`, in the same pass
        for msg_id, (num, den, span) in self._active.items():
            nt = next_tick[msg_id]
            if tick < nt:
                if nt < soonest:  # noqa: PLR1730 (a comparison, not a call, per stream)
                    soonest = nt
                continue
            # the exact due time moves on by the exact period; a stream found behind by more
            # than the grain's rounding and half a period starts again from now, as PX4's
            # (MavlinkStream::update: dt ≥ 1.5 intervals since the last) and sends nothing
            # of what it missed. Never at this step or before it: a due time after it goes on
            # a later grain (a floor at the next grain itself would move a due time between
            # the grains onto it, and lose that much phase each time: 160 Hz flew 133)
            last = exact[msg_id]
            now = tick * den
            d = now + num if 2 * (now - last - span) >= num else last + num
            if d <= now:
                d = now + 1
            exact[msg_id] = d
            # the first grain at or after it (:meth:`_go_on_grain`, inline on the hot path)
            nt = next_tick[msg_id] = -(-d // span) * g
            if nt < soonest:  # noqa: PLR1730
                soonest = nt
            if muted and msg_id != HEARTBEAT:
                continue
            if msg_id == SAMPLE:
                sample = True
            else:
                out.append(msg_id)
        self.soonest = soonest
        return out, sample

    def set_interval(self, msg_id_f: float, interval_us: float, tick: int) -> tuple[int, str]:
        """MAV_CMD_SET_MESSAGE_INTERVAL: a MAV_RESULT and what to say about a refusal ('')."""
        if not (math.isfinite(msg_id_f) and math.isfinite(interval_us)):
            return DENIED, ""
        mid = int(msg_id_f)
        if mid not in self.defaults_hz:
            return UNSUPPORTED, f"Message {mid} cannot be streamed"
        period: Fraction | None
        if interval_us == -1:
            period = None
        elif interval_us == 0:
            hz = self.defaults_hz[mid]
            period = self.grid.period_of_hz(hz) if hz > 0 else None
        elif interval_us > 0:
            period = self.grid.period_of_us(interval_us)
        else:
            return DENIED, ""
        self.period[mid] = period
        den = period.denominator if period is not None else 1
        # at once (the next grain), then every period from there
        self._go_on_grain(mid, self.grid.grain_after(tick) * den, den)
        self._refresh()
        return ACCEPTED, ""
