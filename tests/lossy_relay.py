"""A seeded lossy UDP relay between a MAVLink client and an autopilot, for tests.

Two sockets: ``client_side`` (where the client talks; it answers whoever spoke to it last, or
always a fixed ``client`` address: a ``udpin:`` client, which waits to hear first) and
``autopilot_side`` (which talks to the autopilot at ``upstream``; bind it to the port the
autopilot sends to, e.g. PX4's 14540+N, so that the autopilot's datagrams reach it whether or
not it has heard from us yet). Each datagram is dropped with probability ``loss_up`` (client →
autopilot) or ``loss_down`` (autopilot → client), decided by one :class:`random.Random` per
direction seeded from ``seed``; the rest are relayed at once, unchanged and in order. Nothing
is parsed: a datagram is whatever the sender put in it. Optionally (``clock``) the relay notes,
for every datagram up, the time ``clock()`` gives as it arrives (before its fate is drawn) and the
message id of its first MAVLink 2 frame (``up_log``): a test can then say how long the client
was silent in the autopilot's own time (a simulator's clock), not the wall clock's.

Usable by mock tests as well as PX4 tests (no PX4, no ``vt_offboard`` import). Runs on its own
thread (:meth:`LossyRelay.start`) or as ``python -m tests.lossy_relay``. Counts everything.
"""

from __future__ import annotations

import argparse
import random
import select
import socket
import sys
import threading
import types
from collections.abc import Callable
from dataclasses import dataclass
from typing import Self

Address = tuple[str, int]


@dataclass
class RelayCounts:
    """Datagrams seen and dropped, each way."""

    up_seen: int = 0
    up_dropped: int = 0
    down_seen: int = 0
    down_dropped: int = 0
    down_no_client: int = 0  # from the autopilot before the client had spoken (no address yet)


