"""Run ``sitl-mock`` in its own process, as a real autopilot runs beside its client.

with MockProcess(["--lockstep", "--speedup", "4"]) as mock:
    host, port = mock.address          # connect with udpout:host:port
    ...
with MockProcess(["--serial", "pty", "--baud", "57600"]) as mock:
    path, baud = mock.address          # connect with path,baud
mock.stats                             # the clock figures it wrote at exit

The child binds an ephemeral port and prints it on its first line; the parent reads that line
with a deadline. Stopping sends SIGINT (the CLI's Ctrl-C: it stops cleanly and writes its clock
figures), then SIGKILL if it does not exit in time.

The child runs in a session of its own, as a real autopilot is not in its client's process
group: a Ctrl-C at the terminal reaches the client alone, which then hands the vehicle over
before it stops the mock.
"""

from __future__ import annotations

import json
import math
import os
import re
import select
import signal
import subprocess
import sys
import tempfile
import time
import types
from collections.abc import Callable
from pathlib import Path
from typing import Self

_ADDRESS = re.compile(r" on udp ([0-9.]+):(\d+) ")
_SERIAL = re.compile(r" on serial (\S+) at (\d+) baud")


class MockProcess:
    """A ``sitl-mock`` child process on an ephemeral port (a context manager)."""

    #: A guard against a hang, not a speed check: the child compiles the mock's kernels before it
    #: listens (sitl_mock.warm), which takes tens of seconds on a loaded machine the first time
    #: (numba's cache is empty), a second or two after.
    START_TIMEOUT_S = 120.0

    def __init__(
        self,
        args: list[str] | None = None,
        start_timeout_s: float = START_TIMEOUT_S,
        stop: Callable[[], bool] | None = None,
    ) -> None:
        self.args = list(args or [])
        self.start_timeout_s = start_timeout_s
        #: asked on every pass of the start's wait: True gives up starting (a user's Ctrl-C)
        self.stop_requested = stop or (lambda: False)
        self.proc: subprocess.Popen[str] | None = None
        self.address: tuple[str, int] = ("", 0)
        self.output = ""
        self.stats: dict[str, float] = {}
        #: whether :meth:`stop` had to SIGKILL it
        self.killed = False
        self._dir = tempfile.TemporaryDirectory(prefix="sitl-mock-")
        self._stats_path = Path(self._dir.name) / "stats.json"

    def start(self) -> bool:
        """Start the child and wait until it listens (raises RuntimeError with its output);
        False when a stop request ended the wait (the child is stopped)."""
        cmd = [
            sys.executable,
            "-m",
            "sitl_mock.cli",
            "--bind",
            "127.0.0.1:0",
            "--no-target",
            "--stats-json",
            str(self._stats_path),
            # its own session (a terminal's Ctrl-C is its client's), so it must notice a client
            # killed with SIGKILL by itself
            "--exit-with-parent",
            *self.args,
        ]
        self.proc = subprocess.Popen(
            cmd,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
            start_new_session=True,
        )
        out = self.proc.stdout
        if out is None:  # not an assert: it must hold under python -O too
            raise RuntimeError("the mock's stdout is not a pipe")
        deadline = time.monotonic() + self.start_timeout_s
        while time.monotonic() < deadline:
            if self.stop_requested():
                self.stop()
                return False
            ready, _, _ = select.select([out], [], [], 0.1)
            if ready:
                line = out.readline()
                self.output += line
                m = _ADDRESS.search(line) or _SERIAL.search(line)
                if m:
                    self.address = (m.group(1), int(m.group(2)))
                    return True
                if not line and self.proc.poll() is not None:
                    break
        self.stop()
        raise RuntimeError(f"sitl-mock did not start: {self.output.strip() or 'no output'}")

    def stop(self, timeout_s: float = 30.0) -> None:
        """SIGINT, wait, collect its output and clock figures; SIGKILL if it hangs (then it
        wrote no figures: ``stats`` stays empty and ``killed`` is set). 30 s: on a machine
        loaded many times over its cores the exit (its figures, the truth log) took over 10."""
        proc = self.proc
        if proc is None:
            return
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        try:
            out, _ = proc.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.killed = True
            proc.kill()
            out, _ = proc.communicate(timeout=5.0)
        self.output += out or ""
        if self._stats_path.exists():
            raw = json.loads(self._stats_path.read_text(encoding="utf-8"))
            self.stats = {k: float(v) if v is not None else math.nan for k, v in raw.items()}
        self.proc = None
        self._dir.cleanup()

    def __enter__(self) -> Self:
        self.start()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: types.TracebackType | None,
    ) -> None:
        self.stop()
