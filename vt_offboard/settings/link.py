"""``[link]``: the MAVLink connection's settings: where, how long to wait, the capacity, signing
(:class:`LinkSettings`)."""

from __future__ import annotations

import typing
from dataclasses import dataclass
from typing import ClassVar

from sitl_mock.declare import setting
from vt_offboard.settings.base import Checked

if typing.TYPE_CHECKING:
    from vt_offboard.mavlink.signing import LinkSecurity


@dataclass(frozen=True)
class LinkSettings(Checked):
    """The MAVLink connection of ``fly``."""

    TITLE: ClassVar[str] = "flight"

    connect: str = setting(
        "udpin:0.0.0.0:14540",
        "connection: pymavlink's udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, "
        "/dev/ttyACM0,921600 or /dev/ttyUSB0:57600 (any character device, symlinks such as "
        "/dev/serial/by-id/... included), or MAVSDK's udp://:14540, udpin://0.0.0.0:14540, "
        "serial:///dev/ttyUSB0:57600",
    )
    heartbeat_wait_s: float = setting(
        10.0, "how long to wait for the autopilot's first HEARTBEAT", "s", gt=0, le=3600
    )
    link_bytes_per_s: float | None = setting(
        None,
        "the link's capacity where the connection does not say it (UDP through a telemetry "
        "radio bridge): the setpoint and stream rates are planned to use at most 60 %% of it "
        "each way (default: a serial port's baud / 10; UDP unlimited)",
        "B/s",
        ge=100,
        le=1e9,
    )
    signing_key: str | None = setting(
        None,
        "MAVLink 2 signing key file (32 raw bytes or 64 hex characters; chmod 600): sign "
        "everything sent, drop (and count) what arrives unsigned, badly signed or replayed "
        "(RADIO_STATUS excepted)",
        metavar="FILE",
    )
    setup_signing: bool = setting(
        False,
        "first send the key to the autopilot (SETUP_SIGNING; ArduPilot, not PX4 v1.16), over a "
        "link you trust, then fly signed",
    )
    target_system: int | None = setting(
        None,
        "the autopilot's MAVLink system id (none: the first autopilot HEARTBEAT's)",
        ge=1,
        le=255,
        metavar="ID",
    )

    def link_security(self) -> LinkSecurity:
        """The bridge's :class:`~vt_offboard.mavlink.signing.LinkSecurity`: the key read from
        its file (ConfigError, exit 2, when it cannot be read or is not a key)."""
        from vt_offboard.mavlink.signing import LinkSecurity, load_key  # noqa: PLC0415

        return LinkSecurity(
            signing_key=load_key(self.signing_key) if self.signing_key else None,
            setup_signing=self.setup_signing,
            target_system=self.target_system,
        )
