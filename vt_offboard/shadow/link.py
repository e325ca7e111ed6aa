"""The link that cannot command: shadow sends our HEARTBEAT, SET_MESSAGE_INTERVAL and
PARAM_REQUEST_READ, and nothing else (refused before it is encoded, counted, logged)."""

from __future__ import annotations

import collections
import logging
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from vt_offboard.mavlink.link import Link

log = logging.getLogger("vt_offboard.shadow")


def shadow_may_send(msg: Any) -> bool:
    """What shadow may send: our HEARTBEAT, SET_MESSAGE_INTERVAL, PARAM_REQUEST_READ."""
    kind = msg.get_type()
    if kind in ("HEARTBEAT", "PARAM_REQUEST_READ"):
        return True
    return bool(kind == "COMMAND_LONG" and msg.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL)


class ListenOnlyLink(Link):
    """A :class:`Link` that sends only what :func:`shadow_may_send` allows (anything else is
    refused before it is encoded, counted as ``tx_refused_shadow`` and logged) and hands every
    message received to ``tap`` (the autopilot's ATTITUDE_TARGET and POSITION_TARGET_LOCAL_NED,
    which :class:`~vt_offboard.mavlink.session.Session` does not keep with their timestamps)."""

    def __init__(self, *args: Any, tap: Callable[[Any], None] | None = None, **kw: Any) -> None:
        super().__init__(*args, **kw)
        self.tap = tap
        #: what was sent, by message (COMMAND_LONGs by command id)
        self.sent: collections.Counter[str] = collections.Counter()

    def send(self, msg: Any) -> bool:
        """Send ``msg`` if shadow may (False, counted and logged, otherwise)."""
        if not shadow_may_send(msg):
            self.counters["tx_refused_shadow"] += 1
            log.error("shadow refused to send %s: it commands nothing", msg.get_type())
            return False
        kind = msg.get_type()
        self.sent[f"{kind}({msg.command})" if kind == "COMMAND_LONG" else kind] += 1
        return super().send(msg)

    def recv(self, timeout_s: float) -> list[Any]:
        """:meth:`Link.recv`, each message shown to ``tap`` first."""
        msgs = super().recv(timeout_s)
        tap = self.tap
        if tap is not None:
            for m in msgs:
                tap(m)
        return msgs
