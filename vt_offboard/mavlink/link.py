"""MAVLink transport and codec: pymavlink's messages over UDP, TCP or serial (the frames of a
well-formed datagram and every frame sent through :mod:`vt_offboard.mavlink.codec`).

Connection strings (:func:`parse_connection`), as pymavlink and MAVSDK users write them:
``udpin:0.0.0.0:14540``, ``udp://:14540`` or ``udpin://0.0.0.0:14540`` (listen; answer the
sender, as PX4 SITL's offboard port expects, until the autopilot's HEARTBEAT pins the peer, see
:meth:`Link.pin`), ``udpout:127.0.0.1:14580`` or ``udpout://...`` (send first),
``tcp:127.0.0.1:5760`` or ``tcp://...``, and serial ``/dev/ttyACM0,921600``,
``/dev/ttyUSB0:57600``, ``serial:///dev/ttyUSB0:57600`` or any character device (a
``/dev/serial/by-id/...`` link, a pty), 57600 baud by default (needs the ``serial`` extra,
pyserial). Every receive has a
timeout; socket errors are counted and surfaced (``counters``, :class:`LinkError`), never
swallowed. Optionally every packet in both directions goes to a ``.tlog`` (pymavlink's format: a
big-endian 64-bit UNIX time in µs before each frame), which QGroundControl, MAVExplorer and
PlotJuggler open.
"""

from __future__ import annotations

import collections
import errno
import logging
import os
import select
import socket
import stat
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, TypeVar

from pymavlink.dialects.v20 import common as mavlink

from vt_offboard.errors import ConfigError, LinkError, LogDirError
from vt_offboard.mavlink.codec import decode_datagram, encode
from vt_offboard.mavlink.dialect import decode_extra
from vt_offboard.mavlink.pacing import SendPacer
from vt_offboard.mavlink.signing import LinkSecurity, Verifier, sign_outgoing, timestamp_now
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


#: The most datagrams one receive takes off a UDP socket. A flood (a sender faster than we
#: read) would otherwise keep one receive reading forever and starve the control cycle; what is
#: left waits in the socket's buffer for the next receive, in order.
MAX_DATAGRAMS_PER_RECV = 256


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
        """The datagrams that arrived within ``timeout_s``, each with its sender: at most
        :data:`MAX_DATAGRAMS_PER_RECV`, the oldest first (the rest stay queued)."""
        out: list[tuple[bytes, Address]] = []
        while len(out) < MAX_DATAGRAMS_PER_RECV:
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
        return out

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
    """A serial port (``/dev/ttyACM0,921600``, a USB radio, a pty) through pyserial.

    A byte stream: a read may end inside a frame, so :class:`Link` keeps one parser across
    reads. Writes are whole frames: the port is blocking for writes (with a timeout, so a peer
    that stopped reading cannot hang the loop), non-blocking for reads (``recv`` waits on the
    descriptor with a deadline)."""

    #: a write that cannot leave within this long fails (OSError) instead of hanging the loop
    WRITE_TIMEOUT_S = 0.5

    def __init__(self, device: str, baud: int) -> None:
        try:
            import serial  # noqa: PLC0415 (optional dependency: the serial extra)
        except ImportError as exc:
            raise ConfigError(
                f"serial link {device}: needs pyserial: pip install 'vt-offboard[serial]'"
            ) from exc
        self.device, self.baud = device, baud
        self._timeout_error: type[Exception] = serial.SerialTimeoutException
        try:  # exclusive: a second bridge on the same radio fails instead of sharing it
            self.port = serial.Serial(
                device, baud, timeout=0, write_timeout=self.WRITE_TIMEOUT_S, exclusive=True
            )
        except serial.SerialException as exc:  # an OSError subclass in pyserial 3
            raise LinkError(f"cannot open serial {device} at {baud} baud: {exc}") from exc
        self._fd: int | None = None
        try:
            self._fd = int(self.port.fileno())
        except (AttributeError, OSError, ValueError):  # no descriptor to wait on (Windows)
            self._fd = None
        #: writes paced at the line's rate (8N1: baud / 10 bytes a second of the wall clock),
        #: the newest setpoint replacing an unsent older one (:mod:`vt_offboard.mavlink.pacing`);
        #: None: written at once (a simulator whose link model keeps its own, simulated, time)
        self.pacer: SendPacer | None = SendPacer(baud / 10.0)

    def send(self, data: bytes) -> None:
        if self.pacer is None:
            self._write(data)
            return
        self.pacer.offer(data)
        self._flush()

    def _flush(self) -> None:
        if self.pacer is None:
            return
        for frame in self.pacer.due(time.monotonic()):
            self._write(frame)

    def _write(self, frame: bytes) -> None:
        try:
            self.port.write(frame)
        except self._timeout_error as exc:  # pyserial's is not an OSError
            raise OSError(f"serial {self.device}: write timed out (peer not reading?)") from exc

    def recv(self, timeout_s: float) -> bytes:
        self._flush()
        data: bytes = self.port.read(4096)
        if data or timeout_s <= 0:
            return data
        due = self.pacer.next_due_s(time.monotonic()) if self.pacer is not None else None
        if due is not None:  # wake to write what waits, not only to read
            timeout_s = min(timeout_s, max(due - time.monotonic(), 0.0))
        if self._fd is not None:
            r, _, _ = select.select([self._fd], [], [], timeout_s)
            self._flush()
            return bytes(self.port.read(4096)) if r else b""
        end = time.monotonic() + timeout_s
        while not data and time.monotonic() < end:
            time.sleep(0.0005)  # no descriptor: poll, with the deadline
            data = self.port.read(4096)
        return data

    def close(self) -> None:
        self.port.close()


