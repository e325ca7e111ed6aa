"""A datagram flood does not starve the control cycle: in lockstep, with another system's
messages arriving without end (every receive of the bridge's link brings more), the flight
completes and the mock says every attitude sample was answered in time.

The flood is put into the bridge's :meth:`Link.recv` (every call, also the drain's receive
with no wait, returns ``PER_RECV`` more), so it never ends while the flight lasts, however fast
the machine: a receive loop that drains until the socket is empty would never run its cycle
(the flood stops after ``FLOOD_S`` of wall time, so a regression fails instead of hanging)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.mock import SitlMock
from tests.e2e.conftest import fly_counting_misses, mock_config
from vt_offboard.flight import FlightConfig
from vt_offboard.flightlog import read_flight_log
from vt_offboard.mavlink.link import Link

pytestmark = pytest.mark.e2e
PER_RECV = 64
FLOOD_S = 120.0
RATE_HZ = 50.0


def test_a_flood_of_foreign_messages_leaves_the_cycle_at_its_rate(
    tmp_path: Path, monkeypatch: Any
) -> None:
    junk = mavlink.MAVLink(None, srcSystem=99, srcComponent=1)
    frame = junk.named_value_float_encode(0, b"flood", 1.0).pack(junk)
    msg = mavlink.MAVLink(None).parse_buffer(frame)[0]
    flood = {"handed": 0, "until": time.monotonic() + FLOOD_S}
    real = Link.recv

    def flooded(self: Link, timeout_s: float) -> list[Any]:
        got = real(self, timeout_s)
        if time.monotonic() < flood["until"]:
            flood["handed"] += PER_RECV
            got = [*got, *([msg] * PER_RECV)]
        return got

    monkeypatch.setattr(Link, "recv", flooded)
    with SitlMock(mock_config(4.0)) as mock:
        bridge, rep, misses = fly_counting_misses(mock, tmp_path, duration_s=4.0, rate_hz=RATE_HZ)
        flooding_at_the_end = time.monotonic() < flood["until"]
        answers = mock.endpoint.counters["lockstep_answers"]
    assert rep.outcome == "completed", rep.reason
    assert flooding_at_the_end, "the flight outlasted the flood: the flood starved the loop"
    assert bridge.session is not None
    assert bridge.session.link.counters["rx_pass_budget"] > 0  # the budget cut passes short
    # every pass receives at least once (Session.spin: its receive, or its drain after held
    # messages), and each receive brings PER_RECV: at least PER_RECV per cycle (~2450 here: a
    # lockstep pass spins several times while the mock steps)
    assert flood["handed"] >= PER_RECV * rep.cycles, (flood["handed"], rep.cycles)
    # the mock's word: every attitude sample it sent in lockstep until the hand-over was
    # answered, none timed out
    assert misses == 0
    assert answers >= rep.cycles
    # and the cycles, by the mock's own timestamps, came at the loop's rate: lockstep answers
    # every sample, one law cycle each, 1/RATE_HZ apart, over the 5 s transfer and the 4 s
    # route: 450 (one fewer where the end falls on a sample); the flight's end is its clock's,
    # so a loop that skipped samples has fewer. The longest gap: one period exactly; a sample
    # skipped makes it two, 1.5 is between
    c = read_flight_log(tmp_path / "flight.npz").columns
    t = c["t_s"][c["action"] == 0]
    assert t.size >= (FlightConfig().takeoff_s + 4.0) * RATE_HZ - 1, t.size
    assert float(np.max(np.diff(t))) <= 1.5 / RATE_HZ, np.max(np.diff(t))
