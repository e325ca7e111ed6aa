"""Benchmark of the bridge: prints its figures (not a test).

The mock runs in its own process (``sitl-mock``), so the bridge's timing is not disturbed by
sharing the interpreter; the bridge asks for ATTITUDE_QUATERNION at 250 Hz and answers every
sample. Figures: receive-to-send latency p50 / p99 (target p99 < 1 ms) and the sustained output
rate.
"""

from __future__ import annotations

import socket
import subprocess
import sys
import time
from tempfile import TemporaryDirectory

from _cli import parser  # benchmarks/_cli.py: run as a script, its folder is on the path

from vt_offboard.bridge import Bridge
from vt_offboard.config import FlightSettings, FlyCommand, LawSettings, LinkSettings


def _free_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = int(s.getsockname()[1])
    s.close()
    return port


def main(duration_s: float = 10.0, rate_hz: float = 250.0) -> None:
    port = _free_port()
    mock = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "sitl_mock.cli",
            "--bind",
            f"127.0.0.1:{port}",
            "--no-target",
            "--physics-hz",
            "500",
        ],
        stdout=subprocess.DEVNULL,
    )
    try:
        time.sleep(1.0)
        with TemporaryDirectory() as tmp:
            cmd = FlyCommand(
                link=LinkSettings(connect=f"udpout:127.0.0.1:{port}"),
                flight=FlightSettings(arm=True, duration=duration_s, rate_hz=rate_hz, log_dir=tmp),
                law=LawSettings(preset="paper", gravity=9.80665),
            )
            rep = Bridge(cmd.fly_config(), cmd.law.build(), cmd.trajectory.build()).run()
    finally:
        mock.terminate()
        mock.wait(timeout=5)
    print(
        f"telemetry ATTITUDE_QUATERNION requested at {rate_hz:g} Hz, {rep.cycles} cycles over "
        f"{rep.flight_time_s:.1f} s of flight"
    )
    print(
        f"receive-to-send latency: p50 {rep.latency_p50_ms:.3f} ms, "
        f"p99 {rep.latency_p99_ms:.3f} ms (target p99 < 1 ms)"
    )
    print(
        f"sustained output rate: {rep.output_rate_hz:.1f} Hz; "
        f"tracking RMS {rep.rms_error_m * 100:.2f} cm"
    )


if __name__ == "__main__":
    parser(__doc__).parse_args()
    main()