#: What ``open_transport`` accepts, for the error that refuses anything else.
CONNECTION_FORMS = (
    "udpin:HOST:PORT, udp:HOST:PORT, udp://[HOST]:PORT, udpin://HOST:PORT (listen); "
    "udpout:HOST:PORT, udpout://HOST:PORT (send first); tcp:HOST:PORT, tcp://HOST:PORT; "
    "serial DEVICE[,BAUD], DEVICE[:BAUD] or serial://DEVICE[:BAUD] (DEVICE a character "
    "device such as /dev/ttyACM0; default 57600 baud)"
)

DEFAULT_BAUD = 57600
_MAX_BAUD = 20_000_000


@dataclass(frozen=True, slots=True)
class Endpoint:
    """A parsed connection string: ``kind`` is ``udpin``, ``udpout``, ``tcp`` or ``serial``;
    ``host``/``port`` for the network kinds, ``device``/``baud`` for serial."""

    kind: str
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 0

    @property
    def link_bytes_per_s(self) -> float | None:
        """The link's capacity: a UART's 10 bits a byte (8N1) for serial; None (unlimited) for
        the network kinds."""
        return self.baud / 10 if self.kind == "serial" else None


# scheme -> (kind, the lowest port: 0 lets a listener take an ephemeral one)
_NET_SCHEMES = {
    "udpin": ("udpin", 0),
    "udp": ("udpin", 0),  # pymavlink's udp: listens
    "udpout": ("udpout", 1),
    "tcp": ("tcp", 1),
}
#: MAVSDK's URL schemes: ``udp://`` listens as MAVSDK's does; ``tcp://``/``tcpout://`` connect
_URL_SCHEMES = {**_NET_SCHEMES, "tcpout": ("tcp", 1)}


def _bad(connection: str, why: str) -> ConfigError:
    return ConfigError(f"connection {connection!r}: {why}; accepted: {CONNECTION_FORMS}")


def _port(connection: str, text: str, lowest: int) -> int:
    if not text.isdigit():
        raise _bad(connection, f"port {text!r} is not a number")
    port = int(text)
    if not lowest <= port <= 65535:
        raise _bad(connection, f"port {port} out of range ({lowest}..65535)")
    return port


