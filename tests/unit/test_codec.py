"""The bridge's MAVLink 2 codec against pymavlink, the independent implementation it must match.

Every message class of the common dialect, with random field values (arrays, char arrays,
int8/uint64 arrays, extensions, zeros that MAVLink 2 truncates, NaN): pymavlink packs, and
the fast decoder must give what pymavlink's parser gives (class, every attribute, header,
msgbuf); the fast encoder must give pymavlink's bytes and leave the message as ``pack`` leaves
it. A fuzz of mutated datagrams through :meth:`Link.recv` checks the fast path against the
pymavlink-only path (``fast_codec=False``): same messages, same counters.
"""

from __future__ import annotations

import math
import random
import struct
from collections import Counter, deque
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink

import vt_offboard.mavlink.link as link_module
from vt_offboard.mavlink.codec import crc_mcrf4xx, decode_datagram, encode
from vt_offboard.mavlink.link import Address, Link, UdpIn
from vt_offboard.mavlink.signing import Verifier, timestamp_now

CLASSES = sorted(mavlink.mavlink_map.values(), key=lambda c: c.id)
KEY = bytes(range(1, 33))

_INT_RANGES = {
    "uint8_t": (0, 2**8 - 1),
    "int8_t": (-(2**7), 2**7 - 1),
    "uint16_t": (0, 2**16 - 1),
    "int16_t": (-(2**15), 2**15 - 1),
    "uint32_t": (0, 2**32 - 1),
    "int32_t": (-(2**31), 2**31 - 1),
    "uint64_t": (0, 2**64 - 1),
    "int64_t": (-(2**63), 2**63 - 1),
}


def _scalar(kind: str, rng: random.Random) -> Any:
    """A random value of a MAVLink type; often zero, so payload truncation is exercised."""
    if rng.random() < 0.3:
        return 0.0 if kind in ("float", "double") else 0
    if kind == "float":
        if rng.random() < 0.05:
            return math.nan
        return struct.unpack("<f", struct.pack("<f", rng.uniform(-1e6, 1e6)))[0]
    if kind == "double":
        return rng.uniform(-1e12, 1e12)
    lo, hi = _INT_RANGES[kind]
    return rng.randint(lo, hi)


def _random_message(cls: Any, rng: random.Random) -> Any:
    """An instance of ``cls`` with random fields (constructor order: ``fieldnames``)."""
    sizes = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
    args: list[Any] = []
    for name, kind in zip(cls.fieldnames, cls.fieldtypes, strict=True):
        n = sizes[name]
        if kind == "char":
            k = rng.randint(0, n)
            args.append(bytes(rng.choice(b"abcXYZ_019 \x00\xff") for _ in range(k)))
        elif n > 0:
            args.append([_scalar(kind, rng) for _ in range(n)])
        else:
            args.append(_scalar(kind, rng))
    return cls(*args)


def _same(a: Any, b: Any) -> bool:
    """Equal, with NaN equal to NaN (a float field may be NaN)."""
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return type(a) is type(b) and bool(a == b)


def _assert_same_message(got: Any, want: Any) -> None:
    """The same class and every attribute equal (header compared field by field)."""
    assert type(got) is type(want)
    g, w = dict(vars(got)), dict(vars(want))
    assert vars(g.pop("_header")) == vars(w.pop("_header"))
    assert g.keys() == w.keys()
    for k, v in w.items():
        assert _same(g[k], v), (want.get_type(), k, g[k], v)


def _pymavlink_parse(data: bytes) -> list[Any]:
    p = mavlink.MAVLink(None)
    p.robust_parsing = True
    return p.parse_buffer(data) or []


def _sender(seq: int = 0, signed: bool = False, ts: int = 1_000_000) -> Any:
    mav = mavlink.MAVLink(None, srcSystem=random.randint(1, 255), srcComponent=7)
    mav.seq = seq
    if signed:
        mav.signing.secret_key = KEY
        mav.signing.link_id = 3
        mav.signing.timestamp = ts
        mav.signing.sign_outgoing = True
    return mav


def test_the_crc_is_mcrf4xx() -> None:
    # the CRC catalogue's check value of CRC-16/MCRF4XX: "123456789" -> 0x6F91
    assert crc_mcrf4xx(b"123456789") == 0x6F91


@pytest.mark.parametrize("signed", [False, True])
def test_every_common_message_decodes_as_pymavlinks_parser_decodes_it(signed: bool) -> None:
    rng = random.Random(11 + signed)
    for cls in CLASSES:
        for _ in range(4):
            mav = _sender(rng.randint(0, 255), signed)
            frame = bytes(_random_message(cls, rng).pack(mav))
            (want,) = _pymavlink_parse(frame)
            assert want.get_type() == cls.msgname
            got = decode_datagram(frame)
            assert got is not None, cls.msgname
            _assert_same_message(got[0], want)
            assert got[0].get_msgbuf() == frame


