"""Our frames onto a link of known capacity, never queued up behind the link.

A serial port (a UART, a telemetry radio) carries ``baud / 10`` bytes a second. What we write
faster than that waits in the kernel's tty buffer and the radio's FIFO, and the wait becomes the
loop's delay: the setpoint the vehicle flies is as old as the queue is long. So writes are
paced: a frame goes out only while the bytes already handed to the port would drain within
``burst_bytes`` of the line's time; the rest wait here, where a newer SET_ATTITUDE_TARGET
replaces an unsent older one (the vehicle wants the newest command, not every command). Pure:
the caller hands in the time.
"""

from __future__ import annotations

import collections

#: MAVLink message id of SET_ATTITUDE_TARGET: the newest replaces an unsent older one
SET_ATTITUDE_TARGET_ID = 82


def message_id(frame: bytes) -> int:
    """A MAVLink frame's message id (MAVLink 2: bytes 7–9, little-endian; MAVLink 1: byte 5);
    −1 for what is not a frame."""
    if len(frame) >= 10 and frame[0] == 0xFD:
        return frame[7] | frame[8] << 8 | frame[9] << 16
    if len(frame) >= 6 and frame[0] == 0xFE:
        return frame[5]
    return -1


class SendPacer:
    """Frames in, the frames that may be written now out, at ``bytes_per_s``."""

    def __init__(self, bytes_per_s: float, burst_bytes: int = 256) -> None:
        if not bytes_per_s > 0 or burst_bytes <= 0:
            raise ValueError(f"a pacer needs a rate > 0 and a burst > 0, got {bytes_per_s}")
        self.bytes_per_s = float(bytes_per_s)
        self.burst_bytes = burst_bytes
        self._queue: collections.deque[bytes] = collections.deque()
        self._idle_at = 0.0  # when the line will have drained what was written (s)
        self.replaced = 0  # unsent setpoints a newer one replaced

    def offer(self, frame: bytes) -> None:
        """Queue a frame; a SET_ATTITUDE_TARGET takes the place of an unsent one."""
        if message_id(frame) == SET_ATTITUDE_TARGET_ID:
            for i, queued in enumerate(self._queue):
                if message_id(queued) == SET_ATTITUDE_TARGET_ID:
                    self._queue[i] = frame
                    self.replaced += 1
                    return
        self._queue.append(frame)

    def due(self, now_s: float) -> list[bytes]:
        """The frames that may be written at ``now_s``, in order."""
        out: list[bytes] = []
        idle = max(self._idle_at, now_s)
        room = self.burst_bytes / self.bytes_per_s
        while self._queue:
            n = len(self._queue[0])
            # always let a frame go on an idle line, however long: the burst bounds the queue
            if idle > now_s and idle + n / self.bytes_per_s - now_s > room:
                break
            out.append(self._queue.popleft())
            idle += n / self.bytes_per_s
        self._idle_at = idle
        return out

    def next_due_s(self, now_s: float) -> float | None:
        """When the next queued frame may go (s), None when nothing waits."""
        if not self._queue:
            return None
        n = len(self._queue[0])
        return max(
            now_s, self._idle_at + n / self.bytes_per_s - self.burst_bytes / self.bytes_per_s
        )

    def __len__(self) -> int:
        return len(self._queue)
