"""The live view: a Foxglove WebSocket server fed with the flight log's rows while flying.

The control loop hands each row to :meth:`LiveView.offer`, which appends it to a bounded deque
and returns: when the publisher thread is behind and the deque is full, the oldest row is
dropped (a viewer wants the newest state) and counted, and the loop never waits. The publisher
thread wakes every :data:`POLL_S`, takes the rows and publishes them on
:class:`~vt_offboard.viewer.channels.FlightChannels` (the MCAP file's channels), skipping the
channels no viewer subscribes to, and yielding the interpreter between rows so that the loop's
thread, when it wakes, waits for one row's work at most rather than a whole switch interval.
The SDK server keeps its own bounded backlog per client (it drops the oldest for a slow one).

``replay --live`` plays a log through the same view at its own pace (:func:`play_log`).
"""

from __future__ import annotations

import collections
import logging
import math
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from vt_offboard.errors import ConfigError
from vt_offboard.flightlog import COLUMNS, FlightLog
from vt_offboard.viewer import require
from vt_offboard.viewer.channels import FlightChannels

log = logging.getLogger("vt_offboard.viewer")
#: rows the queue holds before the oldest is dropped (5 s at 100 Hz)
QUEUE_ROWS = 500
#: how often the publisher thread takes the rows (s)
POLL_S = 0.02
LAYOUT = "docs/foxglove/vt-offboard.json"


def parse_address(text: str) -> tuple[str, int]:
    """``[HOST:]PORT`` → (host, port); host 127.0.0.1 when not given; port 0: any free one.
    ConfigError (exit 2) otherwise."""
    host, _, port_text = text.rpartition(":")
    host = host.strip("[]") or "127.0.0.1"
    try:
        port = int(port_text)
    except ValueError:
        raise ConfigError(f"--live wants [HOST:]PORT, got {text!r}") from None
    if not 0 <= port <= 65535:
        raise ConfigError(f"--live port must be in [0, 65535], got {port}")
    return host, port


