"""A datagram flood cannot starve the control cycle: a UDP receive takes at most
``MAX_DATAGRAMS_PER_RECV`` datagrams off the socket, a session's pass dispatches at most
``MAX_PASS_MESSAGES`` messages before its hook (the cycle) runs, and what is left waits, in
order, for the next pass: no sample is dropped."""

from __future__ import annotations

import socket
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from vt_offboard.mavlink import link as link_mod
from vt_offboard.mavlink.link import Address, Link, UdpIn
from vt_offboard.mavlink.session import MAX_PASS_MESSAGES, Session
from vt_offboard.mavlink.telemetry import Telemetry

AUTOPILOT, FLOODER = 1, 99


def test_a_udp_receive_takes_at_most_its_share_and_leaves_the_rest_in_order() -> None:
    cap = link_mod.MAX_DATAGRAMS_PER_RECV
    n = 2 * cap + 88
    rx = UdpIn("127.0.0.1", 0)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        addr = rx.sock.getsockname()
        for k in range(n):  # loopback: each is in rx's buffer when sendto returns
            tx.sendto(k.to_bytes(4, "little"), addr)
        sizes, got = [], []
        for _ in range(5):  # a deadline in reads: 3 are needed
            batch = rx.recv_datagrams(0.0)
            sizes.append(len(batch))
            got += [int.from_bytes(d, "little") for d, _ in batch]
    finally:
        tx.close()
        rx.close()
    assert sizes == [cap, cap, 88, 0, 0], sizes
    assert got == list(range(n))  # every datagram, in the order sent


class _Flood(UdpIn):
    """A UDP transport without a socket whose every receive holds ``per_recv`` datagrams of
    another system's (a flood that never ends) and, every ``sample_every``-th receive, the
    autopilot's next attitude sample."""

    def __init__(self, per_recv: int, sample_every: int) -> None:
        self.peer: Address | None = ("127.0.0.1", 14580)
        self.pinned: Address | None = None
        self.per_recv, self.sample_every = per_recv, sample_every
        self.flooding = True
        self.receives = 0
        self.samples_ms: list[int] = []  # the samples handed out
        junk = mavlink.MAVLink(None, srcSystem=FLOODER, srcComponent=1)
        self._junk = junk.named_value_float_encode(0, b"flood", 1.0).pack(junk)
        self._ap = mavlink.MAVLink(None, srcSystem=AUTOPILOT, srcComponent=1)

    def send(self, data: bytes) -> None:
        pass

    def recv_datagrams(self, timeout_s: float) -> list[tuple[bytes, Address]]:  # noqa: ARG002
        self.receives += 1
        if self.receives > 100_000:
            raise AssertionError("a pass never ended: the flood starved the cycle")
        out: list[tuple[bytes, Address]] = []
        if self.flooding:
            out = [(self._junk, ("127.0.0.1", 9999))] * self.per_recv
        if self.receives % self.sample_every == 0:
            t_ms = 20 * (len(self.samples_ms) + 1)
            self.samples_ms.append(t_ms)
            q = self._ap.attitude_quaternion_encode(t_ms, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
            out.append((q.pack(self._ap), ("127.0.0.1", 14580)))
            self._ap.seq = (self._ap.seq + 1) % 256  # as MAVLink.send numbers its frames
        return out

    def close(self) -> None:
        pass


def test_a_flood_ends_every_pass_within_its_budget_and_loses_no_sample() -> None:
    flood = _Flood(per_recv=100, sample_every=7)
    link = Link(flood, system_id=245)
    s = Session(link)
    s.telem = Telemetry(AUTOPILOT, 1)
    seen_ms: list[int] = []
    passes: list[int] = []  # messages dispatched, pass by pass
    dispatched = {"n": 0}
    real_dispatch = s._dispatch

    def counting(m: Any, wall: float) -> bool:
        dispatched["n"] += 1
        return real_dispatch(m, wall)

    s._dispatch = counting  # type: ignore[method-assign]

    def on_pass(new_att: bool, _recv_wall: float, _wall: float) -> None:
        passes.append(dispatched["n"])
        dispatched["n"] = 0
        if new_att:
            assert s.telem is not None
            seen_ms.append(round(s.telem.est.t_att_s * 1000))

    s.on_pass = on_pass
    for _ in range(200):
        s.spin(0.0)  # each must return: the cycle runs once a pass
    assert len(passes) == 200
    assert max(passes) == MAX_PASS_MESSAGES, max(passes)  # the budget, never more
    assert link.counters["rx_pass_budget"] == 200  # the flood cut every pass short
    handed = flood.samples_ms[:]
    assert len(handed) >= 20, handed  # the samples kept arriving through the flood
    # the flood stops: the held rest drains, every sample handed out is dispatched, in order
    flood.flooding = False
    for _ in range(2 * flood.sample_every):
        s.spin(0.0)
    assert s.telem.rx_seen == len(flood.samples_ms)  # each sample dispatched once
    assert s.telem.rx_lost == 0  # and none skipped
    assert seen_ms == sorted(seen_ms) and seen_ms[-1] == flood.samples_ms[-1]
    assert s.telem.foreign + s.telem.rx_seen == sum(passes)  # the flood was dispatched too


def test_normal_traffic_is_dispatched_in_one_pass(monkeypatch: Any) -> None:
    """Below the budget nothing changes: a pass dispatches all that came."""
    flood = _Flood(per_recv=MAX_PASS_MESSAGES // 4, sample_every=1)
    link = Link(flood, system_id=245)
    s = Session(link)
    s.telem = Telemetry(AUTOPILOT, 1)
    calls = {"n": 0}
    real = link.recv

    def one_batch(timeout_s: float) -> list[Any]:
        calls["n"] += 1
        return real(timeout_s) if calls["n"] == 1 else []

    monkeypatch.setattr(link, "recv", one_batch)
    assert s.spin(0.0)  # the sample, behind a quarter budget of others
    assert s.telem.foreign == MAX_PASS_MESSAGES // 4
    assert link.counters["rx_pass_budget"] == 0
