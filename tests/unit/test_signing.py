"""MAVLink 2 signing by hand: the key file, our signatures checked by pymavlink's own
verifier (an independent implementation), and our verifier's refusals, each on a frame whose
fault is known (tampered, replayed, stale new stream, forged with a future timestamp)."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.cli import main as mock_main
from sitl_mock.cli import read_signing_key
from vt_offboard.bridge import FlyConfig
from vt_offboard.cli import main
from vt_offboard.errors import ConfigError
from vt_offboard.mavlink.link import Link, UdpIn
from vt_offboard.mavlink.signing import (
    LinkSecurity,
    Verifier,
    load_key,
    parse_key,
    sign_outgoing,
    timestamp_now,
)

KEY = bytes(range(1, 33))


def _signed(key: bytes, ts: int, system_id: int = 1, link_id: int = 0, **kw: Any) -> bytearray:
    """A HEARTBEAT signed by pymavlink's codec at timestamp ``ts``."""
    mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=1)
    mav.signing.secret_key, mav.signing.sign_outgoing = key, True
    mav.signing.link_id, mav.signing.timestamp = link_id, ts
    return bytearray(mav.heartbeat_encode(2, 12, kw.get("base_mode", 0), 0, 4).pack(mav))


def test_key_files_raw_and_hex_and_the_sizes_refused(tmp_path: Path) -> None:
    assert parse_key(KEY) == KEY
    assert parse_key(KEY.hex().encode() + b"\n") == KEY
    assert parse_key(KEY.hex().upper().encode()) == KEY
    for bad in (KEY[:31], KEY + b"\0", KEY.hex()[:-1].encode(), b"z" * 64, b""):
        with pytest.raises(ConfigError, match="32 raw bytes or 64 hex characters") as err:
            parse_key(bad)
        assert KEY.hex() not in str(err.value) and KEY.hex()[:-1] not in str(err.value)
    with pytest.raises(ConfigError, match="all-zero"):
        parse_key(bytes(32))
    # the mock's own reader agrees
    p = tmp_path / "k"
    p.write_bytes(KEY.hex().encode())
    assert read_signing_key(p) == KEY
    p.write_bytes(KEY[:20])
    with pytest.raises(ValueError, match="20 bytes"):
        read_signing_key(p)


