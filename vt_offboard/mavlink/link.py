"""The MAVLink link: pymavlink's messages over a transport, with counters, signing, the
autopilot's address pinned, and an optional ``.tlog``.

The frames of a well-formed datagram, and every frame sent, go through
:mod:`vt_offboard.mavlink.codec`. Socket errors are counted and surfaced (``counters``,
:class:`LinkError`), never swallowed. Optionally every packet in both directions goes to a
``.tlog`` (pymavlink's format: a big-endian 64-bit UNIX time in µs before each frame), which
QGroundControl, MAVExplorer and PlotJuggler open. The transports are
:mod:`vt_offboard.mavlink.transport`'s, and the connection strings
:mod:`vt_offboard.mavlink.connection`'s; both are re-exported here, so ``from
vt_offboard.mavlink.link import UdpIn, open_transport, parse_connection`` keeps working.
"""

from __future__ import annotations

import collections
import logging
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

from pymavlink.dialects.v20 import common as mavlink

from vt_offboard.errors import LinkError, LogDirError
from vt_offboard.mavlink.codec import decode_datagram, encode
from vt_offboard.mavlink.connection import (
    CONNECTION_FORMS,
    DEFAULT_BAUD,
    Endpoint,
    open_transport,
    parse_connection,
)
from vt_offboard.mavlink.dialect import decode_extra
from vt_offboard.mavlink.signing import LinkSecurity, Verifier, sign_outgoing, timestamp_now
from vt_offboard.mavlink.tlog import TlogWriter
from vt_offboard.mavlink.transport import (
    MAX_DATAGRAMS_PER_RECV,
    Address,
    Serial,
    Tcp,
    Transport,
    UdpIn,
    UdpOut,
)

__all__ = [
    "CONNECTION_FORMS",
    "DEFAULT_BAUD",
    "MAX_DATAGRAMS_PER_RECV",
    "Address",
    "Endpoint",
    "Link",
    "LinkError",
    "Serial",
    "Tcp",
    "Transport",
    "UdpIn",
    "UdpOut",
    "open_flight_link",
    "open_transport",
    "parse_connection",
    "parse_datagram",
]

log = logging.getLogger("vt_offboard.link")


def parse_datagram(parser: Any, data: bytes) -> tuple[list[Any], int]:
    """The frames of one UDP datagram, parsed on their own, and the bytes left over (a truncated
    frame at its end).

    A datagram holds whole frames (MAVLink over UDP never splits one), so nothing of one
    datagram may wait in the parser for the next: pymavlink's parser keeps the unfinished tail
    of a buffer, and a rogue datagram that ends in a frame header (a 0xFD or 0xFE with a length
    beyond its end) would otherwise swallow the next datagram, the autopilot's HEARTBEAT or the
    attitude sample a lockstep autopilot waits on, into a frame whose CRC then fails."""
    parser.buf = bytearray()
    parser.buf_index = 0
    parser.expected_length = mavlink.HEADER_LEN_V1 + 2
    parser.have_prefix_error = False
    msgs = parser.parse_buffer(data) or []
    left = parser.buf_len()
    parser.buf = bytearray()
    parser.buf_index = 0
    return msgs, left


