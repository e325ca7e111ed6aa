"""The mock in its own process: it runs in a session of its own (a terminal's Ctrl-C is its
client's to handle), so it must stop by itself when its parent is killed with SIGKILL."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

PARENT = """
import sys, time
from sitl_mock.process import MockProcess
m = MockProcess([])
m.start()
print(m.proc.pid, flush=True)
time.sleep(600)
"""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie is gone too: it only waits to be reaped by init
    with open(f"/proc/{pid}/stat", encoding="ascii") as fh:
        return fh.read().split(") ", 1)[1][0] != "Z"


def test_the_mock_stops_when_its_parent_is_killed() -> None:
    parent = subprocess.Popen([sys.executable, "-c", PARENT], stdout=subprocess.PIPE, text=True)
    try:
        assert parent.stdout is not None
        child = int(parent.stdout.readline())
        assert _alive(child)
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait(10)
        end = time.monotonic() + 20.0  # it looks every 0.2 s; the deadline only guards a hang
        while _alive(child) and time.monotonic() < end:
            time.sleep(0.05)
        assert not _alive(child), "the mock outlived its parent"
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait(10)
        if parent.stdout is not None:
            parent.stdout.close()


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_each_stop_signal_stops_the_mock_even_when_its_parent_ignores_sigint(
    sig: signal.Signals, tmp_path: Path
) -> None:
    """A background job of a non-interactive shell starts with SIGINT ignored, and so does
    every process it starts: the mock must stop on the signal all the same, exit 0 and write
    its figures (it was killed after 30 s, figures lost, under the loaded round's hogs)."""
    stats = tmp_path / "stats.json"
    mock = [sys.executable, "-m", "sitl_mock.cli", "--bind", "127.0.0.1:0", "--no-target"]
    proc = subprocess.Popen(
        # the shell's way: SIGINT ignored before exec, and so inherited across it
        ["sh", "-c", 'trap "" INT; exec "$@"', "sh", *mock, "--stats-json", str(stats)],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        assert proc.stdout is not None
        assert "Ctrl-C stops" in proc.stdout.readline()  # it runs
        proc.send_signal(sig)
        out, _ = proc.communicate(timeout=20.0)  # it stops in 0.2 s; the timeout guards a hang
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate(timeout=5.0)
    assert proc.returncode == 0, out
    assert "sim_s" in json.loads(stats.read_text(encoding="utf-8"))  # its figures, written
    assert "simulated" in out  # the clock line a user reads at the end
