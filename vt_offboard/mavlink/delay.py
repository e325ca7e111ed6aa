"""The loop's delay budget on a link: how slow a setpoint rate the law tolerates on a link of a
given capacity. Pure: numbers and two functions, no socket, no clock.

The flight preset's delay margin (:data:`DELAY_MARGIN_S`, measured on the mock) holds the loop's
delay beyond the autopilot's own rate loop: the link's (a sample's frames down, the setpoint's
up, at the line's rate: :func:`link_delay_s`), the autopilot's rate loop's excess over the
mock's (:data:`AUTOPILOT_EXTRA_DELAY_S`), and the setpoint's sample-and-hold, half a period. At
the minimum rate these fill the margin (:func:`min_rate_for_delay`), never below 20 Hz
(:data:`RATE_FLOOR_HZ`). The link budget (:mod:`vt_offboard.mavlink.budget`) plans with them.
"""

from __future__ import annotations

import math

#: The least setpoint rate on any link: MAVSDK resends offboard setpoints at 20 Hz or more, and
#: ``--rate-hz`` is bounded there (FlyConfig).
RATE_FLOOR_HZ = 20.0
DEFAULT_MIN_RATE_HZ = RATE_FLOOR_HZ
#: The flight preset's delay margin (s): the largest loop delay beyond the autopilot's own rate
#: loop at which the law still tracks the paper route (RMS < 25 cm over its 15-25 s, no abort),
#: measured on the mock in lockstep with PX4 SIH's vehicle and PX4's rate loop, the truth
#: reported ``--latency-ms`` late, at three setpoint rates (``python
#: benchmarks/bench_delay_margin.py --latencies-ms 0,50,60,70,80,90,100``):
#:
#:     rate     tracks up to    fails from                  tracked + half a period
#:     100 Hz   80 ms (8.8 cm)  90 ms (aborts: tilt cone)   85 ms
#:      50 Hz   70 ms (7.4 cm)  80 ms (37 cm), 90 aborts    80 ms
#:      25 Hz   60 ms (5.9 cm)  70 ms (aborts: tilt cone)   80 ms
#:
#: (0 ms: 1.3, 1.7, 2.5 cm.) Latency + half a period (the setpoint's sample-and-hold) is the
#: same 80-85 ms at every rate: the margin, 80 ms taken.
DELAY_MARGIN_S = 0.080
#: What the autopilot's rate loop takes beyond the mock's: PX4 v1.16 SIH's body rate follows a
#: command ~90 ms later, the mock's ~70 ms (README, "Flying PX4 SITL"). ArduPilot's is not
#: measured; the same is assumed.
AUTOPILOT_EXTRA_DELAY_S = 0.020


def link_delay_s(capacity: float, sample_bytes: int, setpoint_bytes: int) -> float:
    """The link's share of the loop delay (s): a sample's frames down and the setpoint up, each
    whole at the line's rate (``capacity`` B/s; ∞: none). Queueing is left out: the shares keep
    each direction's queue short on average."""
    if math.isinf(capacity):
        return 0.0
    return (sample_bytes + setpoint_bytes) / capacity


def min_rate_for_delay(capacity: float, sample_bytes: int, setpoint_bytes: int) -> float:
    """The least setpoint rate (Hz, whole) whose sample-and-hold (half a period) fits in what
    the delay margin leaves after the autopilot's excess and the link (:func:`link_delay_s`),
    never below :data:`RATE_FLOOR_HZ`; ∞ when the link alone eats the margin."""
    left = (
        DELAY_MARGIN_S
        - AUTOPILOT_EXTRA_DELAY_S
        - link_delay_s(capacity, sample_bytes, setpoint_bytes)
    )
    if left <= 0:
        return math.inf
    return max(RATE_FLOOR_HZ, float(math.ceil(1.0 / (2.0 * left) - 1e-9)))
