"""The bridge's own MAVLink 2 codec for the hot path: whole datagrams in, frames out.

pymavlink's parser feeds a datagram through ``parse_char`` state by state and its ``_pack``
strips zeros in a Python loop; at 100 Hz with ~5 frames per cycle that is a quarter of the
bridge's CPU. This module does the same work at C speed where it can, from pymavlink's own
generated metadata (``unpacker``, ``orders``, ``lengths``, ``array_lengths``, ``crc_extra``,
field names), and gives back pymavlink's own message objects: the same class, field values,
header, ``get_msgbuf()`` and private state as pymavlink's parser (without a signing key) or
its ``pack`` would give.

- :func:`decode_datagram` decodes a datagram made only of whole, well-formed MAVLink 2 frames
  (mavlink.io, "Packet Serialization": magic 0xFD, a 10-byte header, the payload with its
  trailing zeros truncated, CRC-16/MCRF4XX over header (without the magic) and payload plus
  the message's CRC extra; the 13-byte signature when ``incompat_flags`` bit 0 is set). For
  anything else it returns None and the caller gives the whole datagram to pymavlink's
  parser, so malformed input is reported exactly as pymavlink reports it. Signatures are not
  checked here (the link's :class:`~vt_offboard.mavlink.signing.Verifier` does that).
- :func:`encode` packs any message of the dialect into the frame ``msg.pack(mav)`` gives, byte
  for byte, signed as pymavlink's ``sign_packet`` signs when ``mav.signing.sign_outgoing``.
  It does not advance ``mav.seq`` (neither does ``pack``; the link does, per frame sent).

The CRC: CRC-16/MCRF4XX is the reflected CCITT CRC (polynomial 0x1021, initial 0xFFFF, no
final XOR); ``binascii.crc_hqx`` is the non-reflected one, and a reflected CRC is the
bit-reversed non-reflected CRC of the bit-reversed bytes (0xFFFF is its own reversal).
"""

from __future__ import annotations

import binascii
import hashlib
import operator
import struct
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

#: bit reversal of every byte value: a ``bytes.translate`` table and an int lookup
REV8 = bytes(int(f"{i:08b}"[::-1], 2) for i in range(256))
MAGIC_V2 = mavlink.PROTOCOL_MARKER_V2
HEADER_BYTES = mavlink.HEADER_LEN_V2  # magic .. msgid
CRC_BYTES = 2
SIGNATURE_BYTES = mavlink.MAVLINK_SIGNATURE_BLOCK_LEN  # link id, 48-bit timestamp, 6-byte hash
FLAG_SIGNED = mavlink.MAVLINK_IFLAG_SIGNED
_HEADER = struct.Struct("<BBBBBBBHB")
_SIGN_HEAD = struct.Struct("<BQ")  # link id, timestamp: the first 7 bytes are the block's head
_crc_hqx = binascii.crc_hqx


def crc_mcrf4xx(data: bytes | bytearray | memoryview, crc_extra: int | None = None) -> int:
    """CRC-16/MCRF4XX (MAVLink's X.25 checksum) of ``data``, then of the byte ``crc_extra``
    if given (MAVLink appends each message's CRC extra to what it checksums)."""
    c = _crc_hqx(bytes(data).translate(REV8), 0xFFFF)
    if crc_extra is not None:
        c = _crc_hqx(REV8[crc_extra : crc_extra + 1], c)
    return (REV8[c & 0xFF] << 8) | REV8[c >> 8]


# -- decoding ----------------------------------------------------------------------------------

Builder = Callable[[tuple[Any, ...]], list[Any]]


class _RxPlan:
    """How to turn one message id's payload into its pymavlink message (precomputed)."""

    __slots__ = ("build", "cls", "extra_rev", "size", "unpack")

    def __init__(self, cls: Any) -> None:
        self.cls = cls
        self.extra_rev = REV8[cls.crc_extra : cls.crc_extra + 1]
        self.size: int = cls.unpacker.size
        self.unpack: Callable[[bytes], tuple[Any, ...]] = cls.unpacker.unpack
        self.build = _builder(cls)


