"""The mock's fast decoder of the frames a controller sends every cycle
(:class:`sitl_mock.link.FastDecoder`) against pymavlink's parser, the independent reference:
the same message object for well-formed frames (random fields, signed or not, truncated
payloads), nothing (so pymavlink's parser reads it) for whatever pymavlink does not read as
exactly one good message, and a :class:`Link` counting a fuzz of malformed datagrams exactly as
a link on pymavlink's parser alone does.
"""

from __future__ import annotations

import random
import select
import socket
import time
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.link import FAST_KINDS, FastDecoder, Link

M = mavlink
KEY = bytes(range(32))


def _codec(rng: random.Random, signed: bool) -> Any:
    tx = M.MAVLink(None, srcSystem=rng.randrange(256), srcComponent=rng.randrange(256))
    tx.seq = rng.randrange(256)
    if signed:
        tx.signing.secret_key, tx.signing.sign_outgoing = KEY, True
        tx.signing.link_id = rng.randrange(256)
        tx.signing.timestamp = rng.randrange(1, 1 << 47)
    return tx


def _f32(rng: random.Random) -> float:
    """A float32 value (some zero, so that MAVLink 2 truncates trailing zero bytes)."""
    return rng.choice([0.0, 0.0, 1.0, -0.5, rng.uniform(-1e3, 1e3), float("nan")])


def _message(rng: random.Random) -> Any:
    if rng.random() < 0.6:
        q = [_f32(rng) for _ in range(4)]
        return M.MAVLink_set_attitude_target_message(
            rng.randrange(1 << 32), rng.randrange(256), rng.randrange(256), rng.randrange(256),
            q, _f32(rng), _f32(rng), _f32(rng), _f32(rng),
        )  # fmt: skip
    return M.MAVLink_heartbeat_message(
        rng.randrange(256), rng.randrange(256), rng.randrange(256), rng.randrange(1 << 32),
        rng.randrange(256), rng.randrange(256),
    )  # fmt: skip


def _reference(data: bytes) -> list[Any]:
    """pymavlink's parse of one datagram, as the mock's link ran it before the fast path."""
    rx = M.MAVLink(None)
    rx.robust_parsing = True
    msgs = rx.parse_buffer(data) or []
    return msgs if not rx.buf_len() else [*msgs, "truncated"]


def _same(a: Any, b: Any) -> None:
    """Every attribute the mock reads, and pymavlink's own view of the message."""
    assert type(a) is type(b)
    assert a.get_type() == b.get_type()
    ad, bd = a.to_dict(), b.to_dict()
    assert ad.keys() == bd.keys()
    for k in ad:  # NaN != NaN: compare the floats' text
        assert repr(ad[k]) == repr(bd[k]), k
    ha, hb = a.get_header(), b.get_header()
    assert vars(ha) == vars(hb)
    assert a.get_msgbuf() == b.get_msgbuf() and isinstance(a.get_msgbuf(), bytearray)
    assert a.get_payload() == b.get_payload()
    assert a.get_crc() == b.get_crc()
    assert a.get_signed() == b.get_signed()
    assert (a.get_srcSystem(), a.get_srcComponent(), a.get_seq()) == (
        b.get_srcSystem(),
        b.get_srcComponent(),
        b.get_seq(),
    )
    assert vars(a).keys() == vars(b).keys()


def test_well_formed_frames_decode_as_pymavlink_decodes_them() -> None:
    rng = random.Random(11)
    fast = FastDecoder(FAST_KINDS)
    for k in range(600):
        tx = _codec(rng, signed=k % 3 == 0)
        data = bytes(_message(rng).pack(tx))
        ref = _reference(data)
        assert len(ref) == 1 and ref[0].get_type() in ("SET_ATTITUDE_TARGET", "HEARTBEAT")
        got = fast.decode(data)
        assert got is not None
        _same(got, ref[0])


def test_all_zero_payload_is_padded_back() -> None:
    # MAVLink 2 keeps one byte of an all-zero payload: the decoder pads the rest
    tx = M.MAVLink(None, srcSystem=1, srcComponent=1)
    data = bytes(M.MAVLink_set_attitude_target_message(0, 0, 0, 0, [0.0] * 4, 0, 0, 0, 0).pack(tx))
    assert data[1] == 1
    got = FastDecoder(FAST_KINDS).decode(data)
    assert got is not None and got.q == [0.0] * 4 and got.thrust == 0.0
    _same(got, _reference(data)[0])


