"""Connection strings as pymavlink and MAVSDK users write them (issue 20): each accepted form
parses to the endpoint written out by hand here; each malformed one is one ConfigError line that
names the fault and the accepted forms, never Python's own unpacking or int() message. Parsing
opens nothing: a serial device is only stat-ed (``/dev/null`` and ptys are real character
devices, a tmp file is not)."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import pytest

from vt_offboard.errors import ConfigError
from vt_offboard.mavlink.link import Endpoint, open_transport, parse_connection

_BY_ID = "/dev/serial/by-id/usb-3D_Robotics_PX4_FMU_v2.x_0-if00"


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        # pymavlink's forms
        ("udpin:0.0.0.0:14540", Endpoint("udpin", host="0.0.0.0", port=14540)),
        ("udp:127.0.0.1:14550", Endpoint("udpin", host="127.0.0.1", port=14550)),
        ("udpin::0", Endpoint("udpin", host="0.0.0.0", port=0)),
        ("udpout:127.0.0.1:14580", Endpoint("udpout", host="127.0.0.1", port=14580)),
        ("tcp:127.0.0.1:5760", Endpoint("tcp", host="127.0.0.1", port=5760)),
        # MAVSDK's forms: udp:// listens, the empty host is every interface
        ("udp://:14540", Endpoint("udpin", host="0.0.0.0", port=14540)),
        ("udpin://0.0.0.0:14540", Endpoint("udpin", host="0.0.0.0", port=14540)),
        ("udpout://10.0.0.2:14580", Endpoint("udpout", host="10.0.0.2", port=14580)),
        ("tcp://localhost:5760", Endpoint("tcp", host="localhost", port=5760)),
        ("tcpout://localhost:5760", Endpoint("tcp", host="localhost", port=5760)),
        # serial: /dev paths need not exist yet (the radio may be unplugged: the open says so)
        ("/dev/ttyACM0,921600", Endpoint("serial", device="/dev/ttyACM0", baud=921600)),
        ("/dev/ttyUSB0:57600", Endpoint("serial", device="/dev/ttyUSB0", baud=57600)),
        ("/dev/ttyUSB0", Endpoint("serial", device="/dev/ttyUSB0", baud=57600)),
        ("serial:///dev/ttyUSB0:57600", Endpoint("serial", device="/dev/ttyUSB0", baud=57600)),
        ("serial:///dev/ttyUSB0", Endpoint("serial", device="/dev/ttyUSB0", baud=57600)),
        (f"{_BY_ID},115200", Endpoint("serial", device=_BY_ID, baud=115200)),
        ("/dev/null,115200", Endpoint("serial", device="/dev/null", baud=115200)),  # a chr dev
    ],
)
def test_accepted_forms_parse_to_the_hand_written_endpoint(text: str, expected: Endpoint) -> None:
    assert parse_connection(text) == expected


def test_serial_capacity_is_ten_bits_a_byte_and_udp_is_unlimited() -> None:
    assert parse_connection("/dev/ttyUSB0:57600").link_bytes_per_s == 5760.0  # 8N1: 10 bits
    assert parse_connection("udp://:14540").link_bytes_per_s is None


@pytest.fixture
def pty_link(tmp_path: Path) -> Iterator[Path]:
    """A symlink in a tmp dir to a pty's slave: a character device outside /dev by name."""
    master, slave = os.openpty()
    link = tmp_path / "radio"
    link.symlink_to(os.ttyname(slave))
    try:
        yield link
    finally:
        os.close(master)
        os.close(slave)


def test_a_symlink_to_a_pty_is_a_serial_device(pty_link: Path) -> None:
    assert parse_connection(f"{pty_link},921600") == Endpoint(
        "serial", device=str(pty_link), baud=921600
    )
    assert parse_connection(str(pty_link)) == Endpoint("serial", device=str(pty_link), baud=57600)


def _refusal(text: str) -> str:
    with pytest.raises(ConfigError) as info:
        parse_connection(text)
    msg = str(info.value)
    assert "\n" not in msg
    assert "accepted:" in msg
    assert "udp://[HOST]:PORT" in msg
    assert "serial://DEVICE[:BAUD]" in msg
    for python_speak in ("unpack", "invalid literal", "Traceback"):
        assert python_speak not in msg
    return msg


@pytest.mark.parametrize(
    ("text", "why"),
    [
        ("udpin:host", "no port"),
        ("udpin:h:notaport", "port 'notaport' is not a number"),
        ("udpin:0.0.0.0:70000", "port 70000 out of range"),
        ("udpout:127.0.0.1:0", "port 0 out of range"),
        ("udpout::14580", "no host"),
        ("tcp://:5760", "no host"),
        ("udp://:-1", "port '-1' is not a number"),
        ("ftp:host:21", "unknown scheme 'ftp'"),
        ("http://host:80", "unknown scheme 'http://'"),
        ("tcpin://0.0.0.0:5760", "unknown scheme 'tcpin://'"),
        ("localhost", "not a known form"),
        ("", "not a known form"),
        ("/dev/ttyUSB0,fast", "baud 'fast' is not a number"),
        ("/dev/ttyUSB0,0", "baud 0 out of range"),
        ("serial://", "no serial device"),
    ],
)
def test_malformed_strings_are_one_line_naming_the_fault(text: str, why: str) -> None:
    assert why in _refusal(text)


def test_a_path_that_is_not_a_character_device_is_refused(tmp_path: Path) -> None:
    regular = tmp_path / "notatty"
    regular.write_bytes(b"")
    assert "exists but is not a character device" in _refusal(f"{regular},57600")
    assert "exists but is not a character device" in _refusal(str(tmp_path))  # a directory
    assert "no such device" in _refusal(f"{tmp_path / 'absent'},57600")


def test_open_transport_refuses_before_opening_anything() -> None:
    with pytest.raises(ConfigError, match="port 70000 out of range"):
        open_transport("udp://:70000")