def _builder(cls: Any) -> Builder:
    """The constructor arguments from the unpacked tuple, as pymavlink's ``decode`` makes them:
    fields in declaration order (``orders``), an array of ``lengths`` > 1 as a list, a char array
    (bytes) with its trailing NULs stripped."""
    lengths: list[int] = list(cls.lengths)
    sample = cls.unpacker.unpack(bytes(cls.unpacker.size))
    tips: list[int] = []  # each field's first index in the unpacked tuple
    arrays: list[tuple[int, int, int]] = []  # (argument, first index, end index)
    strings: list[int] = []  # arguments that are char arrays
    for i, order in enumerate(cls.orders):
        n = lengths[order]
        tip = sum(lengths[:order])
        tips.append(tip)
        if isinstance(sample[tip], bytes):
            strings.append(i)
        elif n > 1:
            arrays.append((i, tip, tip + n))
    pick: Callable[[tuple[Any, ...]], tuple[Any, ...]] = operator.itemgetter(*tips)
    if len(tips) == 1:  # itemgetter of one index gives the item, not a tuple
        one = operator.itemgetter(tips[0])
        pick = lambda t: (one(t),)  # noqa: E731
    if not arrays and not strings:
        return lambda t: list(pick(t))

    def build(t: tuple[Any, ...]) -> list[Any]:
        out = list(pick(t))
        for i, a, b in arrays:
            out[i] = list(t[a:b])
        for i in strings:
            out[i] = out[i].rstrip(b"\x00")
        return out

    return build


_RX_PLANS: dict[int, _RxPlan] = {mid: _RxPlan(cls) for mid, cls in mavlink.mavlink_map.items()}


def decode_datagram(data: bytes) -> list[Any] | None:
    """The messages of a datagram made only of whole, well-formed MAVLink 2 frames of known
    ids (see the module docstring), as pymavlink's parser returns them; None for anything else
    (then nothing is decoded: the caller gives the datagram to pymavlink)."""
    n = len(data)
    if n == 0:
        return None
    rev = data.translate(REV8)
    out: list[Any] = []
    off = 0
    while off < n:
        if n - off < HEADER_BYTES + CRC_BYTES or data[off] != MAGIC_V2:
            return None
        mlen = data[off + 1]
        iflags = data[off + 2]
        if iflags & ~FLAG_SIGNED:
            return None  # an incompatibility flag we do not know: pymavlink's BAD_DATA
        pend = off + HEADER_BYTES + mlen  # the payload's end, where the CRC starts
        end = pend + CRC_BYTES + (SIGNATURE_BYTES if iflags else 0)
        if end > n:
            return None
        plan = _RX_PLANS.get(data[off + 7] | data[off + 8] << 8 | data[off + 9] << 16)
        if plan is None or mlen > plan.size:
            return None
        c = _crc_hqx(plan.extra_rev, _crc_hqx(rev[off + 1 : pend], 0xFFFF))
        # the received CRC bit-reversed (what crc_hqx computes): low byte reversed on top
        if c != (rev[pend] << 8 | rev[pend + 1]):
            return None
        payload = data[off + HEADER_BYTES : pend]
        if mlen < plan.size:  # MAVLink 2 truncates trailing zeros: put them back
            payload += bytes(plan.size - mlen)
        try:
            m = plan.cls(*plan.build(plan.unpack(payload)))
        except Exception:
            return None  # pymavlink's decode makes this a BAD_DATA: let it
        h = m._header
        h.incompat_flags = iflags
        h.compat_flags = data[off + 3]
        h.mlen = mlen
        h.seq = data[off + 4]
        h.srcSystem = data[off + 5]
        h.srcComponent = data[off + 6]
        msgbuf = bytearray(data[off:end])
        m._msgbuf = msgbuf
        m._payload = msgbuf[6 : pend - off]  # sic: pymavlink's decode slices from 6
        m._crc = data[pend] | data[pend + 1] << 8
        out.append(m)
        off = end
    return out


# -- encoding ----------------------------------------------------------------------------------


