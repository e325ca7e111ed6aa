"""Stop requests: SIGINT (Ctrl-C), SIGTERM and SIGHUP recorded, never raised into running code.

A signal handler that raises (Python's default KeyboardInterrupt) interrupts whatever bytecode
happens to run: a receive loop, a command wait, a log writer, a ``try`` that catches broadly.
There it is lost or leaves the process mid-step. This handler only records the request; every
wait of the bridge (:meth:`vt_offboard.mavlink.session.Session.spin`, discovery) looks at it
within one loop period, and the flight's sequence decides what the request means where it is:

- before arming: stop, commanding nothing;
- armed: the hand-over (land or hold, streaming a safe setpoint until the autopilot confirms);
- a second request during the hand-over is noted and changes nothing;
- a third within :data:`FORCE_WINDOW_S` of the first of the three forces the exit: nothing more
  is sent and the vehicle is left to the autopilot's own offboard-loss failsafe (PX4:
  COM_OF_LOSS_T, then COM_OBL_RC_ACT; ArduPilot: GUID_TIMEOUT, then level and hold altitude).

Standard library only: the console script installs it before anything slow is imported, so a
Ctrl-C in the first seconds of ``vt-offboard`` is a request too, not a traceback.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
import time
from collections.abc import Callable, Iterator
from types import FrameType

#: the signals that ask the bridge to stop
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
#: three requests within this many seconds (of the local clock) force the exit
FORCE_WINDOW_S = 2.0
#: after a forced exit was asked for, the process ends this long later whatever it is doing (s):
#: the backstop for a wait that does not come back (the user asked to leave, three times)
FORCE_BACKSTOP_S = 3.0
#: the exit code of a forced exit (documented with the others in :mod:`vt_offboard.cli`)
EXIT_FORCED = 8


class StopRequest:
    """What the user asked for, by signal: how many requests, when, and which signal."""

    def __init__(self, say: Callable[[str], None] | None = None) -> None:
        #: what the user is told at once, on each request (the console script: stderr)
        self.say = say if say is not None else (lambda _text: None)
        self.times: list[float] = []
        self.names: list[str] = []
        self._backstop: threading.Timer | None = None

    @property
    def requested(self) -> bool:
        """At least one stop request arrived."""
        return bool(self.times)

    @property
    def count(self) -> int:
        """How many requests arrived."""
        return len(self.times)

    @property
    def forced(self) -> bool:
        """Three requests within :data:`FORCE_WINDOW_S`: leave now, send nothing more."""
        t = self.times
        return len(t) >= 3 and t[-1] - t[-3] <= FORCE_WINDOW_S

    @property
    def reason(self) -> str:
        """The first request, as a user reads it (``stopped by SIGINT (Ctrl-C)``)."""
        if not self.names:
            return ""
        name = self.names[0]
        return f"stopped by {name}" + (" (Ctrl-C)" if name == "SIGINT" else "")

    def record(self, name: str, now_s: float | None = None) -> None:
        """One request (the signal's name) at the local monotonic time ``now_s``."""
        self.times.append(time.monotonic() if now_s is None else now_s)
        self.names.append(name)
        if self.count == 1:
            self.say(f"vt-offboard: {name}: stopping (the vehicle is handed over if it is armed)")
        elif self.forced:
            self.say(
                f"vt-offboard: {name} a third time: forced exit, nothing more is sent; the "
                "autopilot's offboard-loss failsafe takes the vehicle"
            )
            self._arm_backstop()
        else:
            self.say(
                f"vt-offboard: {name} again: noted, the hand-over goes on (a third forces exit)"
            )

    def _arm_backstop(self) -> None:
        if self._backstop is None:
            self._backstop = threading.Timer(FORCE_BACKSTOP_S, os._exit, (EXIT_FORCED,))
            self._backstop.daemon = True
            self._backstop.start()

    def cancel_backstop(self) -> None:
        """The process is leaving on its own: no need for the backstop."""
        if self._backstop is not None:
            self._backstop.cancel()

    def handler(self, signum: int, _frame: FrameType | None) -> None:
        """The signal handler: record, raise nothing."""
        self.record(signal.Signals(signum).name)


@contextlib.contextmanager
def handling_stop_signals(stop: StopRequest) -> Iterator[StopRequest]:
    """Install ``stop``'s handler for :data:`STOP_SIGNALS` (main thread only: elsewhere it
    changes nothing) and restore the previous handlers after."""
    old: dict[signal.Signals, object] = {}
    if threading.current_thread() is threading.main_thread():
        for sig in STOP_SIGNALS:
            old[sig] = signal.signal(sig, stop.handler)
    try:
        yield stop
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)  # type: ignore[arg-type]
        stop.cancel_backstop()
