"""The mock's link over a tty (a serial port, or one end of a pty pair the mock makes) through a
modelled radio (:mod:`sitl_mock.radio`), paced in simulated time both ways: the same codec,
signing and counters as the UDP link (:class:`sitl_mock.link.Link`), another transport."""

from __future__ import annotations

import collections
import contextlib
import logging
import os
import select
import tty
from typing import Any

from sitl_mock.link import Address, Link
from sitl_mock.radio import DEFAULT_FIFO_BYTES, Radio

log = logging.getLogger("sitl_mock")


class SerialLink(Link):
    """The link over a tty (a serial port, one end of a pty pair) through a modelled radio
    (:class:`~sitl_mock.radio.Radio`), paced in simulated time, both ways.

    Down: every frame is offered to the downlink radio whole (dropped whole when its FIFO is
    full) and its bytes reach the tty at ``baud / 10`` per simulated second (:meth:`tick`).
    Up: the bytes the controller wrote are read from the tty as they come, parsed with one
    parser kept across reads (a byte stream: frames span reads), and each frame goes through the
    uplink radio the same way: a message reaches the mock when its last byte has crossed.
    ``device == "pty"``: the link makes a pty pair itself, holds its master and offers the slave
    (:attr:`address`) for the controller to open.
    """

    def __init__(
        self,
        device: str,
        baud: int,
        system_id: int,
        component_id: int,
        fifo_bytes: int = DEFAULT_FIFO_BYTES,
        signing_key: bytes | None = None,
        accept_setup_signing: bool = False,
    ) -> None:
        if baud <= 0:
            raise ValueError(f"baud must be > 0, got {baud}")
        self.baud = baud
        self._slave_fd: int | None = None
        if device == "pty":
            self.fd, slave = os.openpty()
            tty.setraw(slave)  # no echo, no line discipline before the controller opens it
            self._slave_fd = slave  # held open: the pty lives across the controller's reconnects
            self.device = os.ttyname(slave)
        else:
            self.fd = os.open(device, os.O_RDWR | os.O_NOCTTY)
            self.device = device
            if os.isatty(self.fd):
                tty.setraw(self.fd)
        os.set_blocking(self.fd, False)
        self.peers = [(self.device, 0)]
        rate = baud / 10  # 8N1: ten bits on the line per byte
        self.down: Radio[None] = Radio(rate, fifo_bytes)
        self.up: Radio[Any] = Radio(rate, fifo_bytes)
        self._to_tty = bytearray()  # what left the radio but the tty would not take yet
        self._arrived: collections.deque[Any] = collections.deque()
        self._frozen = False
        self._last_sent = True
        self._init_codec(system_id, component_id, signing_key, accept_setup_signing)

    @property
    def address(self) -> Address:
        """(the tty's path, its baud): what a controller opens, ``PATH,BAUD``."""
        return self.device, self.baud

    @property
    def last_sent(self) -> bool:
        """Whether the radio took the last frame sent (False: its FIFO was full)."""
        return self._last_sent

    def close(self) -> None:
        """Close the tty (and the pty's slave, if the link made it)."""
        for fd in (self.fd, self._slave_fd):
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)

    # -- the radio's clock ----------------------------------------------------------------------
    def tick(self, dt_s: float) -> None:
        """``dt_s`` of simulated time: the bytes due leave, both ways."""
        self._read_tty()
        if self._to_tty:  # the tty is full (nobody reads): the radio waits, its FIFO fills
            self._write_tty(b"")
        if not self._to_tty:
            out, _ = self.down.advance(dt_s)
            self._write_tty(out)
        _, arrived = self.up.advance(dt_s)
        self._arrived.extend(arrived)

    def freeze(self, frozen: bool) -> None:
        """Lockstep waits (True): what is queued crosses at once, charged to the radio's
        future (:meth:`Radio.flush`); so does everything sent or received until thawed."""
        self._frozen = frozen
        if frozen:
            self._flush()

    def _flush(self) -> None:
        if not self._to_tty:  # a tty that takes nothing holds the radio back here too
            out, _ = self.down.flush()
            self._write_tty(out)
        _, arrived = self.up.flush()
        self._arrived.extend(arrived)

    # -- sending --------------------------------------------------------------------------------
    def _send_buf(self, buf: bytes) -> None:
        self._last_sent = self.down.offer(buf, None)
        if self._last_sent:
            self.counters["tx"] += 1
        else:
            self.counters["radio_tx_dropped"] += 1
        if self._frozen:
            self._flush()

    def _write_tty(self, data: bytes) -> None:
        pending = self._to_tty
        pending += data
        if not pending:
            return
        try:
            n = os.write(self.fd, pending)
        except BlockingIOError:  # the controller is not reading: the tty's buffer is full
            n = 0
        except OSError as exc:  # EIO: nobody holds the other end
            self.counters["tx_errors"] += 1
            log.debug("sitl_mock: serial write failed: %s", exc)
            n = len(pending)  # lost on the line
        # what the tty did not take waits here and holds the radio back (flow control), so
        # the radio drops whole frames rather than the line cutting one
        del pending[:n]

    # -- receiving ------------------------------------------------------------------------------
    def _read_tty(self) -> None:
        """Everything the controller wrote, parsed, into the uplink radio frame by frame."""
        while True:
            try:
                data = os.read(self.fd, 4096)
            except BlockingIOError:
                return
            except OSError as exc:  # EIO while nobody holds the slave
                self.counters["rx_errors"] += 1
                log.debug("sitl_mock: serial read failed: %s", exc)
                return
            if not data:
                return
            self.counters["rx_bytes"] += len(data)
            try:
                msgs = self._rx.parse_buffer(data) or []
            except Exception as exc:  # pymavlink raises on some malformed frames
                self.counters["rx_bad"] += 1
                log.debug("sitl_mock: unparsable serial bytes: %s", exc)
                continue
            for m in msgs:
                if not self.up.offer(bytes(m.get_msgbuf()), m):
                    self.counters["radio_rx_dropped"] += 1
            if self._frozen:
                self._flush()

    def wait(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` for bytes from the controller; whether any message is (or
        may now be) ready for :meth:`read`."""
        if self._arrived:
            return True
        ready, _, _ = select.select([self.fd], [], [], timeout_s)
        return bool(ready)

    def read(self) -> tuple[list[Any], Address] | None:
        """The messages that have crossed the uplink radio since the last read (one at a
        time, so that lockstep can stop right after its answer); None when none has."""
        self._read_tty()
        if not self._arrived:
            return None
        msg = self._arrived.popleft()
        self.counters["rx_packets"] += 1
        return self._accept([msg]), self.peers[0]

    def note_peer(self, addr: Address) -> None:
        """One peer: the other end of the tty."""

    def radio_stats(self) -> dict[str, float]:
        """Both directions' figures: bytes per simulated second carried, frames and bytes
        dropped, the FIFO's peak."""
        out: dict[str, float] = {"link_bytes_per_s": self.down.bytes_per_s}
        for name, r in (("down", self.down), ("up", self.up)):
            st = r.stats
            out |= {
                f"radio_{name}_bytes_per_s": st.bytes_per_s,
                f"radio_{name}_bytes": float(st.bytes_out),
                f"radio_{name}_frames": float(st.frames_out),
                f"radio_{name}_frames_dropped": float(st.frames_dropped),
                f"radio_{name}_bytes_dropped": float(st.bytes_dropped),
                f"radio_{name}_fifo_peak_bytes": float(st.max_fifo_bytes),
            }
        return out