def _mutate(rng: random.Random, frame: bytes) -> bytes:
    b = bytearray(frame)
    k = rng.randrange(10)
    if k == 0:
        b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
    elif k == 1:
        b = b[: rng.randrange(len(b))]
    elif k == 2:
        b += frame
    elif k == 3:
        b += bytes(rng.randrange(256) for _ in range(rng.randrange(1, 4)))
    elif k == 4:
        b[1] = rng.randrange(256)  # length
    elif k == 5:
        b[2] = rng.randrange(256)  # incompatibility flags
    elif k == 6:
        b[0] = rng.choice([0xFE, 0x00, 0x55])  # MAVLink 1 or no magic
    elif k == 7:
        b[7] = rng.randrange(256)  # another message id (its CRC then fails, or unknown)
    elif k == 8:
        b = bytearray(rng.randrange(256) for _ in range(rng.randrange(60)))
    else:
        b = bytearray(b"\xfd") + b
    return bytes(b)


def test_mutated_frames_decode_as_pymavlink_or_go_to_it() -> None:
    """Whatever the fast path decodes, pymavlink reads as exactly that one message; whatever
    pymavlink does not read as exactly one good fast-kind message, the fast path leaves."""
    rng = random.Random(12)
    fast = FastDecoder(FAST_KINDS)
    taken = left = 0
    for k in range(3000):
        tx = _codec(rng, signed=k % 4 == 0)
        data = bytes(_message(rng).pack(tx))
        if k % 5:  # one in five left well-formed, among the mutants
            data = _mutate(rng, data)
        ref = _reference(data)
        good = (
            len(ref) == 1
            and not isinstance(ref[0], str)
            and ref[0].get_type() in ("SET_ATTITUDE_TARGET", "HEARTBEAT")
        )
        got = fast.decode(data)
        if got is None:
            left += 1
            # the one frame the fast path declines while pymavlink reads it alone: none
            assert not good, data.hex()
        else:
            taken += 1
            assert good, data.hex()
            _same(got, ref[0])
    # both branches were exercised: seeded, 617 taken and 2383 left of 3000 (one in five is
    # sent well-formed); the bounds only ask for hundreds of each
    assert taken > 500 and left > 1500


def _pair(key: bytes | None) -> tuple[Link, Link]:
    links = (Link(("127.0.0.1", 0), None, 1, 1, signing_key=key) for _ in range(2))
    fast, ref = links
    ref._fast = FastDecoder(())  # pymavlink's parser only: the link before the fast path
    return fast, ref


def _read_all(link: Link, expected: int) -> list[Any]:
    """Every message of ``expected`` datagrams (a deadline, not a speed check)."""
    out: list[Any] = []
    deadline = time.monotonic() + 10.0
    while link.counters["rx_packets"] < expected:
        assert time.monotonic() < deadline, "datagrams lost on the loopback"
        select.select([link.sock], [], [], 0.1)
        while (got := link.read()) is not None:
            out.extend(got[0])
    return out


def _fuzz_counts(key: bytes | None, seed: int) -> None:
    rng = random.Random(seed)
    fast, ref = _pair(key)
    cli = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        tx = _codec(rng, signed=key is not None)
        if key is not None:
            tx.signing.secret_key = key
            tx.signing.timestamp = int((time.time() - 1420070400) * 100_000)
        old = _codec(rng, signed=True)  # signed with the key, on a stream timestamped long ago
        last = b""
        for k in range(400):
            if k % 5 == 0 and last:
                data = _mutate(rng, last)
            elif k % 17 == 0 and last:
                data = last  # a replay
            elif k % 23 == 0:
                data = bytes(_message(rng).pack(old))
            else:
                msg = _message(rng) if k % 7 else M.MAVLink_timesync_message(0, k)
                data = bytes(msg.pack(tx))
                tx.seq = (tx.seq + 1) % 256
                last = data
            for link in (fast, ref):
                cli.sendto(data, link.address)
            if k % 50 == 49 or k == 399:
                got_fast, got_ref = _read_all(fast, k + 1), _read_all(ref, k + 1)
                assert len(got_fast) == len(got_ref)
                for a, b in zip(got_fast, got_ref, strict=True):
                    _same(a, b)
        assert fast.counters == ref.counters
        assert fast.refused == ref.refused
        for tally in ("total_packets_received", "total_bytes_received", "total_receive_errors"):
            assert getattr(fast._rx, tally) == getattr(ref._rx, tally), tally
        assert fast._rx.signing.sig_count == ref._rx.signing.sig_count
        assert fast.counters["rx_bad"] > 0 and fast.counters["rx_packets"] == 400
        if key is not None:
            assert fast.counters["rx_replayed"] > 0 and fast.counters["rx_bad_signature"] > 0
    finally:
        cli.close()
        fast.close()
        ref.close()


def test_link_counts_malformed_datagrams_as_pymavlink_alone() -> None:
    _fuzz_counts(None, 21)


def test_link_signing_refuses_as_before() -> None:
    _fuzz_counts(KEY, 22)


def test_string_fields_are_refused_at_construction() -> None:
    with pytest.raises(ValueError, match="string"):
        FastDecoder((M.MAVLink_param_set_message,))
