"""tests/lossy_relay.py: what it relays, what it drops, and that the drops are the seed's."""

from __future__ import annotations

import socket
import time
from collections.abc import Callable

import pytest

from tests.lossy_relay import LossyRelay


def _pair() -> tuple[socket.socket, socket.socket]:
    """An "autopilot" socket and a "client" socket on free loopback ports."""
    ap, cl = (socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2))
    for s in (ap, cl):
        s.bind(("127.0.0.1", 0))
        s.settimeout(2.0)
    return ap, cl


def _until(done: Callable[[], bool], timeout_s: float = 5.0) -> None:
    end = time.monotonic() + timeout_s
    while not done():
        assert time.monotonic() < end, "the relay did not take the datagram"
        time.sleep(0.0005)


def _drain(sock: socket.socket, into: list[int], wait_s: float) -> tuple[str, int] | None:
    """Read what has arrived (waiting up to ``wait_s`` for each next datagram); the sender."""
    sender = None
    sock.settimeout(wait_s)
    try:
        while True:
            data, sender = sock.recvfrom(64)
            into.append(int.from_bytes(data, "big"))
    except (TimeoutError, BlockingIOError):
        return sender


def _run(loss: float, seed: int, n: int = 400) -> tuple[list[int], list[int]]:
    """n datagrams each way through a relay; the indices that arrived, up and down (read as
    they come: a loopback socket's buffer holds only a few hundred)."""
    ap, cl = _pair()
    try:
        with LossyRelay(ap.getsockname(), loss, loss, seed) as relay:
            up: list[int] = []
            down: list[int] = []
            relay_b = None
            for i in range(n):
                cl.sendto(i.to_bytes(4, "big"), relay.client_side)
                _until(lambda: relay.counts.up_seen > i)
                relay_b = _drain(ap, up, 0.0) or relay_b
            relay_b = _drain(ap, up, 0.3) or relay_b
            assert relay_b is not None
            for i in range(n):
                ap.sendto(i.to_bytes(4, "big"), relay_b)
                _until(lambda: relay.counts.down_seen > i)
                _drain(cl, down, 0.0)
            _drain(cl, down, 0.3)
            assert relay.counts.up_seen == relay.counts.down_seen == n
            assert relay.counts.up_dropped == n - len(up)
            assert relay.counts.down_dropped == n - len(down)
        return up, down
    finally:
        ap.close()
        cl.close()


def test_no_loss_relays_everything_in_order_both_ways() -> None:
    up, down = _run(0.0, seed=1)
    assert up == list(range(400))
    assert down == list(range(400))


def test_loss_is_near_p_each_way_and_the_same_for_the_same_seed() -> None:
    up, down = _run(0.35, seed=7)
    for got in (up, down):
        # binomial(400, 0.65): mean 260, sd 9.5; 5 sd either way
        assert 212 <= len(got) <= 308, len(got)
        assert got == sorted(got)
    assert _run(0.35, seed=7) == (up, down)
    assert _run(0.35, seed=8) != (up, down)


def test_a_loss_outside_0_1_is_refused() -> None:
    with pytest.raises(ValueError, match="probability"):
        LossyRelay(("127.0.0.1", 9), 1.5, 0.0, seed=0)


def test_a_relay_starts_once_and_closes_its_sockets_after_its_thread() -> None:
    """A second start is refused (two threads would share sockets, draws and counts: one CI
    run's ``with relay.start():`` did that, and the thread left running selected on sockets the
    other had closed); after close the thread has stopped and the sockets are closed."""
    relay = LossyRelay(("127.0.0.1", 9), 0.0, 0.0, seed=0)
    with relay, pytest.raises(RuntimeError, match="already relaying"):
        relay.start()
    assert relay._thread is not None and not relay._thread.is_alive()
    assert relay._a.fileno() == relay._b.fileno() == -1
    relay.close()  # a second close (after ``with``) is no error
