"""One UDP datagram, one parse: a datagram that ends in a frame header (random bytes with a
0xFD or 0xFE in them, a truncated MAVLink 2 frame) must not swallow the next datagram.

pymavlink's parser keeps the unfinished tail of a buffer for its next call; fed datagram after
datagram from one parser, a truncated rogue frame takes the autopilot's next HEARTBEAT or
attitude sample as its payload, and the CRC then drops both. That was the cause of the
intermittent "no HEARTBEAT for 3 s: link lost" under a rogue flood (a lockstep autopilot waits
for the answer to the swallowed sample). Loopback sockets; what the scripted autopilot sent is
the truth; every wait has a deadline.
"""

from __future__ import annotations

import socket
import time
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.link import Link as MockLink
from vt_offboard.mavlink.link import Link, UdpIn

_AP = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)


def _heartbeat() -> bytes:
    return bytes(
        _AP.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 129, 0, 4).pack(
            _AP
        )
    )


def _truncated_v2() -> bytes:
    """A MAVLink 2 ATTITUDE_QUATERNION without its last 5 bytes: its header promises more."""
    full = _AP.attitude_quaternion_encode(1, 1, 0, 0, 0, 0.1, 0.2, 0.3).pack(_AP)
    return bytes(full[:-5])


def _send_all(datagrams: list[bytes], to: tuple[str, int]) -> None:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for d in datagrams:
            sock.sendto(d, to)
    finally:
        sock.close()


def test_a_truncated_datagram_does_not_swallow_the_next_heartbeat() -> None:
    udp = UdpIn("127.0.0.1", 0)
    link = Link(udp)
    here = ("127.0.0.1", int(udp.sock.getsockname()[1]))
    rogue_tails = [_truncated_v2(), b"\x00\x11\xfd\xff\x00", b"\xfe\xff\x01"]  # v2, v2, v1
    try:
        sent = []
        for tail in rogue_tails:
            sent += [tail, _heartbeat()]
        _send_all(sent, here)
        got: list[Any] = []
        end = time.monotonic() + 2.0
        while link.counters["rx_bytes"] < sum(map(len, sent)):
            assert time.monotonic() < end, "the link did not read what was sent"
            got += link.recv(0.05)
    finally:
        link.close()
    kinds = [m.get_type() for m in got]
    assert kinds.count("HEARTBEAT") == 3, kinds
    assert link.counters["rx_truncated"] == 3


def test_the_mock_parses_each_datagram_on_its_own() -> None:
    mock = MockLink(("127.0.0.1", 0), None, 1, 1)
    try:
        _send_all([_truncated_v2(), _heartbeat(), b"\x00\xfd\xf0", _heartbeat()], mock.address)
        kinds: list[str] = []
        end = time.monotonic() + 2.0
        while mock.counters["rx_packets"] < 4:
            assert time.monotonic() < end, "the mock did not read what was sent"
            mock.wait(0.05)
            got = mock.read()
            if got is not None:
                kinds += [m.get_type() for m in got[0]]
    finally:
        mock.close()
    assert kinds.count("HEARTBEAT") == 2, kinds
    assert mock.counters["rx_truncated"] == 2