def test_several_frames_in_one_datagram_decode_in_order() -> None:
    rng = random.Random(5)
    for _ in range(200):
        mav = _sender(rng.randint(0, 255), rng.random() < 0.5)
        frames = [
            bytes(_random_message(rng.choice(CLASSES), rng).pack(mav))
            for _ in range(rng.randint(2, 6))
        ]
        data = b"".join(frames)
        want = _pymavlink_parse(data)
        got = decode_datagram(data)
        assert got is not None
        assert len(got) == len(want) == len(frames)
        for g, w in zip(got, want, strict=True):
            _assert_same_message(g, w)


def _mavlink1_frame(rng: random.Random) -> bytes:
    mav = _sender()
    msg = mav.heartbeat_encode(2, 12, 0, 0, 4)
    return bytes(msg.pack(mav, force_mavlink1=True))


def test_what_is_not_only_whole_good_frames_is_not_decoded_fast() -> None:
    rng = random.Random(3)
    mav = _sender()
    good = bytes(mav.attitude_quaternion_encode(1, 1, 0, 0, 0, 0.1, 0.2, 0.3).pack(mav))
    unknown = bytearray(good)
    unknown[7:10] = (0xFE, 0xFF, 0x00)  # a message id not in the dialect
    bad_flags = bytearray(good)
    bad_flags[2] = 0x02
    refused = [
        b"",
        good[:-1],
        good + good[:5],
        good + b"\x00",
        b"\x00" + good,
        bytes(good[:-1]) + bytes([good[-1] ^ 1]),  # CRC
        bytes(unknown),
        bytes(bad_flags),
        _mavlink1_frame(rng),
        good + _mavlink1_frame(rng),
    ]
    for data in refused:
        assert decode_datagram(data) is None, data.hex()
    assert decode_datagram(good) is not None


def _assert_same_frame_and_state(cls: Any, rng: random.Random, seq: int, signed: bool) -> None:
    state = rng.getstate()
    ref_msg = _random_message(cls, rng)
    rng.setstate(state)
    our_msg = _random_message(cls, rng)
    ts = rng.randint(0, 2**40)
    ref, ours = _sender(seq, signed, ts), _sender(seq, signed, ts)
    ours.srcSystem = ref.srcSystem
    want = ref_msg.pack(ref)
    got = encode(our_msg, ours)
    assert got == want, cls.msgname
    _assert_same_message(our_msg, ref_msg)  # header, payload, crc, msgbuf as pack sets them
    assert ours.signing.timestamp == ref.signing.timestamp
    assert ours.seq == ref.seq == seq


@pytest.mark.parametrize("signed", [False, True])
def test_every_common_message_encodes_as_pymavlinks_pack(signed: bool) -> None:
    rng = random.Random(23 + signed)
    for cls in CLASSES:
        for _ in range(4):
            _assert_same_frame_and_state(cls, rng, rng.randint(0, 255), signed)


class _Datagrams(UdpIn):
    """A UDP transport without a socket: ``recv_datagrams`` hands out what the test queued."""

    def __init__(self) -> None:
        self.peer: Address | None = ("127.0.0.1", 14580)
        self.pinned: Address | None = None
        self.queue: deque[tuple[bytes, Address]] = deque()
        self.sent: list[bytes] = []

    def send(self, data: bytes) -> None:
        self.sent.append(bytes(data))

    def recv_datagrams(self, timeout_s: float) -> list[tuple[bytes, Address]]:  # noqa: ARG002
        out = list(self.queue)
        self.queue.clear()
        return out

    def close(self) -> None:
        pass


def test_link_send_numbers_each_frame_and_wraps_at_256() -> None:
    rng = random.Random(8)
    link = Link(_Datagrams(), system_id=245, component_id=191)
    ref = mavlink.MAVLink(None, srcSystem=245, srcComponent=191)
    transport = link.transport
    assert isinstance(transport, _Datagrams)
    for k in range(300):
        args = (k, 1, 1, 7, [1.0, 0.0, rng.random(), 0.0], 0.0, rng.random(), 0.0, rng.random())
        assert link.send(link.mav.set_attitude_target_encode(*args))
        want = ref.set_attitude_target_encode(*args).pack(ref)
        ref.seq = (ref.seq + 1) % 256  # as pymavlink's MAVLink.send advances it
        assert transport.sent[-1] == want
        assert transport.sent[-1][4] == (k % 256)
    assert link.counters["tx"] == 300


