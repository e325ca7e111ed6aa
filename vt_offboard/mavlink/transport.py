"""MAVLink transports: bytes in and out over UDP, TCP or a serial port.

Every receive has a timeout (``recv(timeout_s)``); socket errors are raised as OSError for
:class:`~vt_offboard.mavlink.link.Link` to count and surface, never swallowed. A UDP receive
takes at most :data:`MAX_DATAGRAMS_PER_RECV` datagrams (a flood cannot starve the control
cycle). A serial port's writes are paced at the line's rate (:mod:`vt_offboard.mavlink.pacing`).
Which transport a connection string names: :mod:`vt_offboard.mavlink.connection`.
"""

from __future__ import annotations

import errno
import select
import socket
import time
from typing import Protocol

from vt_offboard.errors import ConfigError, LinkError
from vt_offboard.mavlink.pacing import SendPacer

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
