"""The mock's MAVLink 2 link over UDP: the socket, pymavlink's generated codec, the peers and the
counters.

Network like PX4 SITL's onboard link: it binds a local port (PX4: 14580) and sends to a target
(PX4: 127.0.0.1:14540), and it also answers whoever talks to it (a peer is added on its first
well-formed message). Socket errors are counted (``rx_errors``, ``tx_errors``), never raised: a
peer that goes away must not stop the simulation.

MAVLink 2 signing, the way ArduPilot does it (``GCS_Signing.cpp`` and the C library's
``mavlink_signature_check``): with a key set, every frame sent is signed (timestamp in 10 µs
units since 2015-01-01 from the wall clock, +1 per frame), and a frame that arrives unsigned
(RADIO_STATUS excepted, as ArduPilot's ``accept_unsigned_callback``), with a wrong signature,
or with a timestamp that does not increase on its stream (link id, system, component) is
dropped before anything handles it (``rx_unsigned``, ``rx_bad_signature``, ``rx_replayed``,
per message kind in ``refused``). The signature is checked before the timestamp, so a forgery
cannot move a stream's timestamp. ``accept_setup_signing`` (the ArduPilot flavour): a
SETUP_SIGNING for us sets the key (all zero: signing off); once a key is set it must itself be
signed with the key in use. The codec pair is the only place that packs and parses frames.

Framing the streams (:class:`Wire`, :meth:`Link.send_payload`): a streamed message is packed by
its message class's own precompiled ``struct`` (pymavlink's ``unpacker``) and framed here, with
MAVLink 2's header, trailing-zero truncation, CRC-16/MCRF4XX with the class's CRC extra and, with
a key, the signature exactly as pymavlink's ``sign_packet`` makes it. Byte for byte what
``msg.pack(tx)`` gives (tests/mock/test_wire.py), without building a message object and its
header object for each of the ~300 messages per simulated second.

Reading (:class:`FastDecoder`, :meth:`Link.read`): a datagram that is exactly one well-formed
MAVLink 2 frame of a kind a controller sends every cycle (SET_ATTITUDE_TARGET, HEARTBEAT), its
CRC right, is decoded here into the very message object pymavlink's ``decode`` builds (fields,
header, buffer, CRC; tests/mock/test_fast_decode.py). Anything else (another kind, MAVLink 1,
a bad CRC, a short or long datagram, several frames, unknown flags) goes to pymavlink's parser
as before, so malformed input is reported and counted exactly as it was. Signing is checked
after either decoder, on the message, the same way.
"""

from __future__ import annotations

import binascii
import collections
import hashlib
import hmac
import logging
import select
import socket
import struct
import time
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

log = logging.getLogger("sitl_mock")

Address = tuple[str, int]

_EPOCH_2015_UNIX_S = 1420070400
_NEW_STREAM_WINDOW = 60 * 100_000  # a new stream may be one minute behind us (10 µs units)
_ALLOW_UNSIGNED = frozenset({mavlink.MAVLINK_MSG_ID_RADIO_STATUS})


#: Bit reversal of every byte value: a ``bytes.translate`` table and an int lookup.
REV8 = bytes(int(f"{i:08b}"[::-1], 2) for i in range(256))
_HEADER_V2 = struct.Struct("<BBBBBBBHB")
_SIGNATURE_HEAD = struct.Struct("<BQ")  # link id, then the 48-bit timestamp (first 6 bytes)


def x25crc(data: bytes) -> int:
    """CRC-16/MCRF4XX (MAVLink's X.25 checksum) of ``data``, at C speed.

    The CRC is the reflected CCITT one (polynomial 0x1021, initial 0xFFFF); ``binascii.crc_hqx``
    is the non-reflected one, and a reflected CRC is the bit-reversed non-reflected CRC of the
    bit-reversed bytes (the initial value 0xFFFF is its own reversal)."""
    c = binascii.crc_hqx(data.translate(REV8), 0xFFFF)
    return (REV8[c & 0xFF] << 8) | REV8[c >> 8]


@dataclass(frozen=True, slots=True)
class Wire:
    """One message kind's wire format: its id, CRC extra and payload ``struct`` (wire order,
    arrays flattened, extensions included), taken from pymavlink's generated class."""

    msg_id: int
    crc_extra: int
    payload: struct.Struct

    @classmethod
    def of(cls, message_class: Any) -> Wire:
        """The wire format of a pymavlink message class (``mavlink.MAVLink_*_message``)."""
        return cls(int(message_class.id), int(message_class.crc_extra), message_class.unpacker)