class LossyRelay:
    """Relay UDP between a client and ``upstream``, dropping datagrams at random (seeded)."""

    def __init__(
        self,
        upstream: Address,
        loss_up: float,
        loss_down: float,
        seed: int,
        listen: Address = ("127.0.0.1", 0),
        autopilot_side: Address = ("127.0.0.1", 0),
        client: Address | None = None,
        clock: Callable[[], float] | None = None,
    ) -> None:
        for name, p in (("loss_up", loss_up), ("loss_down", loss_down)):
            if not 0.0 <= p <= 1.0:
                raise ValueError(f"{name} must be a probability in [0, 1], got {p}")
        self.upstream = upstream
        self.loss_up, self.loss_down = loss_up, loss_down
        # one stream of draws per direction: the fate of the k-th datagram up does not depend
        # on how many came down meanwhile
        self._rng_up = random.Random(f"{seed}/up")
        self._rng_down = random.Random(f"{seed}/down")
        self.client = client
        self._client_fixed = client is not None
        self.counts = RelayCounts()
        self._clock = clock
        #: (``clock()`` at arrival, message id of the first MAVLink 2 frame or -1), every
        #: datagram up, dropped or not; empty without a ``clock``
        self.up_log: list[tuple[float, int]] = []
        self._a = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._b = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._a.bind(listen)
            self._b.bind(autopilot_side)
        except OSError:
            self._a.close()
            self._b.close()
            raise
        self._stop_r, self._stop_w = socket.socketpair()
        self._thread: threading.Thread | None = None
        self._closing = False

    @property
    def client_side(self) -> Address:
        """Where a client talks to the relay (``udpout:HOST:PORT``)."""
        host, port = self._a.getsockname()
        return str(host), int(port)

    def inject_up(self, datagram: bytes) -> None:
        """Send ``datagram`` to the autopilot from the relay's autopilot side, never dropped
        (a test's own request, e.g. a stream rate, on the link the autopilot answers)."""
        self._b.sendto(datagram, self.upstream)

    def run(self) -> None:
        """Relay until :meth:`close` (or forever when run as a program)."""
        a, b = self._a, self._b
        while True:
            # the sockets are closed only once this loop has returned (by :meth:`close`, or by
            # the thread itself on its way out): never under a select() still waiting on them
            ready, _, _ = select.select([a, b, self._stop_r], [], [])
            if self._stop_r in ready:
                return
            if a in ready:
                data, src = a.recvfrom(65535)
                if not self._client_fixed:
                    self.client = src  # answer whoever spoke last (as a udpin endpoint does)
                self.counts.up_seen += 1
                if self._clock is not None:
                    self.up_log.append((self._clock(), _msg_id(data)))
                if self._rng_up.random() < self.loss_up:
                    self.counts.up_dropped += 1
                else:
                    b.sendto(data, self.upstream)
            if b in ready:
                data, _ = b.recvfrom(65535)
                self.counts.down_seen += 1
                if self._rng_down.random() < self.loss_down:
                    self.counts.down_dropped += 1
                elif self.client is None:
                    self.counts.down_no_client += 1
                else:
                    try:
                        a.sendto(data, self.client)
                    except OSError:  # the client's port is not open (yet): UDP loses it
                        self.counts.down_no_client += 1

    def start(self) -> Self:
        """Relay on a daemon thread; returns self. Once only: two threads would share the
        sockets, the draws and the counts (``with relay.start():`` started two, and the one
        left running then selected on the sockets the other closed)."""
        if self._thread is not None:
            raise RuntimeError("the lossy relay is already relaying (start() or `with` once)")
        self._thread = threading.Thread(
            target=self._run_then_close, name="lossy-relay", daemon=True
        )
        self._thread.start()
        return self

    def _run_then_close(self) -> None:
        try:
            self.run()
        finally:
            self._close_sockets()

    def _close_sockets(self) -> None:
        for s in (self._a, self._b, self._stop_r, self._stop_w):
            s.close()

    def close(self, timeout_s: float = 30.0) -> None:
        """Stop relaying: the thread's last pass ends within ``timeout_s`` and closes the
        sockets (never closed under a select() still waiting on them); a thread still running
        then is an error, named."""
        if self._closing:
            return  # closed already (``with`` and an explicit close): nothing left to stop
        self._closing = True
        self._stop_w.send(b"x")
        if self._thread is None:
            self._close_sockets()
            return
        self._thread.join(timeout_s)
        if self._thread.is_alive():
            raise RuntimeError(f"the lossy relay's thread did not stop within {timeout_s} s")

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: types.TracebackType | None,
    ) -> None:
        self.close()


def _msg_id(datagram: bytes) -> int:
    """The message id of a datagram's first frame if it is MAVLink 2 (STX 0xFD), else -1."""
    if len(datagram) >= 10 and datagram[0] == 0xFD:
        return datagram[7] | datagram[8] << 8 | datagram[9] << 16
    return -1


def _address(text: str) -> Address:
    host, _, port = text.rpartition(":")
    return host or "127.0.0.1", int(port)


def main(argv: list[str] | None = None) -> int:
    """``python -m tests.lossy_relay --listen H:P --upstream H:P [--bind H:P] --loss P``."""
    ap = argparse.ArgumentParser(prog="python -m tests.lossy_relay", description=__doc__)
    ap.add_argument("--listen", type=_address, required=True, help="client side HOST:PORT")
    ap.add_argument("--upstream", type=_address, required=True, help="the autopilot HOST:PORT")
    ap.add_argument("--bind", type=_address, default=("127.0.0.1", 0), help="autopilot side")
    ap.add_argument("--client", type=_address, default=None, help="fixed client HOST:PORT")
    ap.add_argument("--loss", type=float, default=0.0, help="drop probability, each way")
    ap.add_argument("--loss-up", type=float, default=None, help="client → autopilot")
    ap.add_argument("--loss-down", type=float, default=None, help="autopilot → client")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    relay = LossyRelay(
        a.upstream,
        a.loss if a.loss_up is None else a.loss_up,
        a.loss if a.loss_down is None else a.loss_down,
        a.seed,
        listen=a.listen,
        autopilot_side=a.bind,
        client=a.client,
    )
    try:
        relay.run()
    except KeyboardInterrupt:
        pass
    finally:
        relay.close()
    print(relay.counts, file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
