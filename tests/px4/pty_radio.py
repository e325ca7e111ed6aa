"""A telemetry radio between two pseudo-terminals, for flights over a serial link to PX4 SITL.

``python -m tests.px4.pty_radio --baud 57600 [--fifo-bytes 1024] [--stats FILE]`` makes two pty
pairs, prints one JSON line ``{"autopilot": "/dev/pts/K", "client": "/dev/pts/M"}`` (the ends
to give PX4's ``mavlink start -d`` and ``fly --connect``), then relays until SIGTERM/SIGINT,
writing what each direction carried and dropped to ``--stats`` as JSON.

Each direction is a :class:`sitl_mock.radio.Radio` (a SiK radio's serial buffer, ``--fifo-bytes``,
emptied at ``baud / 10`` bytes a second, 8N1) advanced in wall time: the line's rate is the
radio's, whatever either end's termios says (a pty has no baud rate of its own). The byte
stream is cut into MAVLink frames (v1 and v2, signed or not) before the FIFO, so that a frame
that does not fit is dropped whole, as a SiK radio with MAVLink framing drops it; bytes that are
no frame's start are passed on one by one. Stdlib and ``sitl_mock`` only, never ``vt_offboard``:
the relay is the link, not the code under test.
"""

from __future__ import annotations

import argparse
import json
import os
import pty
import select
import signal
import subprocess
import sys
import time
import tty
import types
from pathlib import Path
from typing import Any, Self

from sitl_mock.radio import DEFAULT_FIFO_BYTES, Radio

#: how often the radios are advanced when no byte arrives (s): 1 ms of line time is 5.8 bytes
#: at 57600 baud, finer than a frame
STEP_S = 0.001


def frames(buf: bytearray) -> list[bytes]:
    """Cut the whole MAVLink frames off the front of ``buf`` (in place); a byte that starts no
    frame goes as a frame of its own; an incomplete frame stays."""
    out: list[bytes] = []
    while buf:
        magic = buf[0]
        if magic == 0xFD:  # MAVLink 2: 10 header + payload + 2 CRC (+ 13 signature)
            if len(buf) < 3:
                break
            n = 12 + buf[1] + (13 if buf[2] & 0x01 else 0)
        elif magic == 0xFE:  # MAVLink 1: 6 header + payload + 2 CRC
            if len(buf) < 2:
                break
            n = 8 + buf[1]
        else:
            n = 1
        if len(buf) < n:
            break
        out.append(bytes(buf[:n]))
        del buf[:n]
    return out


class Direction:
    """One way: bytes read from ``src`` (a pty master), framed, through a radio, to ``dst``."""

    def __init__(self, src: int, dst: int, bytes_per_s: float, fifo_bytes: int) -> None:
        self.src, self.dst = src, dst
        self.radio: Radio[float] = Radio(bytes_per_s, fifo_bytes)  # item: when it came in
        #: (when each frame left, how long it took from arriving to leaving whole), s
        self.transit: list[tuple[float, float]] = []
        self._inbuf = bytearray()
        self._outbuf = bytearray()  # left the radio, not yet taken by the pty

    def read(self) -> None:
        try:
            data = os.read(self.src, 4096)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:  # EIO: nobody holds the other end open (yet)
            return
        self._inbuf += data
        now = time.monotonic()
        for f in frames(self._inbuf):
            self.radio.offer(f, now)

    def advance(self, dt_s: float) -> None:
        out, done = self.radio.advance(dt_s)
        now = time.monotonic()
        self.transit.extend((now, now - t_in) for t_in in done)
        self._outbuf += out
        if self._outbuf:
            try:
                n = os.write(self.dst, self._outbuf)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                self._outbuf.clear()  # nobody reads the other end: the line carries it away
                return
            del self._outbuf[:n]

    def stats(self) -> dict[str, Any]:
        st = self.radio.stats
        return {
            "frames_in": st.frames_in,
            "frames_out": st.frames_out,
            "frames_dropped": st.frames_dropped,
            "bytes_out": st.bytes_out,
            "bytes_dropped": st.bytes_dropped,
            "seconds": st.sim_s,
            "bytes_per_s": st.bytes_per_s,
            "max_fifo_bytes": st.max_fifo_bytes,
            # from a frame's last byte in to its last byte out: the line's time and the queue
            "transit_ms": _percentiles([d for _, d in self.transit]),
            # the same after the first 20 s (PX4's defaults and the set-up's commands are over)
            "transit_after_20s_ms": _percentiles(
                [d for t, d in self.transit if self.transit and t - self.transit[0][0] > 20.0]
            ),
        }