class Link:
    """The codec over a transport, with counters and an optional ``.tlog``.

    Over UDP, :meth:`pin` fixes the autopilot once its HEARTBEAT is parsed: from then on a
    message that carries the autopilot's system and component ids but comes from another address
    is dropped and counted (``rx_foreign_addr``), and nobody else can re-aim what we send.
    Messages from other systems still pass (the telemetry counts them as foreign).

    With ``signing_key`` (MAVLink 2 signing, :mod:`vt_offboard.mavlink.signing`) every frame
    sent is signed, and a frame that arrives unsigned, badly signed or replayed is dropped before
    anything else looks at it (``rx_unsigned``, ``rx_bad_signature``, ``rx_replayed``), unless
    :attr:`verify` is off (only while ``--setup-signing`` hands the key over).

    Frames are encoded by :func:`~vt_offboard.mavlink.codec.encode` and datagrams of whole,
    well-formed MAVLink 2 frames decoded by :func:`~vt_offboard.mavlink.codec.decode_datagram`
    (pymavlink's bytes and messages, at C speed); every other datagram, and every byte stream,
    goes through pymavlink's parser. ``fast_codec=False`` uses pymavlink for everything (the
    tests' reference). Each frame sent takes the next sequence number (mod 256), as pymavlink's
    ``MAVLink.send`` numbers them.
    """

    def __init__(
        self,
        transport: Transport,
        system_id: int = 245,
        component_id: int = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER,
        tlog: Path | None = None,
        signing_key: bytes | None = None,
        link_id: int = 0,
        fast_codec: bool = True,
    ) -> None:
        self.transport = transport
        self.fast_codec = fast_codec
        self.mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self._rx = mavlink.MAVLink(None)
        self._rx.robust_parsing = True
        #: the check of incoming signatures (None: no key); ``verify`` False skips it
        self.verifier = Verifier(signing_key) if signing_key is not None else None
        self.verify = self.verifier is not None
        if signing_key is not None:
            sign_outgoing(self.mav, signing_key, link_id)
        self.counters: collections.Counter[str] = collections.Counter()
        self.last_error: str = ""
        self._tlog: TlogWriter | None = TlogWriter(tlog) if tlog else None
        self._pending: collections.deque[Any] = collections.deque()
        self._hb_addr: dict[tuple[int, int], Address] = {}  # last HEARTBEAT's sender, per ids
        self._pinned: tuple[int, int, Address] | None = None

    def pin(self, system_id: int, component_id: int) -> bool:
        """Pin the peer to the autopilot: its ids and the address its HEARTBEAT came from.
        False when the transport has no addresses (TCP, serial) or no such HEARTBEAT came."""
        addr = self._hb_addr.get((system_id, component_id))
        if addr is None or not isinstance(self.transport, UdpIn):
            return False
        self.transport.pin(addr)
        self._pinned = (system_id, component_id, addr)
        log.info("link: pinned to system %d component %d at %s:%d", system_id, component_id, *addr)
        return True

    def _log_frame(self, data: bytes) -> None:
        if self._tlog is not None:
            self._tlog.write(data)  # queued: the file I/O is the writer thread's

    def tlog_stats(self) -> dict[str, int | str]:
        """The ``.tlog``'s troubles so far: frames dropped (writer behind), lost (write
        errors), write errors and the last one; empty without a tlog."""
        t = self._tlog
        if t is None:
            return {}
        return {
            "dropped": t.dropped,
            "lost": t.lost,
            "write_errors": t.write_errors,
            "last_error": t.last_error,
        }

    def send(self, msg: Any) -> bool:
        """Encode and send; a socket error is counted and remembered, and False returned."""
        sig = self.mav.signing
        if sig.sign_outgoing:  # never behind the clock, nor behind what we accepted
            v = self.verifier
            sig.timestamp = max(sig.timestamp, timestamp_now(), v.timestamp + 1 if v else 0)
        data = encode(msg, self.mav) if self.fast_codec else msg.pack(self.mav)
        try:
            self.transport.send(data)
        except OSError as exc:
            self.counters["tx_errors"] += 1
            self.last_error = f"send: {exc}"
            log.debug("link: %s", self.last_error)
            return False
        # numbered as pymavlink's MAVLink.send numbers (pack alone leaves seq): a frame that
        # never left does not use up a number, so the receiver sees no false loss
        self.mav.seq = (self.mav.seq + 1) % 256
        self.counters["tx"] += 1
        if msg.get_msgId() != mavlink.MAVLINK_MSG_ID_SETUP_SIGNING:  # it carries the key
            self._log_frame(data)
        return True

    def recv(self, timeout_s: float) -> list[Any]:
        """Messages that arrived within ``timeout_s``; malformed input is counted, not returned."""
        if self._pending:
            held = list(self._pending)
            self._pending.clear()
            return held
        datagrams: list[tuple[bytes, Address | None]]
        try:
            if isinstance(self.transport, UdpIn):
                datagrams = list(self.transport.recv_datagrams(timeout_s))
            else:
                data = self.transport.recv(timeout_s)
                datagrams = [(data, None)] if data else []
        except OSError as exc:
            self.counters["rx_errors"] += 1
            self.last_error = f"receive: {exc}"
            log.debug("link: %s", self.last_error)
            time.sleep(min(timeout_s, 0.01))  # a dead socket must not spin the loop
            return []
        out: list[Any] = []
        for data, sender in datagrams:
            self.counters["rx_bytes"] += len(data)
            try:
                if sender is None:  # a byte stream (TCP, serial): frames span reads
                    msgs = self._rx.parse_buffer(data) or []
                else:
                    self.counters["rx_datagrams"] += 1
                    if self._pinned is not None and sender != self._pinned[2]:
                        self.counters["rx_from_others"] += 1  # datagrams not from the autopilot
                    fast = decode_datagram(data) if self.fast_codec else None
                    if fast is None:  # not only whole good frames: pymavlink says what is wrong
                        msgs, left = parse_datagram(self._rx, data)
                        if left:
                            self.counters["rx_truncated"] += 1
                    else:
                        msgs = fast
                        self._rx.total_bytes_received += len(data)  # as pymavlink's parser
                        self._rx.total_packets_received += len(fast)
            except Exception as exc:  # pymavlink raises on some malformed frames: count, carry on
                self.counters["rx_bad"] += 1
                self.last_error = f"parse: {exc}"
                continue
            out.extend(self._accept(msgs, sender))
        return out

    def _accept(self, msgs: list[Any], sender: Address | None) -> list[Any]:
        """The good messages of one datagram; the pinned autopilot's ids only from its address."""
        out = []
        for raw in msgs:
            # ArduPilot's EKF_STATUS_REPORT, UNKNOWN to the common dialect (mavlink.dialect)
            unknown = raw.get_msgId() == mavlink.MAVLINK_MSG_ID_UNKNOWN
            m = (decode_extra(raw) or raw) if unknown else raw
            kind = m.get_type()
            if kind == "BAD_DATA":
                self.counters["rx_bad"] += 1
                continue
            if kind.startswith("UNKNOWN"):
                self.counters["rx_unknown"] += 1
                continue
            if self.verify and self.verifier is not None:
                why = self.verifier.check(m.get_msgbuf(), m.get_msgId())
                if why is not None:
                    self.counters[f"rx_{why}"] += 1
                    continue
                self.counters["rx_signed"] += m.get_msgbuf()[2] & 0x01
            if sender is not None:
                ids = (m.get_srcSystem(), m.get_srcComponent())
                p = self._pinned
                if p is not None and sender != p[2] and ids == (p[0], p[1]):
                    self.counters["rx_foreign_addr"] += 1
                    continue
                if p is None and kind == "HEARTBEAT":
                    self._hb_addr[ids] = sender
            self.counters["rx"] += 1
            self._log_frame(m.get_msgbuf())
            out.append(m)
        return out

    def close(self) -> None:
        """Close the transport and the tlog."""
        self.transport.close()
        if self._tlog is not None:
            self._tlog.close()  # kept: tlog_stats() still reads its counts