class FastDecoder:
    """Decodes a datagram holding exactly one well-formed MAVLink 2 frame of one of ``kinds``
    (pymavlink message classes without string fields) into the message pymavlink's
    ``MAVLink.decode`` makes of it; None for anything else (pymavlink's parser then reads it).

    Why: pymavlink's byte-wise parser and generic decode take ~25 µs per setpoint in Python,
    on the lockstep critical path of every cycle; this takes a few."""

    def __init__(self, kinds: tuple[Any, ...]) -> None:
        #: msg id -> (class, CRC extra as a byte, payload struct, its size, field plan); the
        #: plan is pymavlink's field order: (start in the unpacked tuple, array length or 0)
        self._plans: dict[int, tuple[Any, bytes, struct.Struct, int, tuple[tuple[int, int], ...]]]
        self._plans = {}
        for cls in kinds:
            unpacker: struct.Struct = cls.unpacker
            if "s" in unpacker.format:
                raise ValueError(f"{cls.msgname}: string fields are not on the fast path")
            lengths = cls.lengths
            plan = tuple(
                (sum(lengths[:order]), lengths[order] if lengths[order] > 1 else 0)
                for order in cls.orders
            )
            self._plans[int(cls.id)] = (
                cls, bytes((cls.crc_extra,)), unpacker, unpacker.size, plan,
            )  # fmt: skip

    def decode(self, data: bytes) -> Any:
        """The message of ``data``, or None when it is not one well-formed frame of a fast
        kind (see the class docstring)."""
        n = len(data)
        if n < 12 or data[0] != 0xFD:
            return None
        flags = data[2]
        if flags == 0:
            sig_len = 0
        elif flags == 1:  # MAVLINK_IFLAG_SIGNED: the 13-byte signature block follows the CRC
            sig_len = 13
        else:
            return None
        mlen = data[1]
        end = 10 + mlen
        if n != end + 2 + sig_len:
            return None
        msg_id = data[7] | (data[8] << 8) | (data[9] << 16)
        plan = self._plans.get(msg_id)
        if plan is None:
            return None
        cls, extra, unpacker, size, fields = plan
        crc = data[end] | (data[end + 1] << 8)
        if x25crc(data[1:end] + extra) != crc:
            return None
        # MAVLink 2 truncates trailing zeros: pad back (a longer payload is cut, as pymavlink)
        payload = data[10:end] + bytes(size - mlen) if mlen < size else data[10 : 10 + size]
        t = unpacker.unpack(payload)
        m = cls(*[t[i] if k == 0 else list(t[i : i + k]) for i, k in fields])
        msgbuf = bytearray(data)
        m._signed = False  # as pymavlink's decoder without a key (Link checks signatures)
        m._msgbuf = msgbuf
        m._payload = msgbuf[6:end]  # sic: pymavlink's slice for MAVLink 2 too
        m._crc = crc
        m._header = mavlink.MAVLink_header(msg_id, flags, data[3], mlen, data[4], data[5], data[6])
        return m


#: What a controller sends every lockstep cycle: the fast path of :meth:`Link.read`.
FAST_KINDS = (mavlink.MAVLink_set_attitude_target_message, mavlink.MAVLink_heartbeat_message)


def signing_timestamp() -> int:
    """Now in MAVLink 2 signing units: 10 µs since 2015-01-01 00:00 GMT."""
    return int((time.time() - _EPOCH_2015_UNIX_S) * 100_000)


