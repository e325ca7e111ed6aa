"""The few ardupilotmega-only messages the bridge reads, on a link whose codec knows ``common``.

The codec (:mod:`vt_offboard.mavlink.codec`) and pymavlink's parser in :class:`Link` are built on
pymavlink's ``common`` dialect, which has no EKF_STATUS_REPORT (msg 193, ``ardupilotmega.xml``):
pymavlink's parser hands such a frame over as ``UNKNOWN_193`` (its whole frame in the message's
buffer, the CRC unchecked, for want of the message's CRC extra). :func:`decode_extra` decodes
those few ids with the ardupilotmega dialect's own ``MAVLink.decode``: length and CRC (with the
message's CRC extra) checked there, the message object the ardupilotmega dialect's. Every other
unknown id stays unknown (counted as ``rx_unknown``), as before; signatures are the link's
:class:`~vt_offboard.mavlink.signing.Verifier`'s (this decoder has no key, so checks none).
"""

from __future__ import annotations

from typing import Any

from pymavlink.dialects.v20 import ardupilotmega

#: The ardupilotmega-only message ids decoded (EKF_STATUS_REPORT: ArduPilot's estimator health).
EXTRA_IDS = frozenset({ardupilotmega.MAVLINK_MSG_ID_EKF_STATUS_REPORT})

_DECODER = ardupilotmega.MAVLink(None)


def decode_extra(msg: Any) -> Any | None:
    """The ardupilotmega message a ``UNKNOWN_<id>`` message of :data:`EXTRA_IDS` holds, or None
    (another id, or a frame whose length or CRC is wrong)."""
    kind: str = msg.get_type()
    if not kind.startswith("UNKNOWN_") or int(kind[8:]) not in EXTRA_IDS:
        return None
    try:
        return _DECODER.decode(bytearray(msg.get_msgbuf()))
    except (ardupilotmega.MAVError, ValueError, IndexError):
        return None
