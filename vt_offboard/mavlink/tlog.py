"""The ``.tlog`` of a link, written off the control loop's thread.

A ``.tlog`` is pymavlink's (and QGroundControl's) telemetry log: each frame as it was on the
wire, after a big-endian 64-bit UNIX time stamp in microseconds. The loop only appends the
frame to a bounded queue; a writer thread does the file I/O every 50 ms (a kill -9 loses at
most that much), so a slow or full disk never stalls the loop nor stops a command (a land
command included) from going out. When the queue is full, frames are dropped and counted;
when the disk refuses a write, the tlog stops there, its frames up to the failure stay
readable, and the error is counted and said once.
"""

from __future__ import annotations

import collections
import logging
import struct
import threading
import time
from pathlib import Path

log = logging.getLogger(__name__)

#: frames the queue holds before new ones are dropped (about 20 s of a 100 Hz flight's traffic)
QUEUE_FRAMES = 20_000
#: the writer wakes this often (s), or sooner when this many frames wait: not once a frame,
#: which cost the loop a thread switch at every send and receive (the lockstep profile)
FLUSH_S = 0.05
WAKE_FRAMES = 256


class TlogWriter:
    """Append-only ``.tlog`` at ``path``; :meth:`write` never blocks and never raises."""

    def __init__(self, path: Path, queue_frames: int = QUEUE_FRAMES) -> None:
        self.path = path
        self._file = open(path, "wb")  # noqa: SIM115 - closed by close(), on the writer thread
        self._queue: collections.deque[bytes] = collections.deque()
        self._max = queue_frames
        self._wake = threading.Condition()
        self._closing = False
        #: frames dropped because the writer was behind (queue full)
        self.dropped = 0
        #: frames lost to write errors (the disk refused; nothing is written after the first)
        self.lost = 0
        self.write_errors = 0
        self.last_error = ""
        self._thread = threading.Thread(target=self._run, name="tlog-writer", daemon=True)
        self._thread.start()

    def write(self, frame: bytes) -> None:
        """Queue one frame, stamped now (UNIX µs, as the format has it). No lock: a deque's
        append is atomic, and the writer drains it on its own beat (:data:`FLUSH_S`)."""
        q = self._queue
        if self._closing:
            return  # after close(): the link sends its last words, the file is done
        if len(q) >= self._max:
            self.dropped += 1
            return
        q.append(struct.pack(">Q", int(time.time() * 1e6)) + frame)
        if len(q) == WAKE_FRAMES:  # a burst: write it now rather than at the next beat
            with self._wake:
                self._wake.notify()

    def close(self, timeout_s: float = 5.0) -> None:
        """Write what is queued (at most ``timeout_s``), then close the file."""
        with self._wake:
            self._closing = True
            self._wake.notify()
        self._thread.join(timeout_s)
        if self._thread.is_alive():
            log.error("tlog: %s still writing after %.0f s; left behind", self.path, timeout_s)

    def _run(self) -> None:
        f = self._file
        try:
            q = self._queue
            while True:
                with self._wake:
                    if not self._closing and len(q) < WAKE_FRAMES:
                        self._wake.wait(FLUSH_S)
                    closing = self._closing
                batch = [q.popleft() for _ in range(len(q))]  # popleft: atomic against append
                if batch and self.write_errors == 0:
                    try:
                        f.write(b"".join(batch))
                        f.flush()  # a kill -9 keeps what was written: the format is append-only
                    except OSError as exc:
                        self._failed(exc, len(batch))
                elif batch:
                    self.lost += len(batch)
                if closing and not q:
                    return
        finally:
            try:
                f.close()
            except OSError as exc:
                if self.write_errors == 0:
                    self._failed(exc, 0)

    def _failed(self, exc: OSError, frames: int) -> None:
        self.write_errors += 1
        self.lost += frames
        self.last_error = f"{exc.strerror or exc}"
        log.error(
            "tlog: cannot write %s (%s): the tlog stops here, the flight goes on",
            self.path,
            self.last_error,
        )
