"""One direction of a telemetry radio (a 3DR/SiK pair): a small FIFO emptied at the link rate.

Pure: no I/O, no clock; time is what :meth:`Radio.advance` is told (the mock's simulated
seconds). Frames are offered whole; one that does not fit in what is left of the FIFO is dropped
whole and counted, as a SiK radio drops what its serial buffer cannot hold. The FIFO empties at
``bytes_per_s`` (a UART's ``baud / 10``, 8N1), byte by byte, so a frame may leave over several
steps (the reader then sees it split across reads). An idle line banks no capacity: credit left
when the FIFO runs dry is lost, beyond the fraction of a byte.

:meth:`flush` lets everything queued leave at once and charges it to the future (the credit
goes negative, and until it is repaid nothing leaves and the debt still fills the FIFO): the
mock's lockstep stops simulated time while it waits for an answer, and the sample it waits on
must cross meanwhile. The rate and the overflow stay as modelled; the transit time of that
one sample does not.
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass
from typing import Generic, TypeVar

T = TypeVar("T")

DEFAULT_FIFO_BYTES = 1024  # a SiK radio's serial buffer


@dataclass(slots=True)
class RadioStats:
    """What one direction carried and dropped."""

    frames_in: int = 0
    frames_out: int = 0
    frames_dropped: int = 0
    bytes_in: int = 0
    bytes_out: int = 0
    bytes_dropped: int = 0
    sim_s: float = 0.0
    max_fifo_bytes: int = 0

    @property
    def bytes_per_s(self) -> float:
        """Bytes carried per simulated second (NaN before any time has passed)."""
        return self.bytes_out / self.sim_s if self.sim_s > 0 else math.nan


class Radio(Generic[T]):
    """A FIFO of frames (bytes, each with an object handed back when its last byte has left)
    emptied at ``bytes_per_s``; see the module docstring."""

    def __init__(self, bytes_per_s: float, fifo_bytes: int = DEFAULT_FIFO_BYTES) -> None:
        if not (bytes_per_s > 0 and math.isfinite(bytes_per_s)):
            raise ValueError(
                f"radio rate must be a finite number of bytes/s > 0, got {bytes_per_s}"
            )
        if fifo_bytes < 1:
            raise ValueError(f"radio FIFO must hold at least one byte, got {fifo_bytes}")
        self.bytes_per_s = float(bytes_per_s)
        self.fifo_bytes = int(fifo_bytes)
        self.stats = RadioStats()
        self._queue: collections.deque[tuple[bytes, T]] = collections.deque()
        self._queued = 0  # bytes in the queue, less what of the head has left
        self._head_sent = 0
        self._credit = 0.0  # bytes that may leave; negative: a flush's debt

    @property
    def occupancy(self) -> int:
        """Bytes held: queued, and a flush's debt (what would still be in the FIFO)."""
        return self._queued + max(0, math.ceil(-self._credit))

    def offer(self, frame: bytes, item: T) -> bool:
        """Queue ``frame`` whole, or drop it whole (False) when it does not fit."""
        st = self.stats
        n = len(frame)
        if self.occupancy + n > self.fifo_bytes:
            st.frames_dropped += 1
            st.bytes_dropped += n
            return False
        self._queue.append((frame, item))
        self._queued += n
        st.frames_in += 1
        st.bytes_in += n
        st.max_fifo_bytes = max(st.max_fifo_bytes, self.occupancy)
        return True

    def advance(self, dt_s: float) -> tuple[bytes, list[T]]:
        """``dt_s`` simulated seconds pass: the bytes that leave, and the items whose frames
        left whole."""
        self.stats.sim_s += dt_s
        self._credit += self.bytes_per_s * dt_s
        budget = min(math.floor(self._credit + 1e-9), self._queued)  # 40 x 14.4 is 576
        out, done = self._take(max(0, budget))
        if not self._queue and self._credit > 1.0:
            self._credit -= math.floor(self._credit)  # an idle line banks nothing
        return out, done

    def flush(self) -> tuple[bytes, list[T]]:
        """Everything queued leaves now, charged to the credit (see the module docstring)."""
        return self._take(self._queued)

    def _take(self, n: int) -> tuple[bytes, list[T]]:
        parts: list[bytes] = []
        done: list[T] = []
        left = n
        while left > 0 and self._queue:
            frame, item = self._queue[0]
            rest = len(frame) - self._head_sent
            k = min(rest, left)
            parts.append(frame[self._head_sent : self._head_sent + k])
            left -= k
            if k == rest:
                self._queue.popleft()
                self._head_sent = 0
                done.append(item)
            else:
                self._head_sent += k
        sent = n - left
        self._queued -= sent
        self._credit -= sent
        st = self.stats
        st.bytes_out += sent
        st.frames_out += len(done)
        return b"".join(parts), done
