"""A simulator process for the peer tests: started in its own session with its console in a
file, stopped by its pid (SIGTERM, then SIGKILL after a deadline), never by name."""

from __future__ import annotations

import os
import signal
import subprocess
import types
from dataclasses import dataclass
from pathlib import Path
from typing import Self

REPO = Path(__file__).resolve().parents[2]
#: the real autopilots beside the repository (never copied into it)
PEERS_DIR = REPO.parent / "shared" / "peers"


def missing_reason(program: Path, what: str) -> str | None:
    """Why ``program`` (the simulator ``what``) cannot run here (a reason to skip), or None."""
    if not program.is_file():
        folder = f"shared/peers/{program.parent.name}"
        return f"{what} not found at {program} (the {folder} folder is absent)"
    if not os.access(program, os.X_OK):
        return f"{program} is not executable"
    return None


def spawn(argv: list[str], console: Path) -> subprocess.Popen[bytes]:
    """``argv`` started with its output (both streams) in ``console``, in a session of its own
    (our Ctrl-C is not its: it is stopped by pid)."""
    with open(console, "wb") as fh:
        return subprocess.Popen(
            argv,
            stdin=subprocess.DEVNULL,
            stdout=fh,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )


@dataclass
class SitlProcess:
    """One running simulator: its instance number, working directory, speed-up, process and
    console file."""

    instance: int
    workdir: Path
    speed: float
    proc: subprocess.Popen[bytes]
    console: Path

    def console_text(self) -> str:
        """What the simulator printed so far."""
        return self.console.read_text(encoding="utf-8", errors="replace")

    def stop(self, timeout_s: float = 15.0) -> None:
        """SIGTERM by pid, wait; SIGKILL if it does not exit in time."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5.0)

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: types.TracebackType | None,
    ) -> None:
        self.stop()