class _TxPlan:
    """How to pack one message class's payload (precomputed on first use)."""

    __slots__ = ("extra_rev", "msg_id", "pack", "values")

    def __init__(self, cls: Any) -> None:
        self.msg_id: int = cls.id
        self.extra_rev = REV8[cls.crc_extra : cls.crc_extra + 1]
        self.pack: Callable[..., bytes] = cls.unpacker.pack
        self.values = _values(cls)


def _values(cls: Any) -> Callable[[Any], tuple[Any, ...] | list[Any]]:
    """The arguments of ``cls.unpacker.pack`` from a message, as the class's generated ``pack``
    passes them: fields in wire order (``ordered_fieldnames``), a numeric array element by
    element (``v[0] .. v[n-1]``, as ``pack`` indexes it), a char array as its raw bytes
    (``_<name>_raw``)."""
    attrs: list[str] = []
    arrays: list[tuple[int, Callable[[Any], Any]]] = []  # (argument, its elements' getter)
    for i, (name, n) in enumerate(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True)):
        kind = cls.fieldtypes[cls.fieldnames.index(name)]
        if kind == "char" and n > 0:
            attrs.append(f"_{name}_raw")
        else:
            attrs.append(name)
            if n == 1:  # no such field in common; pack would pass v[0]
                arrays.append((i, lambda v: (v[0],)))
            elif n > 1:
                arrays.append((i, operator.itemgetter(*range(n))))
    if not attrs:
        return lambda _m: ()
    get: Callable[[Any], Any] = operator.attrgetter(*attrs)
    if len(attrs) == 1 and not arrays:
        return lambda m: (get(m),)
    if not arrays:
        return get
    if len(attrs) == 1:
        one = get
        get = lambda m: (one(m),)  # noqa: E731
    arrays.reverse()  # expand from the end, so the earlier arguments keep their places

    def values(m: Any) -> list[Any]:
        out = list(get(m))
        for i, elements in arrays:
            out[i : i + 1] = elements(out[i])
        return out

    return values


_TX_PLANS: dict[type, _TxPlan] = {}


def encode(msg: Any, mav: Any) -> bytes:
    """The MAVLink 2 frame of ``msg`` with ``mav``'s ids, sequence number and signing, byte for
    byte what pymavlink's ``msg.pack(mav)`` returns; sets ``msg``'s header, payload, CRC and
    msgbuf as ``pack`` does, and advances the signing timestamp by one as ``sign_packet`` does.
    ``mav.seq`` is left alone (see the module docstring)."""
    plan = _TX_PLANS.get(type(msg))
    if plan is None:
        plan = _TX_PLANS[type(msg)] = _TxPlan(type(msg))
    payload = plan.pack(*plan.values(msg))
    payload = payload.rstrip(b"\x00") or payload[:1]  # MAVLink 2 truncation, one byte kept
    sig = mav.signing
    signed = sig.sign_outgoing
    mid = plan.msg_id
    iflags = FLAG_SIGNED if signed else 0
    head = _HEADER.pack(
        MAGIC_V2,
        len(payload),
        iflags,
        0,
        mav.seq,
        mav.srcSystem,
        mav.srcComponent,
        mid & 0xFFFF,
        mid >> 16,
    )
    frame = head + payload
    c = _crc_hqx(plan.extra_rev, _crc_hqx(frame[1:].translate(REV8), 0xFFFF))
    crc = (REV8[c & 0xFF] << 8) | REV8[c >> 8]
    frame += bytes((crc & 0xFF, crc >> 8))
    if signed:
        frame += _SIGN_HEAD.pack(sig.link_id, sig.timestamp)[:7]
        frame += hashlib.sha256(sig.secret_key + frame).digest()[:6]
        sig.timestamp += 1
    h = msg._header
    h.incompat_flags = iflags
    h.compat_flags = 0
    h.mlen = len(payload)
    h.seq = mav.seq
    h.srcSystem = mav.srcSystem
    h.srcComponent = mav.srcComponent
    msg._payload = payload
    msg._crc = crc
    msg._msgbuf = bytearray(frame)
    return frame