def test_a_readable_key_file_is_warned_about(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    p = tmp_path / "key"
    p.write_bytes(KEY)
    p.chmod(0o600)
    with caplog.at_level(logging.WARNING):
        assert load_key(p) == KEY
    assert not caplog.records
    p.chmod(0o644)
    with caplog.at_level(logging.WARNING):
        assert load_key(p) == KEY
    assert "chmod 600" in caplog.text and "644" in caplog.text
    assert KEY.hex() not in caplog.text


def test_the_cli_refuses_a_bad_key_file_with_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    p = tmp_path / "short.key"
    p.write_bytes(b"0123456789abcdef")
    p.chmod(0o600)
    rc = main(["fly", "--connect", "udpout:127.0.0.1:9", "--signing-key", str(p)])
    err = capsys.readouterr().err
    assert rc == 2
    assert "16 bytes; a MAVLink 2 signing key is 32 raw bytes or 64 hex characters" in err
    assert "0123456789abcdef" not in err
    assert main(["fly", "--connect", "udpout:127.0.0.1:9", "--setup-signing"]) == 2
    assert "--setup-signing needs --signing-key" in capsys.readouterr().err
    assert mock_main(["--signing-key", str(p), "--bind", "127.0.0.1:0"]) == 2
    assert "16 bytes" in capsys.readouterr().err


def test_the_key_is_in_no_repr() -> None:
    sec = LinkSecurity(signing_key=KEY)
    for text in (repr(sec), repr(FlyConfig(security=sec))):
        assert KEY.hex() not in text and repr(KEY) not in text


def test_our_signature_is_accepted_by_pymavlinks_verifier() -> None:
    udp = UdpIn("127.0.0.1", 0)
    link = Link(udp, signing_key=KEY, link_id=3)
    try:
        msg = link.mav.heartbeat_encode(18, 8, 0, 0, 4)
        frame = bytes(msg.pack(link.mav))
    finally:
        link.close()
    assert frame[2] & 0x01 and frame[-13] == 3
    rx = mavlink.MAVLink(None)
    rx.signing.secret_key = KEY
    rx.signing.allow_unsigned_callback = lambda _mav, _id: False  # signed or nothing
    (m,) = rx.parse_buffer(frame) or []
    assert m.get_type() == "HEARTBEAT" and m.get_signed()
    # the same frame with one payload bit flipped fails pymavlink's check too
    bad = bytearray(frame)
    bad[12] ^= 0x01
    rx2 = mavlink.MAVLink(None)
    rx2.signing.secret_key = KEY
    rx2.signing.allow_unsigned_callback = lambda _mav, _id: False
    with pytest.raises(Exception, match=r"signature|CRC"):
        rx2.parse_buffer(bytes(bad))


def test_the_verifier_accepts_pymavlinks_signatures_and_refuses_each_fault() -> None:
    v = Verifier(KEY)
    hb = mavlink.MAVLINK_MSG_ID_HEARTBEAT
    now = timestamp_now()
    assert v.check(_signed(KEY, now), hb) is None
    assert v.check(_signed(KEY, now), hb) == "replayed"  # the same timestamp again
    assert v.check(_signed(KEY, now - 5), hb) == "replayed"
    assert v.check(_signed(KEY, now + 1), hb) is None
    assert v.check(_signed(KEY[::-1], now + 2), hb) == "bad_signature"
    tampered = _signed(KEY, now + 3)
    tampered[10] ^= 0x80  # the payload, after signing
    assert v.check(tampered, hb) == "bad_signature"
    unsigned = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    assert v.check(unsigned.heartbeat_encode(2, 12, 0, 0, 4).pack(unsigned), hb) == "unsigned"
    radio = unsigned.radio_status_encode(200, 180, 50, 0, 0, 0, 0).pack(unsigned)
    assert v.check(radio, mavlink.MAVLINK_MSG_ID_RADIO_STATUS) is None
    # streams are per (link, system, component): another link id starts its own
    assert v.check(_signed(KEY, now + 1, link_id=1), hb) is None
    assert v.check(_signed(KEY, now + 1, system_id=2), hb) is None
    # a new stream more than a minute behind us is a recording
    assert v.check(_signed(KEY, now - 61 * 100_000, link_id=7), hb) == "replayed"
    assert v.check(_signed(KEY, now - 30 * 100_000, link_id=8), hb) is None


def test_a_forged_future_timestamp_does_not_lock_out_the_genuine_stream() -> None:
    """pymavlink stores a stream's timestamp before it checks the signature: one forged frame
    from the future and the genuine ones after it are refused as replays. Ours checks first."""
    now = timestamp_now()
    forged, genuine = _signed(KEY[::-1], now + 10**9), _signed(KEY, now + 1)
    v = Verifier(KEY)
    assert v.check(_signed(KEY, now), mavlink.MAVLINK_MSG_ID_HEARTBEAT) is None
    assert v.check(forged, mavlink.MAVLINK_MSG_ID_HEARTBEAT) == "bad_signature"
    assert v.check(genuine, mavlink.MAVLINK_MSG_ID_HEARTBEAT) is None
    # pymavlink's own verifier, for the record, is locked out
    rx = mavlink.MAVLink(None)
    rx.signing.secret_key = KEY
    rx.robust_parsing = True
    for frame in (_signed(KEY, now), forged, genuine):
        rx.parse_buffer(bytes(frame))
    assert rx.signing.goodsig_count == 1 and rx.signing.badsig_count == 2


def test_sending_keeps_the_timestamp_increasing_and_ahead_of_what_we_accepted() -> None:
    mav = mavlink.MAVLink(None, srcSystem=245, srcComponent=191)
    sign_outgoing(mav, KEY)
    t0 = mav.signing.timestamp
    assert abs(t0 - timestamp_now()) < 100_000  # within a second of the clock
    stamps = []
    for _ in range(3):
        frame = mav.heartbeat_encode(18, 8, 0, 0, 4).pack(mav)
        stamps.append(int.from_bytes(frame[-12:-6], "little"))
    assert stamps == [t0, t0 + 1, t0 + 2]
