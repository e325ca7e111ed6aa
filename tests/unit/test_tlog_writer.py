"""The .tlog writer: every frame queued is in the file once, in order, behind its time stamp,
or counted as dropped; the file reads back in pymavlink (the format's reference reader)."""

from __future__ import annotations

import struct
import time
from pathlib import Path

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from vt_offboard.mavlink.tlog import TlogWriter


def _frames(n: int) -> list[bytes]:
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    return [mav.attitude_encode(i, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0).pack(mav) for i in range(n)]


def test_every_frame_is_written_in_order_and_reads_back_in_pymavlink(tmp_path: Path) -> None:
    frames = _frames(3000)  # more than one burst (WAKE_FRAMES) and several beats
    path = tmp_path / "a.tlog"
    w = TlogWriter(path)
    t0 = time.time()
    for f in frames:
        w.write(f)
    w.close()
    data = path.read_bytes()
    assert w.dropped == 0 and w.lost == 0
    assert len(data) == sum(8 + len(f) for f in frames)
    stamps, pos = [], 0
    for f in frames:
        stamps.append(struct.unpack(">Q", data[pos : pos + 8])[0])
        assert data[pos + 8 : pos + 8 + len(f)] == f
        pos += 8 + len(f)
    assert stamps == sorted(stamps) and abs(stamps[0] / 1e6 - t0) < 60
    log = mavutil.mavlink_connection(str(path))
    boots = []
    while (m := log.recv_match(type="ATTITUDE")) is not None:
        boots.append(m.time_boot_ms)
    log.close()
    assert boots == list(range(3000))


def test_a_full_queue_drops_and_counts_never_blocks(tmp_path: Path) -> None:
    frames = _frames(500)
    w = TlogWriter(tmp_path / "b.tlog", queue_frames=10)
    for f in frames:
        w.write(f)  # faster than the writer's 50 ms beat: most find the queue full
    w.close()
    written = len((tmp_path / "b.tlog").read_bytes()) // (8 + len(frames[0]))
    assert w.dropped > 0
    assert written + w.dropped == 500