L = TypeVar("L", bound=Link)


def open_flight_link(
    connection: str,
    link_cls: type[L],
    *,
    system_id: int,
    security: LinkSecurity,
    log_dir: Callable[[], Path | None],
    **link_kw: Any,
) -> tuple[L, Path | None]:
    """A flight's link (``fly``'s, ``shadow``'s): ``connection``'s transport (ConfigError /
    LinkError name the link), then a ``link_cls`` over it signed as ``security`` says, writing
    ``flight.tlog`` in the directory ``log_dir()`` returns (None: no tlog). ``log_dir`` is asked
    once the transport is open and before the link (and its tlog) is, so a connection string
    that cannot be opened claims no log directory. Returns the link and its tlog's path.

    Anything that fails after the transport opened closes it; an OSError then is the tlog's,
    the log directory's fault, not the link's: :class:`LogDirError` (exit 2)."""
    transport = open_transport(connection)
    tlog = None
    try:
        directory = log_dir()
        if directory is not None:
            tlog = directory / "flight.tlog"
        link = link_cls(
            transport,
            system_id=system_id,
            tlog=tlog,
            signing_key=security.signing_key,
            link_id=security.link_id,
            **link_kw,
        )
    except BaseException as exc:
        transport.close()
        if isinstance(exc, OSError):
            raise LogDirError(f"log directory {tlog and tlog.parent}: {exc}") from exc
        raise
    return link, tlog
