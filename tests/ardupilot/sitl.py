"""Start and stop ArduCopter 4.7-dev SITL from ``../shared/peers/ardupilot-sitl`` for tests.

ArduCopter is the second peer no one on this team wrote. Each :class:`ArduCopterSitl` is one
ArduCopter process (the runner execs it: the pid is ArduCopter's) with its own working directory
(``eeprom.bin``, ``logs/NNNNNNNN.BIN``) and instance number (every port +10·N); it is stopped by
its pid with SIGTERM, never by name. It exits by itself when the process that started it is gone
(it polls ``kill(parent, 0)``), so it is started from the pytest process, which outlives it.

Ready means what the README measured arming to need: a position estimate. The ground station on
SERIAL1 asks for LOCAL_POSITION_NED and waits for it and for "EKF3 IMU0 is using GPS" (41.6 s of
ArduPilot's time after boot: ~42 s of wall time at ``-s 1``, ~11 s at ``-s 4``), never a sleep.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.ardupilot.gcs import GroundStation
from tests.peers.sitl import PEERS_DIR, SitlProcess, missing_reason, spawn

ARDUPILOT_DIR = PEERS_DIR / "ardupilot-sitl"
RUNNER = ARDUPILOT_DIR / "arducopter-sitl"
#: what ArduCopter says when EKF3 has a position estimate (README: arming is accepted from then)
USING_GPS = "EKF3 IMU0 is using GPS"
#: ArduPilot seconds from boot to a position estimate (README: 41.6 s), with room
READY_AP_S = 60.0


def ardupilot_missing_reason() -> str | None:
    """Why ArduCopter SITL cannot run here (a reason to skip), or None when it can."""
    return missing_reason(RUNNER, "ArduCopter SITL")


@dataclass
class ArduCopterSitl(SitlProcess):
    """A running ArduCopter SITL instance, its ground station on SERIAL1, its dataflash logs."""

    gcs: GroundStation | None = field(default=None)

    @property
    def connect(self) -> str:
        """``vt-offboard fly --connect`` for SERIAL0 (TCP 5760+10N)."""
        return f"tcp:127.0.0.1:{5760 + 10 * self.instance}"

    @property
    def serial1_port(self) -> int:
        """SERIAL1's TCP port (5762+10N): the ground station's."""
        return 5762 + 10 * self.instance

    def wait_ready(self, gcs: GroundStation) -> None:
        """Until ``gcs`` hears LOCAL_POSITION_NED and "EKF3 IMU0 is using GPS" (READY_AP_S of
        ArduPilot's time, converted to wall time by the speedup, plus 30 s, at most)."""
        gcs.wait("ArduCopter's HEARTBEAT", lambda h: bool(h.heartbeats), 30.0)
        assert gcs.request(mavlink.MAVLINK_MSG_ID_SYSTEM_TIME, 10.0) == mavlink.MAV_RESULT_ACCEPTED
        ok = gcs.request(mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 2.0)
        assert ok == mavlink.MAV_RESULT_ACCEPTED, f"LOCAL_POSITION_NED refused ({ok})"

        def ready(h: object) -> bool:
            if self.proc.poll() is not None:
                raise RuntimeError(
                    f"ArduCopter exited with {self.proc.returncode}:\n{self.console_text()[-3000:]}"
                )
            return gcs.heard.counts.get("LOCAL_POSITION_NED", 0) > 0 and gcs.heard.said(USING_GPS)

        gcs.wait("a position estimate", ready, READY_AP_S / self.speed + 30.0)

    def stop(self, timeout_s: float = 15.0) -> None:
        """Close the ground station; SIGTERM by pid, wait; SIGKILL if it does not exit in time."""
        if self.gcs is not None:
            self.gcs.close()
            self.gcs = None
        super().stop(timeout_s)

    def dataflash_logs(self) -> list[Path]:
        """The dataflash logs ArduCopter wrote (one per arming), oldest first."""
        return sorted((self.workdir / "logs").glob("*.BIN"), key=lambda p: int(p.stem))


def start_arducopter(workdir: Path, instance: int, speed: float = 1.0) -> ArduCopterSitl:
    """ArduCopter instance ``instance`` at ``speed`` in a fresh ``workdir`` (parameters wiped to
    copter.parm's), its ground station connected on SERIAL1, ready (a position estimate).
    RuntimeError with its console when it exits or is not ready in time."""
    reason = ardupilot_missing_reason()
    if reason:
        raise FileNotFoundError(reason)
    workdir.mkdir(parents=True, exist_ok=True)
    console = workdir / "console.txt"
    proc = spawn(
        [str(RUNNER), "-I", str(instance), "-w", str(workdir), "-s", f"{speed:g}"], console
    )
    sitl = ArduCopterSitl(instance, workdir, speed, proc, console)
    try:
        sitl.gcs = GroundStation(sitl.serial1_port)
        sitl.wait_ready(sitl.gcs)
    except BaseException as exc:
        text = sitl.console_text()
        sitl.stop()
        if isinstance(exc, AssertionError | ConnectionError):
            raise RuntimeError(f"ArduCopter not ready: {exc}\n{text[-3000:]}") from exc
        raise
    return sitl
