"""The serial transport over a real pty (issue 20): a byte stream, so a read may end anywhere
inside a frame and the Link must keep one parser across reads. The autopilot side is the pty's
master, written by hand in pieces of 1 to 7 bytes with a read of the Link after each piece; the
truth is the messages encoded here, and on the way out the bytes read off the master, parsed by
a separate pymavlink parser. Every wait has a deadline."""

from __future__ import annotations

import os
import select
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink

from vt_offboard.errors import ConfigError, LinkError
from vt_offboard.mavlink.link import Link, Serial, open_transport

_AP = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)


def _frames() -> list[tuple[Any, bytes]]:
    """Messages and their frames; the floats exact in float32, so decoded equals sent."""
    msgs = [
        _AP.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 129, 0, 4),
        _AP.attitude_quaternion_encode(1234, 0.875, 0.125, -0.25, 0.375, 0.0625, 0.5, -1.5),
        _AP.local_position_ned_encode(1240, 1.5, -2.0, -3.25, 0.125, 0.25, 0.5),
        _AP.statustext_encode(mavlink.MAV_SEVERITY_INFO, b"serial ok"),
    ]
    out = []
    for m in msgs:
        out.append((m, bytes(m.pack(_AP))))
        _AP.seq = (_AP.seq + 1) % 256
    return out


@pytest.fixture
def pty(tmp_path: Path) -> Iterator[tuple[int, Path]]:
    """The master's descriptor and a symlink to the slave, as a radio's by-id link is."""
    master, slave = os.openpty()
    link = tmp_path / "ttyRADIO"
    link.symlink_to(os.ttyname(slave))
    os.close(slave)  # pyserial opens its own descriptor by the link
    try:
        yield master, link
    finally:
        os.close(master)


def _drain(link: Link, want: int, deadline_s: float = 5.0) -> list[Any]:
    got: list[Any] = []
    end = time.monotonic() + deadline_s
    while len(got) < want and time.monotonic() < end:
        got += link.recv(0.05)
    return got


def test_frames_split_across_reads_are_all_decoded(pty: tuple[int, Path]) -> None:
    master, path = pty
    link = Link(open_transport(f"{path},921600"))
    assert isinstance(link.transport, Serial)
    try:
        frames = _frames()
        stream = b"".join(buf for _, buf in frames)
        got: list[Any] = []
        pieces = 0
        i = 0
        while i < len(stream):
            n = 1 + pieces % 7  # 1..7 bytes: every frame is cut at several places
            os.write(master, stream[i : i + n])
            i += n
            pieces += 1
            got += link.recv(0.05)  # reads in between: the parser sees the cut frames
        got += _drain(link, len(frames) - len(got))
        assert pieces > 2 * len(frames)  # the frames really were cut
        assert [m.get_type() for m in got] == [m.get_type() for m, _ in frames]
        for (sent, buf), m in zip(frames, got, strict=True):
            assert bytes(m.get_msgbuf()) == buf
            for name in sent.get_fieldnames():  # arrays come back as lists, sent as tuples
                want, have = getattr(sent, name), getattr(m, name)
                assert (list(have) if isinstance(have, list | tuple) else have) == (
                    list(want) if isinstance(want, list | tuple) else want
                ), name
        assert link.counters["rx_bad"] == 0
        assert link.counters["rx_bytes"] == len(stream)
    finally:
        link.close()


def test_what_the_link_sends_arrives_whole_on_the_other_end(pty: tuple[int, Path]) -> None:
    master, path = pty
    link = Link(open_transport(f"serial://{path}:57600"), system_id=245)
    peer = mavlink.MAVLink(None)
    try:
        sent = [
            link.mav.heartbeat_encode(mavlink.MAV_TYPE_ONBOARD_CONTROLLER, 8, 0, 0, 4),
            link.mav.set_attitude_target_encode(
                777, 1, 1, 128, [1.0, 0.0, 0.0, 0.0], 0.1, -0.2, 0.3, 0.55
            ),
        ]
        for m in sent:
            assert link.send(m)
        got: list[Any] = []
        end = time.monotonic() + 5.0
        while len(got) < len(sent) and time.monotonic() < end:
            r, _, _ = select.select([master], [], [], 0.05)
            if r:
                got += peer.parse_buffer(os.read(master, 4096)) or []
        assert [m.get_type() for m in got] == ["HEARTBEAT", "SET_ATTITUDE_TARGET"]
        sp = got[1]
        assert (sp.time_boot_ms, sp.type_mask, sp.thrust) == (777, 128, pytest.approx(0.55))
        assert [m.get_seq() for m in got] == [0, 1]
        assert got[0].get_srcSystem() == 245
    finally:
        link.close()


def test_a_missing_pyserial_names_the_extra(
    pty: tuple[int, Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "serial", None)  # import serial -> ImportError
    with pytest.raises(ConfigError, match=r"pip install 'vt-offboard\[serial\]'"):
        open_transport(str(pty[1]))


def test_an_absent_device_is_a_link_error_naming_it() -> None:
    with pytest.raises(LinkError, match="cannot open serial /dev/ttyNOSUCH0 at 57600 baud"):
        open_transport("/dev/ttyNOSUCH0")