class Link:
    """One UDP socket with a sending and a receiving codec."""

    def __init__(
        self,
        bind: Address,
        target: Address | None,
        system_id: int,
        component_id: int,
        signing_key: bytes | None = None,
        accept_setup_signing: bool = False,
    ) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind(bind)
        self.sock.setblocking(False)
        self.peers: list[Address] = [target] if target else []
        self._init_codec(system_id, component_id, signing_key, accept_setup_signing)

    def _init_codec(
        self,
        system_id: int,
        component_id: int,
        signing_key: bytes | None,
        accept_setup_signing: bool,
    ) -> None:
        """The codec pair, the counters and signing: everything but the socket."""
        self.system_id, self.component_id = system_id, component_id
        #: the sending codec: its ``*_encode`` methods make messages, ``pack`` frames them
        self.tx = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self._rx = mavlink.MAVLink(None)
        self._rx.robust_parsing = True
        self._fast = FastDecoder(FAST_KINDS)
        self.counters: collections.Counter[str] = collections.Counter()
        self.received: collections.Counter[str] = collections.Counter()
        #: messages refused by signing, per kind
        self.refused: collections.Counter[str] = collections.Counter()
        self.accept_setup_signing = accept_setup_signing
        self._key: bytes | None = None
        self._streams: dict[tuple[int, int, int], int] = {}
        self.set_key(signing_key)

    @property
    def signing(self) -> bool:
        """Whether a signing key is set."""
        return self._key is not None

    def set_key(self, key: bytes | None, initial_timestamp: int = 0) -> None:
        """Sign with ``key`` from now on and refuse what is not signed with it (None or all
        zero: signing off)."""
        if key is not None and not any(key):
            key = None
        self._key = key
        sig = self.tx.signing
        sig.secret_key, sig.sign_outgoing = key, key is not None
        sig.timestamp = max(sig.timestamp, signing_timestamp(), initial_timestamp)
        self._streams.clear()

    def _signature_refusal(self, msg: Any) -> str | None:
        """Why signing refuses ``msg`` (None: accepted); see the module docstring."""
        key = self._key
        if key is None:
            return None
        buf = msg.get_msgbuf()
        if not (len(buf) > 10 and buf[0] == 0xFD and buf[2] & 0x01):
            return None if msg.get_msgId() in _ALLOW_UNSIGNED else "unsigned"
        if len(buf) < 25 or not hmac.compare_digest(
            hashlib.sha256(key + bytes(buf[:-6])).digest()[:6], bytes(buf[-6:])
        ):
            return "bad_signature"
        stamp = int.from_bytes(buf[-12:-6], "little")
        stream = (buf[-13], buf[5], buf[6])
        last = self._streams.get(stream)
        sig = self.tx.signing
        if (last is None and stamp + _NEW_STREAM_WINDOW < sig.timestamp) or (
            last is not None and stamp <= last
        ):
            return "replayed"
        self._streams[stream] = stamp
        sig.timestamp = max(sig.timestamp, stamp)
        return None

    def _setup_signing(self, msg: Any) -> None:
        """SETUP_SIGNING (accepted by signing already): the key for this link."""
        if msg.target_system != self.system_id or msg.target_component not in (
            0,
            self.component_id,
        ):
            return
        self.counters["setup_signing"] += 1
        self.set_key(bytes(msg.secret_key), int(msg.initial_timestamp))
        log.info("sitl_mock: signing %s by SETUP_SIGNING", "on" if self.signing else "off")

    @property
    def address(self) -> Address:
        """The (host, port) the link listens on."""
        host, port = self.sock.getsockname()[:2]
        return str(host), int(port)

    def close(self) -> None:
        """Close the socket."""
        self.sock.close()

    # -- sending --------------------------------------------------------------------------------
    def send(self, msg: Any) -> None:
        """Frame ``msg`` and send it to every peer."""
        if self._key is not None:
            sig = self.tx.signing
            sig.timestamp = max(sig.timestamp, signing_timestamp())
        tx = self.tx
        buf = msg.pack(tx)
        tx.seq = (tx.seq + 1) % 256  # as pymavlink's MAVLink.send (pack alone leaves it)
        self._send_buf(buf)

    def _send_buf(self, buf: bytes) -> None:
        sendto = self.sock.sendto
        for peer in self.peers:
            try:
                sendto(buf, peer)
                self.counters["tx"] += 1
            except OSError as exc:  # a peer that went away: count it, keep flying
                self.counters["tx_errors"] += 1
                log.debug("sitl_mock: send to %s failed: %s", peer, exc)

    def frame(self, wire: Wire, payload: bytes) -> bytes:
        """The MAVLink 2 frame of ``payload`` (packed by ``wire.payload``), as pymavlink's
        ``MAVLink_message._pack`` makes it with the sending codec (sequence, ids, signing);
        the sequence number then advances, as ``MAVLink.send`` advances it."""
        # MAVLink 2 drops the payload's trailing zero bytes, keeping at least one
        body = payload.rstrip(b"\0") or payload[:1]
        tx = self.tx
        key = self._key
        msg_id = wire.msg_id
        head = _HEADER_V2.pack(
            253,
            len(body),
            1 if key is not None else 0,  # MAVLINK_IFLAG_SIGNED
            0,
            tx.seq,
            tx.srcSystem,
            tx.srcComponent,
            msg_id & 0xFFFF,
            msg_id >> 16,
        )
        tx.seq = (tx.seq + 1) % 256  # each frame its own number, as PX4 and pymavlink send
        buf = head + body
        crc = x25crc(buf[1:] + bytes((wire.crc_extra,)))
        buf += bytes((crc & 0xFF, crc >> 8))
        if key is None:
            return buf
        sig = tx.signing
        sig.timestamp = max(sig.timestamp, signing_timestamp())
        buf += _SIGNATURE_HEAD.pack(sig.link_id, sig.timestamp)[:7]
        sig.timestamp += 1
        return buf + hashlib.sha256(key + buf).digest()[:6]

    def send_payload(self, wire: Wire, payload: bytes) -> None:
        """Frame ``payload`` (:meth:`frame`) and send it to every peer."""
        self._send_buf(self.frame(wire, payload))

    # -- receiving ------------------------------------------------------------------------------
    def wait(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` for a datagram; whether one is waiting. Raises OSError or
        ValueError when the socket is closed."""
        ready, _, _ = select.select([self.sock], [], [], timeout_s)
        return bool(ready)

    def read(self) -> tuple[list[Any], Address] | None:
        """The well-formed messages of the next waiting datagram and its sender (the sender
        becomes a peer if any is well-formed); None when nothing is waiting or the socket
        failed. Malformed and unknown frames are counted and dropped."""
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except BlockingIOError:
                return None
            except OSError as exc:
                self.counters["rx_errors"] += 1
                log.debug("sitl_mock: receive failed: %s", exc)
                return None
            self.counters["rx_packets"] += 1
            rx = self._rx
            fast = self._fast.decode(data)
            if fast is not None:
                rx.total_bytes_received += len(data)  # pymavlink's tallies, kept as it keeps them
                rx.total_packets_received += 1
                if data[2]:  # signed (the only flag the fast path takes)
                    rx.signing.sig_count += 1
                msgs = [fast]
            else:
                # one datagram holds whole frames: parse it on its own, so that a rogue
                # datagram ending in a frame header cannot swallow the next one (pymavlink
                # keeps the unfinished tail of a buffer for the next call)
                rx.buf, rx.buf_index, rx.have_prefix_error = bytearray(), 0, False
                rx.expected_length = mavlink.HEADER_LEN_V1 + 2
                try:
                    msgs = rx.parse_buffer(data) or []
                    if rx.buf_len():
                        self.counters["rx_truncated"] += 1
                except Exception as exc:  # pymavlink raises on some malformed frames
                    self.counters["rx_bad"] += 1
                    log.debug("sitl_mock: unparsable packet from %s: %s", addr, exc)
                    continue
            return self._accept(msgs), addr

    def _accept(self, msgs: list[Any]) -> list[Any]:
        """The well-formed messages that signing accepts; the rest counted and dropped."""
        good = []
        for msg in msgs:
            kind = msg.get_type()
            if kind == "BAD_DATA" or kind.startswith("UNKNOWN"):
                self.counters["rx_bad" if kind == "BAD_DATA" else "rx_unknown"] += 1
                continue
            why = self._signature_refusal(msg)
            if why is not None:
                self.counters[f"rx_{why}"] += 1
                self.refused[kind] += 1
                continue
            if kind == "SETUP_SIGNING" and self.accept_setup_signing:
                self._setup_signing(msg)
            good.append(msg)
        return good

    def tick(self, dt_s: float) -> None:
        """``dt_s`` of simulated time passed (a UDP link carries everything at once)."""

    def freeze(self, frozen: bool) -> None:
        """Lockstep stopped (True) or restarted simulated time (nothing to do over UDP)."""

    @property
    def last_sent(self) -> bool:
        """Whether the last frame sent went out (UDP: always; a radio may drop it)."""
        return True

    def note_peer(self, addr: Address) -> None:
        """``addr`` sent a well-formed message: telemetry goes to it too."""
        if addr not in self.peers:
            self.peers.append(addr)
