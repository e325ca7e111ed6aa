"""ArduPilot's EKF_STATUS_REPORT (msg 193, ardupilotmega only) through a link whose codec knows
``common``: packed by pymavlink's ardupilotmega dialect (the independent side), over the socket-
free transport of test_codec; a frame with a flipped payload bit, and an ardupilotmega message
we do not read, stay unknown."""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as apm

from tests.unit.test_codec import KEY, _Datagrams
from vt_offboard.mavlink.link import Link
from vt_offboard.mavlink.signing import timestamp_now

FLAGS = apm.EKF_ATTITUDE | apm.EKF_VELOCITY_HORIZ | apm.EKF_POS_HORIZ_ABS | apm.EKF_GPS_GLITCHING


def _ap(key: bytes | None = None) -> apm.MAVLink:
    mav = apm.MAVLink(None, srcSystem=1, srcComponent=1)
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.link_id = 0
        mav.signing.sign_outgoing = True
        mav.signing.timestamp = timestamp_now()  # a new stream far behind ours is refused
    return mav


def _ekf_frame(mav: apm.MAVLink, flags: int = FLAGS) -> bytes:
    return bytes(mav.ekf_status_report_encode(flags, 0.25, 0.5, 0.125, 0.0625, 0.0).pack(mav))


def _recv(link: Link, *datagrams: bytes) -> list[object]:
    t = link.transport
    assert isinstance(t, _Datagrams)
    for d in datagrams:
        t.queue.append((d, ("127.0.0.1", 14580)))
    return link.recv(0.0)


def test_ekf_status_report_is_decoded_on_both_paths() -> None:
    for fast in (True, False):
        link = Link(_Datagrams(), fast_codec=fast)
        (m,) = _recv(link, _ekf_frame(_ap()))
        assert m.get_type() == "EKF_STATUS_REPORT"  # type: ignore[attr-defined]
        assert m.flags == FLAGS  # type: ignore[attr-defined]
        assert m.pos_horiz_variance == 0.5  # type: ignore[attr-defined]
        assert m.get_srcSystem() == 1  # type: ignore[attr-defined]
        assert link.counters["rx_unknown"] == 0 and link.counters["rx"] == 1


def test_a_corrupted_frame_and_other_ardupilot_messages_stay_unknown() -> None:
    mav = _ap()
    bad = bytearray(_ekf_frame(mav))
    bad[12] ^= 0x01  # a payload bit: the CRC no longer matches
    other = bytes(mav.meminfo_encode(1000, 2000).pack(mav))  # ardupilotmega, not read
    link = Link(_Datagrams())
    assert _recv(link, bytes(bad), other) == []
    assert link.counters["rx_unknown"] == 2


def test_signed_ekf_status_report_passes_the_links_verifier() -> None:
    link = Link(_Datagrams(), signing_key=KEY)
    (m,) = _recv(link, _ekf_frame(_ap(KEY)))
    assert m.get_type() == "EKF_STATUS_REPORT"  # type: ignore[attr-defined]
    assert link.counters["rx_signed"] == 1
    wrong = Link(_Datagrams(), signing_key=bytes(32))
    assert _recv(wrong, _ekf_frame(_ap(KEY))) == []
    assert wrong.counters["rx_bad_signature"] == 1
