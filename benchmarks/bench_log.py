"""Benchmark of the flight log's cost to the control loop over a long flight (not a test).

Ten minutes of flight (simulated time) at 100 Hz against the in-process mock in lockstep (its
clock waits for every answer, so the flight runs as fast as both sides go and the numbers do not
depend on the wall clock), logging to a temporary directory: the writer thread, its chunks, the
.tlog and the export at the end, exactly as ``fly --log`` does.

Figures:

- **loop stall**: for every setpoint sent in flight, the time since the previous one minus the
  time the loop spent waiting in ``select`` for the autopilot: how long the loop was busy (law,
  send, log, and anything that holds it up: a checkpoint, the GIL, the garbage collector)
  between two answers. Goal: max < 20 ms (the old in-loop checkpoint: 0.27 s at 1.9k rows,
  1.13 s at 6.3k);
- **cycle**: one ``_cycle`` (supervisor, law, send, the log's append);
- **setpoint gap**: wall time between consecutive setpoints (includes the mock's own steps);
- the rows logged and dropped, and the close (join, export of ``flight.npz``).

``python benchmarks/bench_log.py [minutes] [--no-log] [--nice]`` (``--no-log``: the same flight
unlogged, the baseline of the loop alone on this machine: on shared, loaded cores the
scheduler's own delays dominate the maximum; ``--nice``: the whole benchmark at nice −10, as
``fly --realtime`` falls back to, where permitted).
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from tempfile import TemporaryDirectory
from typing import Any

import numpy as np
from _cli import parser  # benchmarks/_cli.py: run as a script, its folder is on the path

from sitl_mock.endpoint import MockConfig
from sitl_mock.mock import SitlMock
from vt_offboard.bridge import Bridge
from vt_offboard.config import (
    FlightSettings,
    FlyCommand,
    LawSettings,
    LinkSettings,
    TrajectorySettings,
)
from vt_offboard.flightlog import read_flight_log
from vt_offboard.mavlink.link import Link, UdpOut


class TimedUdpOut(UdpOut):
    """``udpout`` that books the time spent waiting for datagrams and, at each send in flight,
    the busy time since the previous send."""

    def __init__(self, host: str, port: int) -> None:
        super().__init__(host, port)
        self.waited = 0.0
        self.last_send: float | None = None
        self.busy: list[float] = []
        self.gaps: list[float] = []
        self.flying = False

    def recv_datagrams(self, timeout_s: float) -> list[tuple[bytes, tuple[str, int]]]:
        t0 = time.perf_counter()
        try:
            return super().recv_datagrams(timeout_s)
        finally:
            self.waited += time.perf_counter() - t0

    def send(self, data: bytes) -> None:
        super().send(data)
        now = time.perf_counter()
        if self.flying and self.last_send is not None:
            self.gaps.append(now - self.last_send)
            self.busy.append(now - self.last_send - self.waited)
        self.last_send, self.waited = now, 0.0


class TimedBridge(Bridge):
    """The bridge with each cycle timed."""

    cycle_s: list[float]
    udp: TimedUdpOut

    close_s: float = 0.0
    log_s: list[float]

    def time_the_log(self) -> None:
        """Book each :meth:`FlightRecorder.record` (the row built and queued) in ``log_s``."""
        record = self.recorder.record

        def timed(*args: Any, **kw: Any) -> None:
            t0 = time.perf_counter()
            record(*args, **kw)
            self.log_s.append(time.perf_counter() - t0)

        self.recorder.record = timed  # type: ignore[method-assign]

    def _cycle(self, now: float, recv_wall: float) -> None:
        self.udp.flying = self.phase == "flying"
        t0 = time.perf_counter()
        super()._cycle(now, recv_wall)
        self.cycle_s.append(time.perf_counter() - t0)
        self.udp.flying = False

    def _finish_report(self) -> None:
        t0 = time.perf_counter()
        super()._finish_report()
        self.close_s = time.perf_counter() - t0


def _ms(x: list[float] | np.ndarray[Any, Any]) -> str:
    a = np.asarray(x) * 1e3
    return (
        f"p50 {np.percentile(a, 50):.2f} ms, p99 {np.percentile(a, 99):.2f} ms, "
        f"p99.99 {np.percentile(a, 99.99):.2f} ms, max {a.max():.2f} ms"
    )


def main(minutes: float = 10.0, rate_hz: float = 100.0, log: bool = True) -> None:
    # 1x until lockstep engages (discovery, pre-stream, arming: a loaded machine keeps up with
    # it; at 4x the mock once refused to arm, "offboard signal not available"), then as fast as
    # both sides go
    mock_cfg = MockConfig.ideal(
        bind=("127.0.0.1", 0), target=None, speedup=1.0, lockstep=True, initial_yaw_deg=30.0
    )
    with SitlMock(mock_cfg) as mock, TemporaryDirectory() as tmp:
        host, port = mock.address
        udp = TimedUdpOut(host, port)
        link = Link(udp, tlog=Path(tmp) / "link.tlog" if log else None)
        cmd = FlyCommand(
            link=LinkSettings(connect="unused"),
            flight=FlightSettings(
                arm=True,
                duration=60.0 * minutes,
                rate_hz=rate_hz,
                lockstep=True,
                log_dir=str(Path(tmp) / "log") if log else None,
            ),
            law=LawSettings(preset="paper", gravity=9.80665),
            trajectory=TrajectorySettings(trajectory=("circle",)),  # r 1 m, 10 s, 1 m up
        )
        bridge = TimedBridge(cmd.fly_config(), cmd.law.build(), cmd.trajectory.build(), link=link)
        bridge.cycle_s, bridge.log_s, bridge.udp = [], [], udp
        bridge.time_the_log()
        t0 = time.perf_counter()
        rep = bridge.run()
        wall = time.perf_counter() - t0
        link.close()
        stats = mock.stats()
        if log:
            lg = read_flight_log(Path(rep.log_path))
            size_mb = Path(rep.log_path).stat().st_size / 1e6
            writer = lg.meta.get("log_writer", {})
    busy = np.asarray(udp.busy)
    print(
        f"{rep.flight_time_s / 60:.1f} min of flight at {rate_hz:g} Hz (simulated, lockstep; "
        f"{rep.outcome}: {rep.reason}), {rep.cycles} cycles in {wall:.0f} s wall "
        f"({rep.flight_time_s / wall:.1f}x real time)"
    )
    if log:
        print(
            f"log: {len(lg)} rows in flight.npz ({size_mb:.1f} MB), "
            f"{writer.get('dropped_rows', 'n/a')} dropped, {writer.get('lost_rows', 'n/a')} "
            f"lost, {writer.get('chunks', 'n/a')} chunks; the close (join, export) took "
            f"{bridge.close_s:.2f} s after the hand-over"
        )
        print(f"log append in the loop: {_ms(bridge.log_s)}")
    else:
        print("no log (--no-log): the baseline of the loop alone on this machine")
    print(f"loop stall (busy between two setpoints): {_ms(busy)}  (goal: max < 20 ms)")
    print(f"  stalls over 20 ms: {int((busy > 0.020).sum())} of {len(busy)}")
    print(f"cycle (supervisor, law, send, log append): {_ms(bridge.cycle_s)}")
    print(f"setpoint gap in wall time (with the mock's steps): {_ms(udp.gaps)}")
    print(
        f"mock: answer latency p50 {stats['answer_latency_p50_ms']:.2f} ms / p99 "
        f"{stats['answer_latency_p99_ms']:.2f} ms, lockstep misses {stats['lockstep_misses']:.0f}"
    )


if __name__ == "__main__":
    cli = parser(__doc__)
    cli.add_argument("minutes", nargs="?", type=float, default=10.0, help="flight length (min)")
    cli.add_argument("--nice", action="store_true", help="run at nice -10 (if permitted)")
    cli.add_argument("--no-log", action="store_true", help="no flight log: the loop's baseline")
    opts = cli.parse_args()
    if opts.nice:  # before any thread starts: the mock's and the writer's inherit it
        try:
            os.nice(-10)
            print(f"nice {os.nice(0)} (the whole benchmark: mock, bridge, writer)")
        except OSError as exc:
            print(f"--nice not permitted here ({exc.strerror}): normal priority")
    main(opts.minutes, log=not opts.no_log)
