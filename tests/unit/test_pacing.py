"""Writes paced at a serial link's rate (vt_offboard.mavlink.pacing), worked by hand at 57600
baud: 5760 B/s, a 51-byte SET_ATTITUDE_TARGET takes 51 / 5760 s = 8.854 ms of the line, and the
256-byte burst is 44.44 ms of it."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import common as mavlink

from vt_offboard.mavlink.pacing import SendPacer, message_id

MAV = mavlink.MAVLink(None, srcSystem=245, srcComponent=191)


def _setpoint(thrust: float) -> bytes:
    return bytes(
        MAV.set_attitude_target_encode(0, 1, 1, 128, [1, 0, 0, 0], 0, 0, 0, thrust).pack(MAV)
    )


def _heartbeat() -> bytes:
    return bytes(MAV.heartbeat_encode(18, 8, 0, 0, 4).pack(MAV))


def test_the_message_id_is_read_from_the_header() -> None:
    assert message_id(_setpoint(0.5)) == 82
    assert message_id(_heartbeat()) == 0
    assert message_id(b"\x00\x01") == -1


def test_a_burst_goes_out_then_the_newest_setpoint_waits_alone() -> None:
    frame = _setpoint(0.5)
    assert len(frame) == 51  # MAVLink 2, trailing zero bytes of the payload truncated? no:
    # (the thrust is the last field, non-zero: the whole 39-byte payload + 10 + 2)
    pacer = SendPacer(57600 / 10, burst_bytes=256)
    written = []
    for k in range(10):  # ten setpoints at once
        pacer.offer(_setpoint(0.40 + k / 100))
        written += pacer.due(0.0)
    # 5 frames fit in the burst: the 5th ends 5 × 8.854 = 44.27 ms ≤ 44.44 ms; a 6th would not
    assert len(written) == 5
    assert [f[-3] for f in written] == [_setpoint(0.40 + k / 100)[-3] for k in range(5)]
    # the 6th to 10th replaced one another: one waits, the newest (0.49)
    assert len(pacer) == 1 and pacer.replaced == 4
    # it may go when the line's backlog is down to the burst: 6 × 8.854 − 44.44 = 8.68 ms
    due = pacer.next_due_s(0.0)
    assert due == pytest.approx(6 * 51 / 5760 - 256 / 5760, abs=1e-9)
    assert pacer.due(due - 1e-4) == []
    (last,) = pacer.due(due)
    assert last == _setpoint(0.49)


def test_other_frames_are_never_replaced_and_keep_their_order() -> None:
    pacer = SendPacer(5760.0, burst_bytes=60)
    pacer.offer(_setpoint(0.5))
    assert [message_id(f) for f in pacer.due(0.0)] == [82]  # an idle line: it goes
    pacer.offer(_heartbeat())
    pacer.offer(_setpoint(0.6))
    pacer.offer(_heartbeat())
    pacer.offer(_setpoint(0.7))  # replaces the waiting 0.6, in its place
    assert pacer.due(0.0) == []  # 51 B on the line + 21 B would be 72 B > the 60 B burst
    # each second the line is idle again: what fits in 60 B goes, in order
    rest = [f for t in (1.0, 2.0, 3.0) for f in pacer.due(t)]
    assert [message_id(f) for f in rest] == [0, 82, 0]
    assert rest[1] == _setpoint(0.7) and pacer.replaced == 1