def test_link_send_signed_is_what_pymavlinks_verifier_accepts() -> None:
    link = Link(_Datagrams(), signing_key=KEY, link_id=2)
    transport = link.transport
    assert isinstance(transport, _Datagrams)
    rx = mavlink.MAVLink(None)
    rx.signing.secret_key = KEY
    for k in range(5):
        assert link.send(link.mav.heartbeat_encode(18, 8, 0, 0, 4))
        (m,) = rx.parse_buffer(transport.sent[-1]) or []
        assert m.get_type() == "HEARTBEAT" and m.get_signed() and m.get_link_id() == 2
        assert m.get_seq() == k


def _mutate(rng: random.Random, pool: list[bytes]) -> bytes:
    """A real datagram, a concatenation of them, or one of them with a random fault."""
    d = bytearray(rng.choice(pool))
    kind = rng.randrange(9)
    if kind == 0:
        return bytes(d)
    if kind == 1:
        return bytes(d) + rng.choice(pool)
    if kind == 2 and d:
        d[rng.randrange(len(d))] ^= 1 << rng.randrange(8)
    elif kind == 3 and d:
        del d[rng.randrange(len(d)) :]
    elif kind == 4:
        d.insert(rng.randrange(len(d) + 1), rng.randrange(256))
    elif kind == 5:
        return bytes(rng.randrange(256) for _ in range(rng.randint(0, 40)))
    elif kind == 6:
        return _mavlink1_frame(rng) + (bytes(d) if rng.random() < 0.5 else b"")
    elif kind == 7 and d:
        d[1] = rng.randrange(256)  # the length byte
    elif kind == 8:
        return bytes(d) + bytes(d[: rng.randint(0, len(d))])
    return bytes(d)


def _pool(rng: random.Random, signed: bool) -> list[bytes]:
    ap = _sender(0, signed, ts=timestamp_now())
    ap.srcSystem = 1
    out = []
    for k in range(60):
        msg = (
            _random_message(rng.choice(CLASSES), rng)
            if k % 10
            else ap.heartbeat_encode(2, 12, 0, 0, 4)
        )
        out.append(bytes(msg.pack(ap)))
        ap.seq = (ap.seq + 1) % 256
    return out


@pytest.mark.parametrize("signed", [False, True])
def test_fuzzed_datagrams_give_the_same_messages_and_counters_as_pymavlink(
    signed: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    fast_calls: Counter[bool] = Counter()  # how many datagrams the fast path took (True)

    def counted(data: bytes) -> list[Any] | None:
        got = decode_datagram(data)
        fast_calls[got is not None] += 1
        return got

    monkeypatch.setattr(link_module, "decode_datagram", counted)
    rng = random.Random(99 + signed)
    pool = _pool(rng, signed)
    links = []
    for fast in (True, False):
        link = Link(_Datagrams(), fast_codec=fast)
        if signed:
            link.verifier = Verifier(KEY)
            link.verify = True
        links.append(link)
    fast_link, ref_link = links
    senders: list[Address] = [("127.0.0.1", 14580), ("10.0.0.9", 5000)]
    # one genuine HEARTBEAT first (its own signing stream, link id 4), so both can pin
    hb_mav = _sender(0, signed, ts=timestamp_now())
    hb_mav.srcSystem, hb_mav.signing.link_id = 1, 4
    hb = bytes(hb_mav.heartbeat_encode(2, 12, 0, 0, 4).pack(hb_mav))
    for link in links:
        assert isinstance(link.transport, _Datagrams)
        link.transport.queue.append((hb, senders[0]))
        assert [m.get_type() for m in link.recv(0.0)] == ["HEARTBEAT"]
    for k in range(4000):
        if k == 2000:  # pin to where the autopilot's last HEARTBEAT came from
            assert [link.pin(1, 7) for link in links] == [True, True]
            assert fast_link.transport.pinned == ref_link.transport.pinned
        batch = [(_mutate(rng, pool), rng.choice(senders)) for _ in range(rng.randint(1, 4))]
        results = []
        for link in links:
            assert isinstance(link.transport, _Datagrams)
            link.transport.queue.extend(batch)
            results.append(link.recv(0.0))
        got, want = results
        assert len(got) == len(want)
        for g, w in zip(got, want, strict=True):
            _assert_same_message(g, w)
        assert fast_link.counters == ref_link.counters
        assert fast_link.last_error == ref_link.last_error
    counts = ref_link.counters
    # both paths were taken by the fast link, and only by it
    assert fast_calls[True] > 1000 and fast_calls[False] > 1000, fast_calls
    assert fast_calls.total() == counts["rx_datagrams"]
    # the fuzz reached every kind of fault, and good messages too
    for key in ("rx", "rx_bad", "rx_truncated", "rx_unknown", "rx_from_others"):
        assert counts[key] > 0, (key, counts)
    if signed:  # a reused frame is a replay: few pass, so none from the other address
        assert counts["rx_replayed"] > 0 and counts["rx_signed"] > 0
    else:
        assert counts["rx_foreign_addr"] > 0
