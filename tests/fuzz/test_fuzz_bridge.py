"""Fuzz the bridge while it flies (issue 10, item 3): 100,000 mutated datagrams at its port
from a second socket, and 20,000 from the autopilot's own address, during lockstep flights
against the mock (:mod:`tests.fuzz.mutate` for the mutations).

What must hold, each against something the fuzzer does not touch: the flight completes within
its accuracy target with no fallback cycle (a rejected sample that fed the law would throw it
off: a NaN state, a future time that makes every genuine sample after it stale); the mode and
armed state the bridge sees stay the autopilot's (the mock's truth); every datagram sent
arrived (flow control, counted by the link) and the counters account for the faults: from
another address nothing with the autopilot's ids gets past the link, from the autopilot's
address every faulty sample is refused by the telemetry (counted by kind) and nothing else.
Lockstep: the outcome does not depend on the machine's speed; every wait has a deadline.
"""

from __future__ import annotations

import socket
from collections import Counter
from collections.abc import Callable
from pathlib import Path

import pytest

from sitl_mock.mock import SitlMock
from tests.e2e.attacks import fly_under_attack, still_flying, wait_for
from tests.e2e.conftest import mock_config, replace
from tests.fuzz.mutate import REFUSED_SAMPLES, SAME_ADDRESS_KINDS, datagrams
from vt_offboard.bridge import Bridge, FlyConfig
from vt_offboard.config import build_controller
from vt_offboard.mavlink.link import Link, UdpIn, UdpOut
from vt_offboard.trajectory import paper_trajectory

pytestmark = pytest.mark.e2e
PX4_OFFBOARD = 6 << 16
IN_FLIGHT = 200  # datagrams the fuzzer may have ahead of the bridge (none lost in a buffer)


def _fuzz_flight(
    tmp: Path,
    n: int,
    send: Callable[[bytes], None],
    received: Callable[[], int],
    link: Link,
    mock: SitlMock,
    kinds: tuple[str, ...] | None = None,
) -> tuple[Bridge, object, Counter[str], list[str], set[tuple[int, bool]]]:
    """Fly while ``send`` pushes ``n`` mutated datagrams; ``received()``: how many the bridge
    has taken in so far. The flight lasts until the last datagram was read, then is stopped as
    Ctrl-C stops it (its 600 s are a cap): how fast the fuzzer sends against how fast a lockstep
    flight runs depends on the machine, and the fuzz must not outlast the flight."""
    # 600 s: only a cap (with the lockstep at 10-16x real time 100k datagrams took ~150 s)
    cfg = FlyConfig(connect="unused", arm=True, log_dir=tmp, duration_s=600.0, lockstep=True)
    bridge = Bridge(cfg, build_controller(g=9.80665), paper_trajectory(), link=link)
    sent: Counter[str] = Counter()
    sent["rejected_before"] = 0  # see below: the telemetry's refusals before the fuzzer began
    views: set[tuple[int, bool]] = set()

    def fuzz() -> None:
        def armed_seen() -> bool:  # the autopilot's first HEARTBEAT since it armed
            hb = bridge.session and bridge.session.telem and bridge.session.telem.heartbeat
            return bool(hb and hb.armed)

        wait_for(armed_seen, "the armed HEARTBEAT")
        telem = bridge.session.telem  # type: ignore[union-attr]
        assert telem is not None
        # the start-up may refuse one quaternion (its ATTITUDE came first; telemetry.py)
        before = sum(telem.rejected.values())
        gen = datagrams(n, seed=7, kinds=kinds) if kinds else datagrams(n, seed=7)
        for i, (kind, data) in enumerate(gen):
            if i % 50 == 0:
                still_flying(bridge, f"{i} datagrams")
                wait_for(lambda i=i: received() >= i - IN_FLIGHT, "the bridge to read")
                assert bridge.session is not None and bridge.session.telem is not None
                hb = bridge.session.telem.heartbeat
                if hb is not None:
                    views.add((hb.custom_mode, hb.armed))
            send(data)
            sent[kind] += 1
        wait_for(lambda: received() >= n, "the bridge to read the last")
        sent["rejected_before"] = before

    try:
        rep, failures = fly_under_attack(bridge, fuzz)
    finally:
        link.close()
    return bridge, rep, sent, failures, views


