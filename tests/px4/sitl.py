"""Start and stop PX4 v1.16 SITL (SIH) from ``../shared/peers/px4-sitl`` for tests and benchmarks.

PX4 is the peer no one on this team wrote. Each :class:`Px4Sitl` is one PX4 process with its own
working directory (parameters, dataman, ULog) and instance number; it is stopped by its pid
(SIGTERM, which PX4 handles), never by name. An instance number is taken machine-wide (PX4 keeps
``/tmp/px4_lock-N``): :func:`start_px4` tries the next one when PX4 says it is taken.
"""

from __future__ import annotations

import os
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

from tests.peers.sitl import PEERS_DIR, SitlProcess, missing_reason, spawn

PX4_DIR = PEERS_DIR / "px4-sitl"
PX4_SIH = PX4_DIR / "px4-sih"


def px4_missing_reason() -> str | None:
    """Why PX4 SITL cannot run here (a reason to skip), or None when it can."""
    return missing_reason(PX4_SIH, "PX4 SITL")


@dataclass
class Px4Sitl(SitlProcess):
    """A running PX4 SITL instance: ports, working directory, and its ULog after it stopped."""

    @property
    def offboard_port(self) -> int:
        """The UDP port its onboard link sends to: 14540 + N, but 14549 for every instance
        above 9 (PX4's ``px4-rc.mavlink``: 14550 on would be the ground stations' port)."""
        return 14549 if self.instance > 9 else 14540 + self.instance

    @property
    def connect(self) -> str:
        """The pymavlink/vt-offboard connection string for its onboard link (PX4 sends here)."""
        return f"udpin:127.0.0.1:{self.offboard_port}"

    @property
    def mavsdk_url(self) -> str:
        """The MAVSDK system address for its onboard link."""
        return f"udpin://127.0.0.1:{self.offboard_port}"

    def wait_ready(self, timeout_s: float = 60.0) -> None:
        """Block until PX4 prints "Ready for takeoff!" (raises RuntimeError with its console)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            text = self.console_text()
            if "Ready for takeoff" in text:
                return
            if self.proc.poll() is not None:
                raise RuntimeError(f"PX4 exited with {self.proc.returncode}:\n{text[-3000:]}")
            time.sleep(0.2)
        raise RuntimeError(f"PX4 not ready after {timeout_s:g} s:\n{self.console_text()[-3000:]}")

    def command(self, module: str, *args: str, timeout_s: float = 15.0) -> str:
        """Run a PX4 shell command on this running instance (``px4-<module> --instance N
        args``, the client beside the px4 binary that runs); its output. RuntimeError with it
        when the command fails."""
        exe = Path(os.readlink(f"/proc/{self.proc.pid}/exe"))  # nice execs: the pid is px4's
        client = exe.parent / f"px4-{module}"
        r = subprocess.run(
            [str(client), "--instance", str(self.instance), *args],
            capture_output=True,
            text=True,
            timeout=timeout_s,
            check=False,
            cwd=self.workdir,
        )
        out = r.stdout + r.stderr
        if r.returncode != 0:
            raise RuntimeError(f"px4-{module} {' '.join(args)} failed ({r.returncode}): {out}")
        return out

    def ulogs(self) -> list[Path]:
        """The ULogs PX4 wrote in its working directory, oldest first."""
        return sorted((self.workdir / "log").rglob("*.ulg"), key=lambda p: p.stat().st_mtime)


def realtime_prefix(nice: int) -> list[str]:
    """``["nice", "-n", str(nice)]`` when this process may raise priority (root or
    CAP_SYS_NICE) and ``nice`` is not 0, else ``[]``.

    PX4 SIH and an offboard loop are real-time processes that cannot run in lockstep: on a
    loaded shared machine, CPU hogs at the same priority stall them for 0.2–0.8 s, which the
    bridge rightly treats as a fault (and PX4 as a lost offboard link). ``nice`` execs the
    program, so the pid stays the program's.
    """
    if nice == 0:
        return []
    try:
        current = os.getpriority(os.PRIO_PROCESS, 0)
        os.setpriority(os.PRIO_PROCESS, 0, current)  # a no-op that needs no privilege
    except OSError:
        return []
    if nice < 0 and os.geteuid() != 0:
        return []
    return ["nice", "-n", str(nice)]


def start_px4(
    workdir: Path,
    instance: int = 0,
    speed: float = 1.0,
    tries: int = 8,
    ready_s: float = 60.0,
    nice: int = 0,
) -> Px4Sitl:
    """Start PX4 SIH in ``workdir`` at the first free instance from ``instance`` and wait until
    it is ready for takeoff; ``nice`` < 0 raises its priority where permitted
    (:func:`realtime_prefix`)."""
    reason = px4_missing_reason()
    if reason:
        raise FileNotFoundError(reason)
    last = ""
    for inst in range(instance, instance + tries):
        wd = workdir / f"px4-{inst}"
        wd.mkdir(parents=True, exist_ok=True)
        console = wd / "console.txt"
        argv = [*realtime_prefix(nice), str(PX4_SIH)]
        proc = spawn([*argv, "-i", str(inst), "-w", str(wd), "-s", f"{speed:g}"], console)
        px4 = Px4Sitl(inst, wd, speed, proc, console)
        try:
            px4.wait_ready(ready_s)
        except RuntimeError as exc:
            px4.stop()
            last = str(exc)
            if "already running" in last:
                continue
            raise
        return px4
    raise RuntimeError(f"no free PX4 instance in {instance}..{instance + tries - 1}: {last}")
