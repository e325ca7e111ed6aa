"""Soak: a 30-minute flight (simulated time, lockstep) against the in-process mock (not a test).

The mock's clock waits for every answer (lockstep), so the flight runs as fast as both sides go
and nothing depends on the wall clock but the wall-time figures themselves. Logged exactly as
``fly --log`` does (writer thread, chunks, ``.tlog``, the export at the end), signed (MAVLink 2
signing on both sides, as ``fly --signing-key`` against ``sitl-mock --signing-key``) unless
``--unsigned``.

A monitor thread samples, every 2 s of wall time: the autopilot's time, the process's resident
memory (``VmRSS``, the mock and the bridge together), the setpoints sent, the bridge's
per-cycle latencies (receive to send, wall) and the size of the log directory. Printed: one row
per simulated minute (setpoints per simulated second, latency p50/p99, RSS, log growth), then
the first and the last five minutes side by side: memory flat, rate steady, no latency growth.

``python benchmarks/bench_soak.py [minutes] [--unsigned]`` (default 30 minutes).
"""

from __future__ import annotations

import threading
import time
from pathlib import Path
from tempfile import TemporaryDirectory

import numpy as np
from _cli import parser  # benchmarks/_cli.py: run as a script, its folder is on the path

from sitl_mock.endpoint import MockConfig
from sitl_mock.mock import SitlMock
from vt_offboard.bridge import Bridge, FlyConfig
from vt_offboard.config import build_controller
from vt_offboard.mavlink.link import Link, UdpOut
from vt_offboard.mavlink.signing import LinkSecurity
from vt_offboard.trajectory import circle

KEY = bytes(range(101, 133))  # a benchmark's key, not a secret


def rss_mb() -> float:
    """This process's resident memory (MB), from /proc."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def dir_bytes(path: Path) -> int:
    """Bytes of the files under ``path`` (0 if it does not exist yet)."""
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file()) if path.exists() else 0


class Monitor(threading.Thread):
    """Samples the flight every ``period_s`` of wall time until stopped."""

    def __init__(self, bridge: Bridge, log_dir: Path, period_s: float = 2.0) -> None:
        super().__init__(daemon=True)
        self.bridge, self.log_dir, self.period_s = bridge, log_dir, period_s
        self.rows: list[tuple[float, float, float, int, int, int]] = []
        self.stop = threading.Event()

    def run(self) -> None:
        while not self.stop.wait(self.period_s):
            b = self.bridge
            s = b.session
            if b.phase != "flying" or s is None or s.telem is None or b._t_fly0 is None:
                continue
            t_s = s.telem.clock.now(time.monotonic()) - b._t_fly0
            self.rows.append(
                (
                    t_s,
                    time.monotonic(),
                    rss_mb(),
                    b.recorder.cycles,
                    len(b.recorder.latencies_s),
                    dir_bytes(self.log_dir),
                )
            )


def main(minutes: float = 30.0, signed: bool = True) -> None:
    key = KEY if signed else None
    mock_cfg = MockConfig.ideal(
        bind=("127.0.0.1", 0),
        target=None,
        speedup=1.0,
        lockstep=True,
        initial_yaw_deg=30.0,
        signing_key=key,
    )
    rss0 = rss_mb()
    with SitlMock(mock_cfg) as mock, TemporaryDirectory() as tmp:
        host, port = mock.address
        link = Link(UdpOut(host, port), tlog=Path(tmp) / "link.tlog", signing_key=key)
        cfg = FlyConfig(
            connect="unused",
            arm=True,
            duration_s=60.0 * minutes,
            lockstep=True,
            log_dir=Path(tmp) / "log",
            security=LinkSecurity(signing_key=key),
        )
        traj = circle(radius_m=1.0, period_s=10.0, altitude_m=1.0)
        bridge = Bridge(cfg, build_controller(g=9.80665), traj, link=link)
        mon = Monitor(bridge, Path(tmp))
        mon.start()
        t0 = time.perf_counter()
        rep = bridge.run()
        wall = time.perf_counter() - t0
        mon.stop.set()
        mon.join()
        link.close()
        latencies = np.asarray(bridge.recorder.latencies_s) * 1e3
        log_mb = Path(rep.log_path).stat().st_size / 1e6
        tlog_mb = (Path(tmp) / "link.tlog").stat().st_size / 1e6
        mock_refused = dict(mock.endpoint.link.refused)
    rows = np.array(mon.rows)
    print(
        f"soak: {rep.flight_time_s / 60:.1f} min simulated ({rep.outcome}: {rep.reason}), "
        f"{'signed' if signed else 'unsigned'}, {rep.cycles} setpoints in {wall:.0f} s wall "
        f"({rep.flight_time_s / wall:.1f}x real time); RMS error {rep.rms_error_m * 100:.2f} cm"
    )
    print(
        f"RSS before the mock {rss0:.1f} MB; link counters {rep.link_counters}; "
        f"mock refused {mock_refused or 'nothing'}"
    )
    print(f"flight.npz {log_mb:.1f} MB, link.tlog {tlog_mb:.1f} MB")
    print()
    print(" min | setpoints/s | latency p50 ms | p99 ms | RSS MB | log MB (+/min)")
    prev_log = 0
    per_min: list[tuple[float, float, float, float]] = []
    for m in range(int(np.ceil(rows[-1, 0] / 60.0)) if len(rows) else 0):
        sel = (rows[:, 0] >= 60 * m) & (rows[:, 0] < 60 * (m + 1))
        if sel.sum() < 2:
            continue
        r = rows[sel]
        rate = (r[-1, 3] - r[0, 3]) / max(r[-1, 0] - r[0, 0], 1e-9)
        lat = latencies[int(r[0, 4]) : int(r[-1, 4])]
        p50, p99 = (np.percentile(lat, 50), np.percentile(lat, 99)) if len(lat) else (0.0, 0.0)
        log_now = int(r[-1, 5])
        print(
            f"{m + 1:4d} | {rate:11.1f} | {p50:14.2f} | {p99:6.2f} | {r[-1, 2]:6.1f} | "
            f"{log_now / 1e6:6.2f} (+{(log_now - prev_log) / 1e6:.2f})"
        )
        prev_log = log_now
        per_min.append((rate, p50, p99, r[-1, 2]))
    if len(per_min) >= 10:
        a, b = np.array(per_min[:5]), np.array(per_min[-5:])
        print()
        print(
            f"first 5 min vs last 5 min: setpoints/s {a[:, 0].mean():.1f} vs {b[:, 0].mean():.1f};"
            f" latency p50 {a[:, 1].mean():.2f} vs {b[:, 1].mean():.2f} ms, p99 "
            f"{a[:, 2].mean():.2f} vs {b[:, 2].mean():.2f} ms; "
            f"RSS {a[0, 3]:.1f} -> {b[-1, 3]:.1f} MB"
        )


if __name__ == "__main__":
    cli = parser(__doc__)
    cli.add_argument("minutes", nargs="?", type=float, default=30.0, help="soak length (min)")
    cli.add_argument("--unsigned", action="store_true", help="MAVLink 2 without signing")
    opts = cli.parse_args()
    main(opts.minutes, signed=not opts.unsigned)
