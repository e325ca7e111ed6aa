"""The mock's radio model (issue 20), worked by hand; and its serial link over a real pty, the
bytes counted where the controller reads them, the time the simulated seconds it is told."""

from __future__ import annotations

import os
import select
import time
from collections.abc import Iterator

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.radio import Radio
from sitl_mock.serial_link import SerialLink


def test_bytes_leave_at_the_rate_and_frames_split_across_steps() -> None:
    # 1000 B/s, steps of 10 ms: 10 bytes a step. A 25-byte frame leaves in 10 + 10 + 5.
    r: Radio[str] = Radio(1000.0, fifo_bytes=100)
    assert r.offer(b"a" * 25, "A")
    assert r.advance(0.01) == (b"a" * 10, [])
    assert r.advance(0.01) == (b"a" * 10, [])
    assert r.advance(0.01) == (b"a" * 5, ["A"])
    assert r.advance(0.01) == (b"", [])


def test_an_idle_line_banks_nothing() -> None:
    # a second idle at 1000 B/s does not let the next 50 bytes leave at once
    r: Radio[None] = Radio(1000.0, fifo_bytes=100)
    r.advance(1.0)
    r.offer(b"x" * 50, None)
    out, _ = r.advance(0.01)
    assert len(out) == 10


def test_a_frame_that_does_not_fit_is_dropped_whole() -> None:
    # FIFO 100: 60 + 30 fit (90), 20 more would be 110: dropped, counted; 10 fits.
    r: Radio[int] = Radio(1000.0, fifo_bytes=100)
    assert r.offer(b"1" * 60, 1)
    assert r.offer(b"2" * 30, 2)
    assert not r.offer(b"3" * 20, 3)
    assert r.offer(b"4" * 10, 4)
    assert (r.stats.frames_dropped, r.stats.bytes_dropped) == (1, 20)
    out, done = r.advance(1.0)
    assert out == b"1" * 60 + b"2" * 30 + b"4" * 10
    assert done == [1, 2, 4]


def test_a_flush_is_a_debt_that_holds_the_line_and_the_fifo() -> None:
    # 80 bytes flushed at 1000 B/s: the next 80 ms send nothing, and the debt takes 80 of the
    # FIFO's 100 bytes, so a 30-byte frame is dropped until it is repaid.
    r: Radio[None] = Radio(1000.0, fifo_bytes=100)
    r.offer(b"f" * 80, None)
    assert r.flush() == (b"f" * 80, [None])
    assert r.occupancy == 80
    assert not r.offer(b"g" * 30, None)
    assert r.offer(b"h" * 20, None)
    assert r.advance(0.07)[0] == b""  # 70 of the 80 repaid
    assert r.advance(0.02)[0] == b"h" * 10  # 10 more repaid, then 10 bytes leave
    # over the whole 90 ms: 80 + 10 = 90 bytes, the rate's 90
    assert r.stats.bytes_out == 90


@pytest.fixture
def pty_link() -> Iterator[tuple[SerialLink, int]]:
    """The mock's serial link at 57600 baud on a pty it made, and the controller's end."""
    link = SerialLink("pty", 57600, 1, 1, fifo_bytes=1024)
    fd = os.open(link.address[0], os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    try:
        yield link, fd
    finally:
        os.close(fd)
        link.close()


def _read_all(fd: int) -> bytes:
    out = b""
    while True:
        r, _, _ = select.select([fd], [], [], 0.05)
        if not r:
            return out
        out += os.read(fd, 65536)


def test_the_mock_serial_link_paces_what_the_controller_reads(
    pty_link: tuple[SerialLink, int],
) -> None:
    # 57600 baud -> 5760 B/s. 40 HEARTBEATs of 21 bytes = 840 B, queued at once (they fit in
    # 1024). In 0.1 s of simulated time, 576 bytes reach the tty: 27 whole frames (567 B) and
    # 9 bytes of the 28th; after another 0.1 s, the rest (264 B).
    link, fd = pty_link
    for _ in range(40):
        link.send(link.tx.heartbeat_encode(2, 12, 0, 0, 4))
    for _ in range(40):
        link.tick(0.0025)  # 40 physics steps of 2.5 ms
    got = _read_all(fd)
    assert len(got) == 576
    parser = mavlink.MAVLink(None)
    msgs = parser.parse_buffer(got) or []
    assert len(msgs) == 27
    for _ in range(40):
        link.tick(0.0025)
    rest = _read_all(fd)
    assert len(rest) == 840 - 576
    assert len(parser.parse_buffer(rest) or []) == 13


def test_the_controllers_frames_cross_the_uplink_at_the_rate(
    pty_link: tuple[SerialLink, int],
) -> None:
    # A 21-byte HEARTBEAT at 5760 B/s takes 3.65 ms: not there after one 2.5 ms step (14 of
    # its bytes crossed), there after the second.
    link, fd = pty_link
    gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    os.write(fd, bytes(gcs.heartbeat_encode(6, 8, 0, 0, 4).pack(gcs)))
    end = time.monotonic() + 2.0  # a hang guard: the bytes are already written
    while not link.wait(0.05) and time.monotonic() < end:
        pass  # the bytes are in the tty: wait() sees them
    assert link.read() is None  # read off the tty, but not yet across the radio
    link.tick(0.0025)
    assert link.read() is None
    link.tick(0.0025)
    got = link.read()
    assert got is not None
    msgs, _ = got
    assert [m.get_type() for m in msgs] == ["HEARTBEAT"]
    assert msgs[0].get_srcSystem() == 255
