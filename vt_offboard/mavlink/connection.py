"""Connection strings, as pymavlink and MAVSDK users write them, and the transport each opens.

``udpin:0.0.0.0:14540``, ``udp://:14540`` or ``udpin://0.0.0.0:14540`` (listen; answer the
sender, as PX4 SITL's offboard port expects, until the autopilot's HEARTBEAT pins the peer, see
:meth:`~vt_offboard.mavlink.link.Link.pin`), ``udpout:127.0.0.1:14580`` or ``udpout://...``
(send first), ``tcp:127.0.0.1:5760`` or ``tcp://...``, and serial ``/dev/ttyACM0,921600``,
``/dev/ttyUSB0:57600``, ``serial:///dev/ttyUSB0:57600`` or any character device (a
``/dev/serial/by-id/...`` link, a pty), 57600 baud by default (needs the ``serial`` extra,
pyserial). :func:`parse_connection` checks a string (one ConfigError line naming what is wrong
and what is accepted); :func:`open_transport` opens it (:mod:`vt_offboard.mavlink.transport`).
"""

from __future__ import annotations

import os
import stat
from dataclasses import dataclass

from vt_offboard.errors import ConfigError, LinkError
from vt_offboard.mavlink.transport import Serial, Tcp, Transport, UdpIn, UdpOut

#: What ``open_transport`` accepts, for the error that refuses anything else.
CONNECTION_FORMS = (
    "udpin:HOST:PORT, udp:HOST:PORT, udp://[HOST]:PORT, udpin://HOST:PORT (listen); "
    "udpout:HOST:PORT, udpout://HOST:PORT (send first); tcp:HOST:PORT, tcp://HOST:PORT; "
    "serial DEVICE[,BAUD], DEVICE[:BAUD] or serial://DEVICE[:BAUD] (DEVICE a character "
    "device such as /dev/ttyACM0; default 57600 baud)"
)

DEFAULT_BAUD = 57600
_MAX_BAUD = 20_000_000


@dataclass(frozen=True, slots=True)
class Endpoint:
    """A parsed connection string: ``kind`` is ``udpin``, ``udpout``, ``tcp`` or ``serial``;
    ``host``/``port`` for the network kinds, ``device``/``baud`` for serial."""

    kind: str
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 0

    @property
    def link_bytes_per_s(self) -> float | None:
        """The link's capacity: a UART's 10 bits a byte (8N1) for serial; None (unlimited) for
        the network kinds."""
        return self.baud / 10 if self.kind == "serial" else None


# scheme -> (kind, the lowest port: 0 lets a listener take an ephemeral one)
_NET_SCHEMES = {
    "udpin": ("udpin", 0),
    "udp": ("udpin", 0),  # pymavlink's udp: listens
    "udpout": ("udpout", 1),
    "tcp": ("tcp", 1),
}
#: MAVSDK's URL schemes: ``udp://`` listens as MAVSDK's does; ``tcp://``/``tcpout://`` connect
_URL_SCHEMES = {**_NET_SCHEMES, "tcpout": ("tcp", 1)}


def _bad(connection: str, why: str) -> ConfigError:
    return ConfigError(f"connection {connection!r}: {why}; accepted: {CONNECTION_FORMS}")


def _port(connection: str, text: str, lowest: int) -> int:
    if not text.isdigit():
        raise _bad(connection, f"port {text!r} is not a number")
    port = int(text)
    if not lowest <= port <= 65535:
        raise _bad(connection, f"port {port} out of range ({lowest}..65535)")
    return port


def _serial(connection: str, spec: str) -> Endpoint:
    """``DEVICE``, ``DEVICE,BAUD`` or ``DEVICE:BAUD`` (a baud is digits after the last comma
    or colon) → a serial endpoint; the device must be a character device where it exists."""
    device, baud_text = spec, ""
    for sep in (",", ":"):
        head, found, tail = spec.rpartition(sep)
        if found and head:
            device, baud_text = head, tail
            break
    if baud_text and not baud_text.isdigit():
        raise _bad(connection, f"baud {baud_text!r} is not a number")
    baud = int(baud_text) if baud_text else DEFAULT_BAUD
    if not 1 <= baud <= _MAX_BAUD:
        raise _bad(connection, f"baud {baud} out of range (1..{_MAX_BAUD})")
    if not device:
        raise _bad(connection, "no serial device")
    try:
        mode = os.stat(device).st_mode  # follows symlinks: /dev/serial/by-id/..., a pty's link
    except FileNotFoundError:
        mode = None
    except OSError as exc:
        raise _bad(connection, f"cannot inspect {device}: {exc.strerror}") from exc
    if mode is not None and not stat.S_ISCHR(mode):
        raise _bad(connection, f"{device} exists but is not a character device")
    if mode is None and not device.startswith(("/dev/", "COM")):
        raise _bad(connection, f"no such device {device}")
    return Endpoint("serial", device=device, baud=baud)


def parse_connection(connection: str) -> Endpoint:
    """The endpoint a connection string names (the forms of :data:`CONNECTION_FORMS`), or one
    ConfigError line that says what is wrong and what is accepted. Touches no socket; a serial
    device is only ``stat``-ed (a missing ``/dev/...`` is left to the open: a radio unplugged
    is a link error, not a typo)."""
    text = connection.strip()
    scheme, sep, rest = text.partition(":")
    if sep and rest.startswith("//"):  # MAVSDK's URL forms
        rest = rest[2:]
        if scheme == "serial":
            return _serial(connection, rest)
        net = _URL_SCHEMES.get(scheme)
    elif sep and scheme in _NET_SCHEMES:  # pymavlink's forms
        net = _NET_SCHEMES[scheme]
    elif text.startswith(("/", ".", "COM")) or os.path.exists(text.partition(",")[0]):
        return _serial(connection, text)
    else:
        raise _bad(connection, f"unknown scheme {scheme!r}" if sep else "not a known form")
    if net is None:
        raise _bad(connection, f"unknown scheme {scheme + '://'!r}")
    kind, lowest = net
    host, sep, port_text = rest.rpartition(":")
    if not sep:
        raise _bad(connection, "no port (HOST:PORT)")
    if not host:
        if kind != "udpin":
            raise _bad(connection, "no host (HOST:PORT)")
        host = "0.0.0.0"  # listen on every interface, as MAVSDK's udp://:14540
    return Endpoint(kind, host=host, port=_port(connection, port_text, lowest))


def open_transport(connection: str) -> Transport:
    """A transport from a connection string (see :func:`parse_connection`): ConfigError for a
    malformed one, LinkError when it cannot be opened."""
    ep = parse_connection(connection)
    try:
        if ep.kind == "udpin":
            return UdpIn(ep.host, ep.port)
        if ep.kind == "udpout":
            return UdpOut(ep.host, ep.port)
        if ep.kind == "tcp":
            return Tcp(ep.host, ep.port)
        return Serial(ep.device, ep.baud)
    except (ConfigError, LinkError):
        raise
    except OSError as exc:
        raise LinkError(f"cannot open {connection}: {exc}") from exc
    except (ValueError, OverflowError) as exc:  # e.g. a host name the resolver refuses
        raise _bad(connection, str(exc)) from exc
