"""Fuzz the mock's port (issue 10, item 3): 100,000 mutated datagrams while it flies the bridge
(signed, lockstep), and 100,000 at an idle unsigned mock whose handlers then see well-formed
commands with corrupted fields. The mock must not crash, must account for every datagram, and
(signed) nothing the fuzzer sent may reach a handler: its mode, armed state and parameters and
the flight are as without the fuzzer. Every wait has a deadline."""

from __future__ import annotations

import socket
import time
from collections import Counter
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.mock import SitlMock
from sitl_mock.modes import Behaviour
from tests.e2e.attacks import fly_under_attack, still_flying, wait_for
from tests.e2e.conftest import mock_config
from tests.fuzz.mutate import command_frames, datagrams
from vt_offboard.bridge import Bridge, FlyConfig
from vt_offboard.config import build_controller
from vt_offboard.mavlink.link import Link, UdpOut
from vt_offboard.mavlink.signing import LinkSecurity
from vt_offboard.trajectory import paper_trajectory

pytestmark = pytest.mark.e2e
KEY = bytes(range(3, 35))
N = 100_000
IN_FLIGHT = 200


def _bank() -> list[bytes]:
    """Commands, unsigned and signed with the key (mutations of the signed ones fail their
    CRC or their signature) and signed with another key."""
    plain = mavlink.MAVLink(None, srcSystem=245, srcComponent=191)
    signed = mavlink.MAVLink(None, srcSystem=245, srcComponent=191)
    signed.signing.secret_key, signed.signing.sign_outgoing = KEY, True
    other = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    other.signing.secret_key, other.signing.sign_outgoing = KEY[::-1], True
    return command_frames(plain) + command_frames(signed) + command_frames(other)


def test_100k_datagrams_at_a_signing_mock_while_it_flies(tmp_path: Path) -> None:
    with SitlMock(mock_config(2.0, signing_key=KEY)) as mock:
        host, port = mock.address
        mlink = mock.endpoint.link
        # the mock's default buffer (its kernel's default) may hold fewer than IN_FLIGHT
        mlink.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        link = Link(UdpOut(host, port), signing_key=KEY)
        cfg = FlyConfig(
            connect="unused",
            arm=True,
            log_dir=tmp_path,
            # a cap: the flight is stopped (as Ctrl-C stops it) once the fuzzer's last datagram
            # was read, since how fast the fuzzer sends against how fast a lockstep flight
            # runs depends on the machine, and the fuzz must not outlast the flight (with the
            # lockstep at 10-16x real time the fuzz took ~150 s of the flight: 120 s was short)
            duration_s=600.0,
            lockstep=True,
            security=LinkSecurity(signing_key=KEY),
            # the mock, the bridge and the fuzzer share one process (and its GIL) here: on a
            # loaded machine the mock's samples may pause for over a second of wall time, which
            # a lockstep bridge reads as its clock running on (telemetry.ClockModel); this test
            # is about the mock, not the bridge's link-loss timing (tests/e2e/test_bridge_faults)
            heartbeat_timeout_s=10.0,
        )
        bridge = Bridge(cfg, build_controller(g=9.80665), paper_trajectory(), link=link)
        with mock.lock:
            loss_t = mock.autopilot.params["COM_OF_LOSS_T"]
        sent: Counter[str] = Counter()
        seen: set[tuple[Behaviour, bool]] = set()
        received0: list[Counter[str]] = []

        def fuzzed() -> int:  # the fuzzer's datagrams the mock has read
            return mlink.counters["rx_packets"] - link.counters["tx"]

        def fuzz() -> None:
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            try:
                wait_for(lambda: mock.autopilot.armed, "arming")
                received0.append(Counter(mock.endpoint.received))
                base = fuzzed()
                for i, (kind, data) in enumerate(datagrams(N, seed=11, bank=_bank())):
                    if i % 50 == 0:
                        still_flying(bridge, f"{i} datagrams")
                        wait_for(lambda i=i: fuzzed() - base >= i - IN_FLIGHT, "the mock to read")
                        with mock.lock:
                            seen.add((mock.autopilot.mode.behaviour, mock.autopilot.armed))
                    sock.sendto(data, (host, port))
                    sent[kind] += 1
                wait_for(lambda: fuzzed() - base >= N, "the mock to read the last")
                received0.append(Counter(mock.endpoint.received))
            finally:
                sock.close()

        try:
            rep, failures = fly_under_attack(bridge, fuzz)
        finally:
            link.close()
        c = Counter(mlink.counters)
        with mock.lock:
            loss_t_after = mock.autopilot.params["COM_OF_LOSS_T"]
        crashes = mock.endpoint.counters["crashes"]
    assert not failures, failures
    assert sum(sent.values()) == N
    assert crashes == 0
    # what the handlers received while the fuzzer ran: only the bridge's (setpoints, heartbeats)
    during = received0[1] - received0[0]
    assert set(during) <= {"SET_ATTITUDE_TARGET", "HEARTBEAT"}, during
    refused = c["rx_unsigned"] + c["rx_bad_signature"] + c["rx_replayed"]
    assert refused + c["rx_bad"] + c["rx_unknown"] + c["rx_truncated"] >= N
    # bit flips in a signature (the CRC does not cover it) are badly signed, the rest unsigned
    assert c["rx_unsigned"] > N // 10 and c["rx_bad_signature"] > 100 and c["rx_bad"] > 0
    assert seen == {(Behaviour.OFFBOARD, True)}
    assert loss_t_after == loss_t
    assert rep.outcome == "interrupted", rep.reason
    assert rep.fallback_cycles == 0 and rep.rms_error_m < 0.03


def test_100k_datagrams_at_an_idle_unsigned_mock(tmp_path: Path) -> None:
    """Unsigned, the corrupted commands reach the handlers: none may crash the mock, which then
    still answers a parameter read."""
    with SitlMock(mock_config(2.0)) as mock:
        mlink = mock.endpoint.link
        mlink.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1", 0))
        sock.settimeout(0.05)
        plain = mavlink.MAVLink(None, srcSystem=245, srcComponent=191)
        try:
            for i, (_kind, data) in enumerate(datagrams(N, seed=5, bank=command_frames(plain))):
                if i % 50 == 0:
                    wait_for(lambda i=i: mlink.counters["rx_packets"] >= i - IN_FLIGHT, "the mock")
                sock.sendto(data, mock.address)
            wait_for(lambda: mlink.counters["rx_packets"] >= N, "the mock to read the last")
            crashes = mock.endpoint.counters["crashes"]
            handled = sum(mock.endpoint.received.values())
            req = plain.param_request_read_encode(1, 1, b"MPC_THR_HOVER", -1).pack(plain)
            rx = mavlink.MAVLink(None)
            names: list[str] = []
            end = time.monotonic() + 10.0
            while "MPC_THR_HOVER" not in names:
                assert time.monotonic() < end, "the mock no longer answers"
                sock.sendto(req, mock.address)
                # the mock streams to this socket too (a well-formed frame made it a peer): read
                # until the answer, a quiet 50 ms or half a second, never on and on
                stop = time.monotonic() + 0.5
                try:
                    while "MPC_THR_HOVER" not in names and time.monotonic() < stop:
                        got = rx.parse_buffer(sock.recv(65535)) or []
                        names += [m.param_id for m in got if m.get_type() == "PARAM_VALUE"]
                except TimeoutError:
                    pass
        finally:
            sock.close()
        c = mlink.counters
    assert crashes == 0
    assert handled > N // 10, "the corrupted commands should have reached the handlers"
    assert c["rx_bad"] > 0 and c["rx_truncated"] > 0