class LiveView:
    """The server (started here), the bounded queue and the publisher thread; :meth:`close`
    stops both. ``address``: ``[HOST:]PORT`` (ConfigError), MissingExtra without the SDK."""

    def __init__(self, address: str, *, queue_rows: int = QUEUE_ROWS, poll_s: float = POLL_S):
        host, port = parse_address(address)
        fg = require("foxglove", "--live")
        ws = require("foxglove.websocket", "--live")
        self._ctx = fg.Context()
        self._subscribed = threading.Event()
        self.subscriptions = 0

        view = self

        class _Listener(ws.ServerListener):  # type: ignore[misc,name-defined]
            def on_subscribe(self, client: Any, channel: Any) -> None:  # noqa: ARG002
                view.subscriptions += 1
                view._subscribed.set()

        try:
            self.server = fg.start_server(
                name="vt-offboard",
                host=host,
                port=port,
                context=self._ctx,
                capabilities=[ws.Capability.Time],
                server_listener=_Listener(),
            )
        except Exception as exc:  # the SDK raises its own error for a port in use
            raise ConfigError(f"--live {address}: cannot start the server ({exc})") from exc
        self.host = host
        self.port: int = self.server.port
        # the channels from the start: a viewer can subscribe before the flight begins
        self._channels = FlightChannels(self._ctx, {}, only_subscribed=True)
        self._rows: collections.deque[tuple[Sequence[float], str]] = collections.deque(
            maxlen=queue_rows
        )
        self._control: collections.deque[tuple[str, Any]] = collections.deque()
        self.queue_rows = queue_rows
        self.dropped_rows = 0  # counted on the offering thread
        self.published_rows = 0
        self.errors = 0
        self._poll_s = poll_s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="live-publisher", daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        """The address a Foxglove client opens."""
        return f"ws://{self.host}:{self.port}"

    # -- the loop's side: never blocks ------------------------------------------------------------
    def start_flight(self, meta: Mapping[str, Any]) -> None:
        """A flight (or a played log) with this metadata begins."""
        self._control.append(("meta", dict(meta)))

    def note_start(self, fence_center_enu: Sequence[float] | None) -> None:
        """The geofence's centre (ENU, m), once the flight starts."""
        if fence_center_enu is not None:
            self._control.append(("fence", tuple(float(x) for x in fence_center_enu)))

    def offer(self, row: Sequence[float], reason: str = "") -> None:
        """One row (:data:`~vt_offboard.flightlog.COLUMNS`' order, not modified afterwards).
        Never blocks: a full queue drops its oldest row (counted)."""
        if len(self._rows) >= self.queue_rows:
            self.dropped_rows += 1
        self._rows.append((row, reason))  # maxlen: the oldest goes; append is atomic

    # -- the publisher thread ----------------------------------------------------------------------
    def _run(self) -> None:
        while True:
            stopping = self._stop.wait(self._poll_s)
            self._drain()
            if stopping:
                return

    def _drain(self) -> None:
        while self._control:
            kind, value = self._control.popleft()
            try:
                if kind == "meta":
                    self._channels.set_meta(value)
                else:
                    self._channels.fence_center_enu = value
            except Exception:  # a viewer's problem must never reach the flight
                self.errors += 1
                log.exception("live view: cannot take the flight's metadata")
        while self._rows:
            row, reason = self._rows.popleft()
            try:
                self._channels.publish(row, reason)
                # the channels' time, never back: a viewer takes a clock going back as a seek
                self.server.broadcast_time(self._channels.log_time_ns)
                self.published_rows += 1
            except Exception:
                self.errors += 1
                if self.errors == 1:
                    log.exception("live view: a row could not be published (counted)")
            time.sleep(0)  # let the control loop's thread take the interpreter

    def drain(self, timeout_s: float) -> bool:
        """Wait until the queue is empty, at most ``timeout_s`` (s); whether it emptied."""
        end = time.monotonic() + timeout_s
        while self._rows and time.monotonic() < end:
            time.sleep(self._poll_s)
        return not self._rows

    def wait_for_viewer(self, timeout_s: float) -> bool:
        """Wait until a viewer subscribes to a channel, at most ``timeout_s`` (s)."""
        return self._subscribed.wait(timeout_s)

    def stats(self) -> dict[str, Any]:
        """The view's counters."""
        return {
            "url": self.url,
            "queue_rows": self.queue_rows,
            "published_rows": self.published_rows,
            "dropped_rows": self.dropped_rows,
            "errors": self.errors,
            "subscriptions": self.subscriptions,
        }

    def close(self) -> None:
        """Publish what is queued, stop the thread and the server. Idempotent."""
        if not self._stop.is_set():
            self._stop.set()
            self._thread.join()
            self.server.stop()
            if self.dropped_rows:
                log.warning("live view: %d rows dropped (the viewer was behind)", self.dropped_rows)

    def __enter__(self) -> LiveView:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def play_log(
    lg: FlightLog,
    view: LiveView,
    speed: float = 1.0,
    stop: Any = None,
) -> int:
    """Publish ``lg``'s rows on ``view`` at the log's own pace (autopilot time ``t_s``) times
    ``speed``; ``stop()`` true ends it early. Returns the rows offered."""
    if not (math.isfinite(speed) and speed > 0):
        raise ConfigError(f"--live-speed must be > 0, got {speed}")
    from vt_offboard.viewer.mcap_file import reasons_by_row  # noqa: PLC0415

    n = len(lg)
    view.start_flight(lg.meta)
    view.note_start(lg.meta.get("fence_center_enu"))
    if not n:
        return 0
    nan = np.full(n, math.nan)
    rows = np.column_stack([lg.columns.get(c, nan) for c in COLUMNS]).tolist()
    t = lg.columns["t_s"]
    t0_log, t0 = float(t[0]), time.monotonic()
    for k, (row, reason) in enumerate(zip(rows, reasons_by_row(lg), strict=True)):
        if stop is not None and stop():
            return k
        due = t0 + (float(t[k]) - t0_log) / speed
        wait = due - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        view.offer(row, reason)
    return n


def play_file(
    path: Path,
    address: str,
    speed: float,
    wait_viewer_s: float = 30.0,
    say: Callable[[str], None] = lambda _line: None,
) -> None:
    """``replay LOG --live [HOST:]PORT``: our flight log (``.npz``, its directory or ``.mcap``)
    played to a viewer; waits ``wait_viewer_s`` for one to subscribe before playing. ``say``
    hears what a person waiting should read (the command line prints it)."""
    from vt_offboard.replay.readers import detect_format  # noqa: PLC0415

    fmt = detect_format(path)
    if fmt not in ("own", "mcap"):
        raise ConfigError(
            f"--live plays vt-offboard flight logs (.npz, .mcap); {path} is a {fmt} log"
        )
    if fmt == "mcap":
        from vt_offboard.viewer.mcap_file import read_flight_mcap  # noqa: PLC0415

        lg = read_flight_mcap(path)
    else:
        from vt_offboard.flightlog import read_flight_log  # noqa: PLC0415

        lg = read_flight_log(path)
    with LiveView(address) as view:
        view.start_flight(lg.meta)  # the channels are advertised: a viewer can subscribe
        say(f"live: {view.url} (open {LAYOUT} in Foxglove); waiting for a viewer ...")
        if not view.wait_for_viewer(wait_viewer_s):
            say(f"live: no viewer within {wait_viewer_s:g} s: playing anyway")
        span = float(lg.columns["t_s"][-1] - lg.columns["t_s"][0]) if len(lg) else 0.0
        say(f"live: playing {len(lg)} rows ({span:.1f} s of flight) at {speed:g}x")
        play_log(lg, view, speed)
        view.drain(10.0)