def test_100k_datagrams_from_another_socket_while_flying(tmp_path: Path) -> None:
    n = 100_000
    with SitlMock(mock_config(2.0)) as mock:
        host, port = mock.address
        link = Link(UdpOut(host, port))
        bridge_addr = link.transport.sock.getsockname()  # type: ignore[attr-defined]
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            bridge, rep, sent, failures, views = _fuzz_flight(
                tmp_path,
                n,
                lambda d: sock.sendto(d, bridge_addr) and None,
                lambda: link.counters["rx_from_others"],
                link,
                mock,
            )
        finally:
            sock.close()
        mock_crashes = mock.endpoint.counters["crashes"]
    assert not failures, failures
    assert sum(sent.values()) - sent["rejected_before"] == n
    c = rep.link_counters  # type: ignore[attr-defined]
    assert c["rx_from_others"] == n, "a datagram was lost: the accounting below would not hold"
    telem = bridge.session.telem  # type: ignore[union-attr]
    assert telem is not None
    # nothing the fuzzer sent with the autopilot's ids got past the link; the rest is another
    # system's and was counted as such; the samples the law used are all the autopilot's
    assert c["rx_foreign_addr"] >= sent["spoofed_heartbeat_autopilot_ids"]
    assert c["rx_other_autopilot"] >= sent["spoofed_heartbeat_other_sysid"]
    assert telem.foreign >= sent["spoofed_heartbeat_other_sysid"]
    assert c["rx_bad"] > sent["bit_flips"] // 2 and c["rx_truncated"] >= sent["truncated_v2"] // 2
    assert sum(telem.rejected.values()) == sent["rejected_before"], telem.rejected
    assert views == {(PX4_OFFBOARD, True)}
    assert rep.outcome == "interrupted", rep.reason  # type: ignore[attr-defined]
    assert rep.fallback_cycles == 0 and rep.rms_error_m < 0.03  # type: ignore[attr-defined]
    assert mock_crashes == 0


def test_20k_faulty_datagrams_from_the_autopilots_own_address(tmp_path: Path) -> None:
    """The fuzzer sends through the mock's own socket (the address the bridge is pinned to):
    only frames faulty by construction (see :data:`SAME_ADDRESS_KINDS`)."""
    n = 20_000
    udp = UdpIn("127.0.0.1", 0)
    link = Link(udp)
    here = ("127.0.0.1", int(udp.sock.getsockname()[1]))
    with SitlMock(replace(mock_config(2.0), target=here)) as mock:
        msock, mcounters = mock.endpoint.link.sock, mock.endpoint.link.counters

        def received() -> int:
            """The fuzzer's datagrams the bridge has read (at most: the mock's own in flight
            make it smaller): all it read, less all the mock sent (which does not count ours)."""
            return link.counters["rx_datagrams"] - mcounters["tx"]

        bridge, rep, sent, failures, views = _fuzz_flight(
            tmp_path,
            n,
            lambda d: msock.sendto(d, here) and None,
            received,
            link,
            mock,
            SAME_ADDRESS_KINDS,
        )
        mock_crashes = mock.endpoint.counters["crashes"]
    assert not failures, failures
    assert sum(sent.values()) - sent["rejected_before"] == n
    telem = bridge.session.telem  # type: ignore[union-attr]
    assert telem is not None
    refused = sum(telem.rejected.values()) - sent["rejected_before"]
    # every faulty sample with the autopilot's ids refused by the telemetry (and counted)...
    assert refused == sum(sent[k] for k in REFUSED_SAMPLES), telem.rejected
    assert telem.rejected["ATTITUDE_QUATERNION"] > sent["non_unit_quaternion"]
    # ... none of them fed the law: no fallback, the route flown as without the fuzzer
    assert views == {(PX4_OFFBOARD, True)}
    assert rep.outcome == "interrupted", rep.reason  # type: ignore[attr-defined]
    assert rep.fallback_cycles == 0 and rep.rms_error_m < 0.03  # type: ignore[attr-defined]
    assert rep.link_counters["rx_truncated"] >= sent["truncated_v2"]  # type: ignore[attr-defined]
    assert mock_crashes == 0
