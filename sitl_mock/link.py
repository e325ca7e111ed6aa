"""The mock's MAVLink 2 link over UDP: the socket, pymavlink's generated codec, the peers and the
counters.

Network like PX4 SITL's onboard link: it binds a local port (PX4: 14580) and sends to a target
(PX4: 127.0.0.1:14540), and it also answers whoever talks to it (a peer is added on its first
well-formed message). Socket errors are counted (``rx_errors``, ``tx_errors``), never raised: a
peer that goes away must not stop the simulation. Signing (MAVLink 2's ``SETUP_SIGNING``) would
live here: the codec pair is the only place that packs and parses frames.
"""

from __future__ import annotations

import collections
import logging
import select
import socket
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

log = logging.getLogger("sitl_mock")

Address = tuple[str, int]


class Link:
    """One UDP socket with a sending and a receiving codec."""

    def __init__(
        self,
        bind: Address,
        target: Address | None,
        system_id: int,
        component_id: int,
    ) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind(bind)
        self.sock.setblocking(False)
        self.peers: list[Address] = [target] if target else []
        #: the sending codec: its ``*_encode`` methods make messages, ``pack`` frames them
        self.tx = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self._rx = mavlink.MAVLink(None)
        self._rx.robust_parsing = True
        self.counters: collections.Counter[str] = collections.Counter()
        self.received: collections.Counter[str] = collections.Counter()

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
        buf = msg.pack(self.tx)
        sendto = self.sock.sendto
        for peer in self.peers:
            try:
                sendto(buf, peer)
                self.counters["tx"] += 1
            except OSError as exc:  # a peer that went away: count it, keep flying
                self.counters["tx_errors"] += 1
                log.debug("sitl_mock: send to %s failed: %s", peer, exc)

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
            # one datagram holds whole frames: parse it on its own, so that a rogue datagram
            # ending in a frame header cannot swallow the next one (pymavlink keeps the
            # unfinished tail of a buffer for the next call)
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
            good = []
            for msg in msgs:
                kind = msg.get_type()
                if kind == "BAD_DATA" or kind.startswith("UNKNOWN"):
                    self.counters["rx_bad" if kind == "BAD_DATA" else "rx_unknown"] += 1
                    continue
                good.append(msg)
            return good, addr

    def note_peer(self, addr: Address) -> None:
        """``addr`` sent a well-formed message: telemetry goes to it too."""
        if addr not in self.peers:
            self.peers.append(addr)