def _serial(connection: str, spec: str) -> Endpoint:
    """``DEVICE``, ``DEVICE,BAUD`` or ``DEVICE:BAUD`` (a baud is digits after the last comma
    or colon) → a serial endpoint; the device must be a character device where it exists."""
    device, baud_text = spec, ""
    for sep in (",", ":"):
        head, found, tail = spec.rpartition(sep)
        if found and head:
            device, baud_text = head, tail
            break
    if baud_text and not baud_text.isdigit():
        raise _bad(connection, f"baud {baud_text!r} is not a number")
    baud = int(baud_text) if baud_text else DEFAULT_BAUD
    if not 1 <= baud <= _MAX_BAUD:
        raise _bad(connection, f"baud {baud} out of range (1..{_MAX_BAUD})")
    if not device:
        raise _bad(connection, "no serial device")
    try:
        mode = os.stat(device).st_mode  # follows symlinks: /dev/serial/by-id/..., a pty's link
    except FileNotFoundError:
        mode = None
    except OSError as exc:
        raise _bad(connection, f"cannot inspect {device}: {exc.strerror}") from exc
    if mode is not None and not stat.S_ISCHR(mode):
        raise _bad(connection, f"{device} exists but is not a character device")
    if mode is None and not device.startswith(("/dev/", "COM")):
        raise _bad(connection, f"no such device {device}")
    return Endpoint("serial", device=device, baud=baud)


def parse_connection(connection: str) -> Endpoint:
    """The endpoint a connection string names (the forms of :data:`CONNECTION_FORMS`), or one
    ConfigError line that says what is wrong and what is accepted. Touches no socket; a serial
    device is only ``stat``-ed (a missing ``/dev/...`` is left to the open: a radio unplugged
    is a link error, not a typo)."""
    text = connection.strip()
    scheme, sep, rest = text.partition(":")
    if sep and rest.startswith("//"):  # MAVSDK's URL forms
        rest = rest[2:]
        if scheme == "serial":
            return _serial(connection, rest)
        net = _URL_SCHEMES.get(scheme)
    elif sep and scheme in _NET_SCHEMES:  # pymavlink's forms
        net = _NET_SCHEMES[scheme]
    elif text.startswith(("/", ".", "COM")) or os.path.exists(text.partition(",")[0]):
        return _serial(connection, text)
    else:
        raise _bad(connection, f"unknown scheme {scheme!r}" if sep else "not a known form")
    if net is None:
        raise _bad(connection, f"unknown scheme {scheme + '://'!r}")
    kind, lowest = net
    host, sep, port_text = rest.rpartition(":")
    if not sep:
        raise _bad(connection, "no port (HOST:PORT)")
    if not host:
        if kind != "udpin":
            raise _bad(connection, "no host (HOST:PORT)")
        host = "0.0.0.0"  # listen on every interface, as MAVSDK's udp://:14540
    return Endpoint(kind, host=host, port=_port(connection, port_text, lowest))


def open_transport(connection: str) -> Transport:
    """A transport from a connection string (see :func:`parse_connection`): ConfigError for a
    malformed one, LinkError when it cannot be opened."""
    ep = parse_connection(connection)
    try:
        if ep.kind == "udpin":
            return UdpIn(ep.host, ep.port)
        if ep.kind == "udpout":
            return UdpOut(ep.host, ep.port)
        if ep.kind == "tcp":
            return Tcp(ep.host, ep.port)
        return Serial(ep.device, ep.baud)
    except (ConfigError, LinkError):
        raise
    except OSError as exc:
        raise LinkError(f"cannot open {connection}: {exc}") from exc
    except (ValueError, OverflowError) as exc:  # e.g. a host name the resolver refuses
        raise _bad(connection, str(exc)) from exc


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
