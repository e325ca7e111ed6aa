"""MAVLink transport and codec: pymavlink's messages over UDP, TCP or serial (the frames of a
well-formed datagram and every frame sent through :mod:`vt_offboard.mavlink.codec`).

Connection strings as pymavlink users write them: ``udpin:0.0.0.0:14540`` (listen; answer the
sender, as PX4 SITL's offboard port expects, until the autopilot's HEARTBEAT pins the peer, see
:meth:`Link.pin`), ``udpout:127.0.0.1:14580`` (send first),
``tcp:127.0.0.1:5760`` and serial ``/dev/ttyACM0,921600`` (needs pyserial). Every receive has a
timeout; socket errors are counted and surfaced (``counters``, :class:`LinkError`), never
swallowed. Optionally every packet in both directions goes to a ``.tlog`` (pymavlink's format: a
big-endian 64-bit UNIX time in µs before each frame), which QGroundControl, MAVExplorer and
PlotJuggler open.
"""

from __future__ import annotations

import collections
import errno
import logging
import select
import socket
import time
from pathlib import Path
from typing import Any, Protocol

from pymavlink.dialects.v20 import common as mavlink

from vt_offboard.errors import ConfigError, LinkError
from vt_offboard.mavlink.codec import decode_datagram, encode
from vt_offboard.mavlink.signing import Verifier, sign_outgoing, timestamp_now
from vt_offboard.mavlink.tlog import TlogWriter

log = logging.getLogger("vt_offboard.link")

Address = tuple[str, int]


class Transport(Protocol):
    """Bytes in and out; ``recv`` waits at most ``timeout_s``."""

    def send(self, data: bytes) -> None:
        """Send one frame (raises OSError)."""
        ...

    def recv(self, timeout_s: float) -> bytes:
        """Bytes that arrived within ``timeout_s`` (b"" on timeout; raises OSError)."""
        ...

    def close(self) -> None:
        """Release the socket or port."""
        ...


class UdpIn:
    """Listen on a local port; send to whoever spoke last (pymavlink's ``udpin``) until
    :meth:`pin` fixes the peer: from then on only the pinned address is answered."""

    def __init__(self, host: str, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        # No SO_REUSEADDR: on Linux it lets a second UDP socket bind the same port, and a second
        # bridge would then take over the vehicle. One bridge per link: the second bind fails.
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        try:
            self.sock.bind((host, port))
        except OSError as exc:
            self.sock.close()
            if exc.errno == errno.EADDRINUSE:
                raise LinkError(
                    f"port {port} already in use by another process (another vt-offboard?)"
                ) from exc
            raise
        self.sock.setblocking(False)
        self.peer: Address | None = None
        self.pinned: Address | None = None

    def send(self, data: bytes) -> None:
        if self.peer is None:
            raise OSError("udpin: no peer yet (nothing received)")
        self.sock.sendto(data, self.peer)

    def recv_datagrams(self, timeout_s: float) -> list[tuple[bytes, Address]]:
        """The datagrams that arrived within ``timeout_s``, each with its sender."""
        out: list[tuple[bytes, Address]] = []
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except BlockingIOError:
                if out or timeout_s <= 0:
                    return out
                r, _, _ = select.select([self.sock], [], [], timeout_s)
                if not r:
                    return out
                timeout_s = 0.0
                continue
            sender = (str(addr[0]), int(addr[1]))
            if self.pinned is None:
                self.peer = sender
            out.append((data, sender))

    def recv(self, timeout_s: float) -> bytes:
        return b"".join(data for data, _ in self.recv_datagrams(timeout_s))

    def pin(self, addr: Address) -> None:
        """Answer only ``addr`` (the autopilot) from now on, whoever else sends to us."""
        self.pinned = self.peer = addr

    def close(self) -> None:
        self.sock.close()


class UdpOut(UdpIn):
    """Send to a fixed address from an ephemeral port (pymavlink's ``udpout``)."""

    def __init__(self, host: str, port: int) -> None:
        super().__init__("0.0.0.0", 0)
        self.target = (host, port)
        self.peer = self.target

    def recv_datagrams(self, timeout_s: float) -> list[tuple[bytes, Address]]:
        out = super().recv_datagrams(timeout_s)
        self.peer = self.target
        return out

    def pin(self, addr: Address) -> None:
        """Remember the autopilot's address (to filter what arrives); we still send to the
        target."""
        self.pinned = addr


class Tcp:
    """A TCP client (ArduPilot SITL's 5760)."""

    def __init__(self, host: str, port: int, connect_timeout_s: float = 5.0) -> None:
        self.sock = socket.create_connection((host, port), timeout=connect_timeout_s)
        self.sock.setblocking(False)

    def send(self, data: bytes) -> None:
        self.sock.sendall(data)

    def recv(self, timeout_s: float) -> bytes:
        r, _, _ = select.select([self.sock], [], [], max(0.0, timeout_s))
        if not r:
            return b""
        data = self.sock.recv(65535)
        if not data:
            raise OSError("tcp: connection closed by the peer")
        return data

    def close(self) -> None:
        self.sock.close()


class Serial:
    """A serial port (``/dev/ttyACM0,921600``) through pyserial."""

    def __init__(self, device: str, baud: int) -> None:
        try:
            import serial  # type: ignore[import-untyped]  # noqa: PLC0415 (optional dependency)
        except ImportError as exc:
            raise ConfigError(
                f"serial link {device}: needs pyserial, which vt-offboard does not install: "
                "pip install pyserial"
            ) from exc
        self.port = serial.Serial(device, baud, timeout=0)

    def send(self, data: bytes) -> None:
        self.port.write(data)

    def recv(self, timeout_s: float) -> bytes:
        end = time.monotonic() + timeout_s
        while True:
            data: bytes = self.port.read(4096)
            if data or time.monotonic() >= end:
                return data
            time.sleep(0.0005)

    def close(self) -> None:
        self.port.close()


def _host_port(connection: str, lowest: int) -> tuple[str, int]:
    """``KIND:HOST:PORT`` → (host, port), the port in ``lowest..65535``; ValueError otherwise."""
    host, port_text = connection.split(":", 1)[1].rsplit(":", 1)
    port = int(port_text)
    if not lowest <= port <= 65535:
        raise ValueError(f"port {port} out of range ({lowest}..65535)")
    return host, port


def open_transport(connection: str) -> Transport:
    """A transport from a pymavlink-style connection string (see the module docstring)."""
    try:
        if connection.startswith(("udpin:", "udp:")):
            host, port = _host_port(connection, 0)
            return UdpIn(host or "0.0.0.0", port)
        if connection.startswith("udpout:"):
            return UdpOut(*_host_port(connection, 1))
        if connection.startswith("tcp:"):
            return Tcp(*_host_port(connection, 1))
        if connection.startswith(("/dev/", "COM")):
            device, _, baud = connection.partition(",")
            return Serial(device, int(baud or 57600))
    except (ConfigError, LinkError):
        raise
    except ValueError as exc:
        raise ConfigError(f"malformed connection string {connection!r}: {exc}") from exc
    except OSError as exc:
        raise LinkError(f"cannot open {connection}: {exc}") from exc
    raise ConfigError(
        f"unknown connection string {connection!r}: use udpin:HOST:PORT, udpout:HOST:PORT, "
        "tcp:HOST:PORT or /dev/ttyXXX,BAUD"
    )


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
        for m in msgs:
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
