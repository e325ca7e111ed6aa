"""One autopilot per link (issue 10, item 2): a second autopilot on our port is reported once
and counted, never followed; ``--target-system`` picks which one we fly. Loopback sockets and
scripted autopilots; what each one receives and what the bridge's telemetry holds are the
truth. Every wait has a deadline."""

from __future__ import annotations

import logging

import pytest
from pymavlink.dialects.v20 import common as mavlink

from tests.unit.test_link_pinning import PX4_OFFBOARD_MODE, PX4_POSCTL_MODE, Peer, _spin_until_read
from vt_offboard.mavlink.link import Link, UdpIn
from vt_offboard.mavlink.session import Session
from vt_offboard.mavlink.signing import LinkSecurity


def test_a_second_autopilot_is_reported_once_and_not_followed(
    caplog: pytest.LogCaptureFixture,
) -> None:
    ours, other = Peer(1, 1), Peer(2, 1)
    udp = UdpIn("127.0.0.1", 0)
    here = ("127.0.0.1", int(udp.sock.getsockname()[1]))
    s = Session(Link(udp))
    try:
        ours.send(ours.heartbeat(PX4_OFFBOARD_MODE), here)
        assert s.discover(2.0).system_id == 1
        with caplog.at_level(logging.WARNING):
            for k in range(5):
                other.send(other.heartbeat(PX4_POSCTL_MODE), here)
                upside_down = other.mav.attitude_quaternion_encode(1000 + k, 0, 1, 0, 0, 0, 0, 0)
                other.send(upside_down, here)
                ack = other.mav.command_ack_encode(400, mavlink.MAV_RESULT_DENIED)
                other.send(ack, here)
            _spin_until_read(s, ours, other)
            for _ in range(30):  # a COMMAND_ACK ends a pass: what follows it is held for the next
                s.spin(0.001)
        assert s.telem is not None and s.telem.heartbeat is not None
        assert s.telem.heartbeat.custom_mode == PX4_OFFBOARD_MODE
        assert not s.telem.est.has_attitude
        assert 400 not in s.acks, "another system's COMMAND_ACK was taken as ours"
        assert s.link.counters["rx_other_autopilot"] == 5
        warnings = [r for r in caplog.records if "another autopilot" in r.getMessage()]
        assert len(warnings) == 1 and "system 2" in warnings[0].getMessage()
        s.link.send(s.link.mav.heartbeat_encode(18, 8, 0, 0, 4))
        assert ours.received(0.3) and not other.received(0.2)
    finally:
        s.link.close()
        ours.close()
        other.close()


def test_target_system_picks_the_autopilot_whatever_speaks_first() -> None:
    first, wanted = Peer(1, 1), Peer(42, 1)
    udp = UdpIn("127.0.0.1", 0)
    here = ("127.0.0.1", int(udp.sock.getsockname()[1]))
    s = Session(Link(udp), security=LinkSecurity(target_system=42))
    try:
        first.send(first.heartbeat(PX4_POSCTL_MODE), here)
        wanted.send(wanted.heartbeat(PX4_OFFBOARD_MODE), here)
        info = s.discover(2.0)
        assert (info.system_id, info.component_id) == (42, 1)
        assert s.link.counters["rx_other_autopilot"] >= 1
        s.link.send(s.link.mav.heartbeat_encode(18, 8, 0, 0, 4))
        assert wanted.received(0.3) and not first.received(0.2)
    finally:
        s.link.close()
        first.close()
        wanted.close()