def _percentiles(xs: list[float]) -> dict[str, float]:
    if not xs:
        return {}
    q = sorted(xs)

    def at(p: float) -> float:
        return round(1e3 * q[min(len(q) - 1, int(p * len(q)))], 2)

    return {"p50": at(0.5), "p90": at(0.9), "p99": at(0.99), "max": round(1e3 * q[-1], 2)}


def _pty() -> tuple[int, int, str]:
    master, slave = pty.openpty()
    tty.setraw(slave)  # no echo, no line discipline until the peer sets its own
    os.set_blocking(master, False)
    return master, slave, os.ttyname(slave)


class PtyRadio:
    """This relay in its own process (``prefix``: e.g. ``nice -n -10``); ``autopilot`` and
    ``client`` are its two ends; :meth:`stop` ends it (SIGTERM, by pid) and returns its stats."""

    def __init__(
        self,
        baud: int,
        stats: Path,
        fifo_bytes: int = DEFAULT_FIFO_BYTES,
        prefix: tuple[str, ...] = (),
    ) -> None:
        self.stats_path = stats
        self.proc = subprocess.Popen(
            [
                *prefix,
                sys.executable,
                *("-m", "tests.px4.pty_radio", "--baud", str(baud)),
                *("--fifo-bytes", str(fifo_bytes), "--stats", str(stats)),
            ],
            stdout=subprocess.PIPE,
            stdin=subprocess.DEVNULL,
            text=True,
        )
        assert self.proc.stdout is not None
        ready, _, _ = select.select([self.proc.stdout], [], [], 10.0)
        line = self.proc.stdout.readline() if ready else ""
        if not line:
            self.stop()
            raise RuntimeError("the pty radio did not start within 10 s")
        ends = json.loads(line)
        self.autopilot: str = ends["autopilot"]
        self.client: str = ends["client"]

    def stop(self, timeout_s: float = 5.0) -> dict[str, Any]:
        """SIGTERM by pid, wait (SIGKILL after ``timeout_s``); what each way carried."""
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout_s)
        try:
            return dict(json.loads(self.stats_path.read_text(encoding="utf-8")))
        except (OSError, ValueError):
            return {}

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: types.TracebackType | None,
    ) -> None:
        self.stop()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baud", type=int, required=True)
    ap.add_argument("--fifo-bytes", type=int, default=DEFAULT_FIFO_BYTES)
    ap.add_argument("--stats", type=Path)
    args = ap.parse_args(argv)
    stop: list[int] = []
    signal.signal(signal.SIGTERM, lambda sig, _f: stop.append(sig))
    signal.signal(signal.SIGINT, lambda sig, _f: stop.append(sig))
    ap_master, _ap_slave, ap_name = _pty()  # the slaves stay open here: no EIO between peers
    cl_master, _cl_slave, cl_name = _pty()
    rate = args.baud / 10.0
    down = Direction(ap_master, cl_master, rate, args.fifo_bytes)  # autopilot → client
    up = Direction(cl_master, ap_master, rate, args.fifo_bytes)  # client → autopilot
    print(json.dumps({"autopilot": ap_name, "client": cl_name}), flush=True)
    last = time.monotonic()
    while not stop:
        r, _, _ = select.select([ap_master, cl_master], [], [], STEP_S)
        if ap_master in r:
            down.read()
        if cl_master in r:
            up.read()
        now = time.monotonic()
        dt, last = now - last, now
        down.advance(dt)
        up.advance(dt)
    if args.stats is not None:
        args.stats.write_text(
            json.dumps({"baud": args.baud, "down": down.stats(), "up": up.stats()}),
            encoding="utf-8",
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
