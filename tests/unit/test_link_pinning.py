"""``udpin``: once the autopilot's HEARTBEAT is parsed, the link is pinned to it (system id,
component id, address). Another sender (a second ground station, a stray tool, a spoofer) must
not re-aim our setpoints at itself, nor change the estimate or the mode we see.

Loopback sockets only (no mock): a scripted autopilot socket and a rogue socket; what each of
them receives is the truth. Every wait has a deadline; every socket is closed by its test.
"""

from __future__ import annotations

import os
import select
import socket
import time
from collections.abc import Iterator
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink

from vt_offboard.mavlink.link import Link, UdpIn, UdpOut
from vt_offboard.mavlink.session import Session

PX4_OFFBOARD_MODE = 6 << 16
PX4_POSCTL_MODE = 3 << 16


class Peer:
    """A UDP socket speaking MAVLink as (system, component)."""

    def __init__(self, system_id: int, component_id: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self.sent_bytes = 0

    def send(self, msg: Any, to: tuple[str, int]) -> None:
        data = msg.pack(self.mav)
        self.sent_bytes += len(data)
        self.sock.sendto(data, to)

    def send_raw(self, data: bytes, to: tuple[str, int]) -> None:
        self.sent_bytes += len(data)
        self.sock.sendto(data, to)

    def heartbeat(self, custom_mode: int) -> Any:
        return self.mav.heartbeat_encode(
            mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 129, custom_mode, 4
        )

    def received(self, wait_s: float) -> list[Any]:
        """Every MAVLink message that arrives within ``wait_s``."""
        rx = mavlink.MAVLink(None)
        out: list[Any] = []
        end = time.monotonic() + wait_s
        while (left := end - time.monotonic()) > 0:
            r, _, _ = select.select([self.sock], [], [], left)
            if r:
                out.extend(rx.parse_buffer(self.sock.recv(65535)) or [])
        return out

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def peers() -> Iterator[tuple[Peer, Peer]]:
    autopilot, rogue = Peer(1, 1), Peer(1, 1)  # the rogue claims the autopilot's ids
    try:
        yield autopilot, rogue
    finally:
        autopilot.close()
        rogue.close()


def _spin_until_read(s: Session, *senders: Peer, timeout_s: float = 2.0) -> None:
    """Spin until every byte the senders sent has been read by the link (or fail)."""
    want = sum(p.sent_bytes for p in senders)
    end = time.monotonic() + timeout_s
    while s.link.counters["rx_bytes"] < want:
        assert time.monotonic() < end, "the link did not read what was sent"
        s.spin(0.01)


def _discovered(udp: UdpIn, autopilot: Peer) -> tuple[Session, tuple[str, int]]:
    here = ("127.0.0.1", udp.sock.getsockname()[1])
    s = Session(Link(udp))
    autopilot.send(autopilot.heartbeat(PX4_OFFBOARD_MODE), here)
    info = s.discover(2.0)
    assert (info.system_id, info.component_id, info.kind) == (1, 1, "px4")
    return s, here


def test_another_sender_does_not_reaim_our_setpoints(peers: tuple[Peer, Peer]) -> None:
    autopilot, rogue = peers
    s, here = _discovered(UdpIn("127.0.0.1", 0), autopilot)
    try:
        rogue.send_raw(os.urandom(40), here)  # junk
        gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        rogue.send_raw(
            gcs.heartbeat_encode(mavlink.MAV_TYPE_GCS, 8, 0, 0, 0).pack(gcs), here
        )  # a ground station on our port
        _spin_until_read(s, autopilot, rogue)
        s.link.send(s.link.mav.set_attitude_target_encode(1, 1, 1, 128, [1, 0, 0, 0], 0, 0, 0, 0.5))
        kinds_at_autopilot = [m.get_type() for m in autopilot.received(0.3)]
        kinds_at_rogue = [m.get_type() for m in rogue.received(0.3)]
    finally:
        s.link.close()
    assert "SET_ATTITUDE_TARGET" in kinds_at_autopilot
    assert kinds_at_rogue == [], f"the rogue sender got our {kinds_at_rogue}"


def test_a_spoofed_autopilot_changes_neither_the_mode_nor_the_estimate(
    peers: tuple[Peer, Peer],
) -> None:
    autopilot, rogue = peers
    s, here = _discovered(UdpIn("127.0.0.1", 0), autopilot)
    try:
        autopilot.send(autopilot.mav.attitude_quaternion_encode(1000, 1, 0, 0, 0, 0, 0, 0), here)
        _spin_until_read(s, autopilot)
        rogue.send(rogue.heartbeat(PX4_POSCTL_MODE), here)
        upside_down = rogue.mav.attitude_quaternion_encode(1010, 0, 1, 0, 0, 9, 9, 9)
        rogue.send(upside_down, here)
        _spin_until_read(s, autopilot, rogue)
        assert s.telem is not None
        hb = s.telem.heartbeat
        assert hb is not None and hb.custom_mode == PX4_OFFBOARD_MODE, "the rogue set our mode"
        assert list(s.telem.est.q_wxyz) == [1.0, 0.0, 0.0, 0.0], "the rogue set our attitude"
        assert s.telem.est.t_att_s == pytest.approx(1.0)
        assert s.link.counters["rx_foreign_addr"] == 2
        # the real autopilot still gets through
        autopilot.send(autopilot.heartbeat(PX4_POSCTL_MODE), here)
        _spin_until_read(s, autopilot, rogue)
        hb = s.telem.heartbeat
        assert hb is not None and hb.custom_mode == PX4_POSCTL_MODE
    finally:
        s.link.close()


def test_before_the_autopilot_speaks_udpin_answers_whoever_spoke_last(
    peers: tuple[Peer, Peer],
) -> None:
    """pymavlink's udpin behaviour until the HEARTBEAT: PX4 SITL waits to be answered."""
    first, second = peers
    udp = UdpIn("127.0.0.1", 0)
    link = Link(udp)
    here = ("127.0.0.1", udp.sock.getsockname()[1])
    try:
        first.send_raw(b"\xfd", here)
        second.send_raw(b"\xfd", here)
        end = time.monotonic() + 2.0
        while link.counters["rx_bytes"] < 2:
            assert time.monotonic() < end
            link.recv(0.01)
        link.send(link.mav.heartbeat_encode(18, 8, 0, 0, 4))
        assert second.received(0.3) and not first.received(0.1)
    finally:
        link.close()


def test_udpout_keeps_its_target_and_drops_a_spoofed_autopilot(peers: tuple[Peer, Peer]) -> None:
    autopilot, rogue = peers
    host, port = autopilot.sock.getsockname()[:2]
    udp = UdpOut(str(host), int(port))
    here = ("127.0.0.1", udp.sock.getsockname()[1])
    s = Session(Link(udp))
    try:
        autopilot.send(autopilot.heartbeat(PX4_OFFBOARD_MODE), here)
        s.discover(2.0)
        rogue.send(rogue.heartbeat(PX4_POSCTL_MODE), here)
        _spin_until_read(s, autopilot, rogue)
        assert s.telem is not None and s.telem.heartbeat is not None
        assert s.telem.heartbeat.custom_mode == PX4_OFFBOARD_MODE
        assert s.link.counters["rx_foreign_addr"] == 1
        s.link.send(s.link.mav.heartbeat_encode(18, 8, 0, 0, 4))
        assert not rogue.received(0.2)
    finally:
        s.link.close()
