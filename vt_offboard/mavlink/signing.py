"""MAVLink 2 message signing: the key file, outgoing signatures, and the check of what arrives.

The spec (mavlink.io, "Message Signing"): a signed frame sets bit 0x01 of ``incompat_flags`` and
carries 13 more bytes: the link id (1 byte), a 48-bit timestamp in 10 µs units since
2015-01-01 00:00 GMT (little-endian), and the first 48 bits of
``SHA-256(secret_key + header + payload + CRC + link id + timestamp)``. The secret is 32 bytes.
A receiver keeps the last timestamp per stream ``(link id, system id, component id)`` and
refuses one that does not increase (a replay); a stream it has not seen is accepted unless its
timestamp is more than a minute behind the receiver's own.

Outgoing frames are signed by pymavlink's codec (``MAVLink.signing``; ``MAVLink_message.
sign_packet``). Incoming frames are checked here, not by pymavlink: pymavlink's
``check_signature`` stores a stream's timestamp *before* it compares the signature, so one
forged frame with a far-future timestamp would make every genuine frame after it look like a
replay (a denial of service by anyone on the network). Here the signature is checked first,
as the C library does (``mavlink_signature_check``), and only a genuine frame moves a stream's
timestamp.

Unsigned messages accepted while signing: ``RADIO_STATUS`` only. The spec names it as the
example of what a system may accept unsigned: a SiK telemetry radio injects it into the link
and cannot sign; it changes nothing the bridge does (it is not read). ArduPilot's
``accept_unsigned_callback`` accepts the same. Everything else unsigned is dropped and counted.

The key is never printed or logged (``LinkSecurity`` keeps it out of its ``repr``).
"""

from __future__ import annotations

import hashlib
import hmac
import logging
import stat
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from vt_offboard.errors import ConfigError

log = logging.getLogger("vt_offboard.signing")

#: 2015-01-01 00:00:00 GMT as UNIX time (s): the signing timestamp's epoch
SIGNING_EPOCH_UNIX_S = 1420070400
#: a new stream more than this far behind our timestamp is refused (10 µs units: one minute)
NEW_STREAM_WINDOW = 60 * 100_000
KEY_BYTES = 32
SIGNATURE_BYTES = 13  # link id (1) + timestamp (6) + signature (6)
#: message ids accepted unsigned while signing (see the module docstring)
ALLOW_UNSIGNED: frozenset[int] = frozenset({mavlink.MAVLINK_MSG_ID_RADIO_STATUS})


def timestamp_now(unix_s: float | None = None) -> int:
    """The signing timestamp of ``unix_s`` (default: now): 10 µs units since 2015-01-01 GMT."""
    t = time.time() if unix_s is None else unix_s
    return max(0, int((t - SIGNING_EPOCH_UNIX_S) * 100_000))


def parse_key(data: bytes, name: str = "--signing-key") -> bytes:
    """The 32-byte secret from a key file's bytes: 32 raw bytes, or 64 hex characters (with
    optional surrounding whitespace). ConfigError otherwise; the message never shows the key."""
    if len(data) == KEY_BYTES:
        key = bytes(data)
    else:
        text = data.strip()
        try:
            key = bytes.fromhex(text.decode("ascii")) if len(text) == 2 * KEY_BYTES else b""
        except (UnicodeDecodeError, ValueError):
            key = b""
        if len(key) != KEY_BYTES:
            raise ConfigError(
                f"{name}: {len(data)} bytes; a MAVLink 2 signing key is 32 raw bytes or "
                "64 hex characters"
            )
    if key == bytes(KEY_BYTES):
        raise ConfigError(f"{name}: an all-zero key (SETUP_SIGNING with it disables signing)")
    return key


def load_key(path: str | Path) -> bytes:
    """Read a key file (see :func:`parse_key`); warn when its group or others may read it."""
    p = Path(path)
    try:
        mode = p.stat().st_mode
        data = p.read_bytes()
    except OSError as exc:
        raise ConfigError(f"--signing-key {p}: {exc.strerror or exc}") from exc
    if not stat.S_ISREG(mode):
        raise ConfigError(f"--signing-key {p}: not a regular file")
    if mode & 0o077:
        log.warning(
            "--signing-key %s can be read by its group or others (mode %03o): chmod 600 it",
            p,
            stat.S_IMODE(mode),
        )
    return parse_key(data, f"--signing-key {p}")


@dataclass(frozen=True)
class LinkSecurity:
    """``fly``'s link options: the signing key (never in the repr), whether to send it to the
    autopilot first (SETUP_SIGNING), and the autopilot's system id if given."""

    signing_key: bytes | None = field(default=None, repr=False)
    setup_signing: bool = False
    target_system: int | None = None
    link_id: int = 0

    def __post_init__(self) -> None:
        if self.setup_signing and self.signing_key is None:
            raise ConfigError("--setup-signing needs --signing-key FILE (the key to send)")
        if self.target_system is not None and not 1 <= self.target_system <= 255:
            raise ConfigError(f"--target-system must be in 1..255, got {self.target_system}")


def sign_outgoing(mav: Any, key: bytes, link_id: int = 0) -> None:
    """Make pymavlink's codec ``mav`` sign every frame it packs, starting at the time now."""
    mav.signing.secret_key = key
    mav.signing.link_id = link_id
    mav.signing.timestamp = timestamp_now()
    mav.signing.sign_outgoing = True


class Verifier:
    """Checks incoming frames against one key (see the module docstring)."""

    def __init__(self, key: bytes, allow_unsigned: frozenset[int] = ALLOW_UNSIGNED) -> None:
        self._key = key
        self.allow_unsigned = allow_unsigned
        #: the last accepted timestamp per (link id, system id, component id)
        self.streams: dict[tuple[int, int, int], int] = {}
        #: our timestamp: the latest of the clock and of every accepted frame (10 µs units)
        self.timestamp = timestamp_now()

    def check(self, msgbuf: bytes | bytearray, msg_id: int) -> str | None:
        """None when the frame ``msgbuf`` (as received: header to signature) is accepted;
        otherwise why not: ``unsigned``, ``bad_signature`` or ``replayed``."""
        signed = len(msgbuf) > 10 and msgbuf[0] == 0xFD and msgbuf[2] & 0x01
        if not signed:
            return None if msg_id in self.allow_unsigned else "unsigned"
        if len(msgbuf) < 12 + SIGNATURE_BYTES:
            return "bad_signature"
        want = hashlib.sha256(self._key + bytes(msgbuf[:-6])).digest()[:6]
        if not hmac.compare_digest(want, bytes(msgbuf[-6:])):
            return "bad_signature"
        stamp = int.from_bytes(msgbuf[-12:-6], "little")
        stream = (msgbuf[-13], msgbuf[5], msgbuf[6])
        last = self.streams.get(stream)
        if last is None:
            if stamp + NEW_STREAM_WINDOW < max(self.timestamp, timestamp_now()):
                return "replayed"
        elif stamp <= last:
            return "replayed"
        self.streams[stream] = stamp
        self.timestamp = max(self.timestamp, stamp)
        return None
