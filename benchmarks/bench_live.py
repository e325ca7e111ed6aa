"""Benchmark of the live view's cost to the control loop (not a test; issue 21).

The same lockstep flight against the in-process mock (its clock waits for every answer, so both
flights fly the same cycles), twice in one run: without ``--live`` (the baseline), then with a
live view and a Foxglove client subscribed to every channel (the ``websockets`` package speaking
the SDK's protocol, reading every frame). Figures:

- **loop latency** p50 / p99 (ms): receive of the attitude sample → send of the setpoint, the
  report's figure, for each flight, and the ratio live / baseline;
- the live view's rows published and dropped, the frames the client received;
- the MCAP export of the flight log at the end (ms, and µs per row): what ``fly`` spends after
  the hand-over to write ``flight.mcap``.

``python benchmarks/bench_live.py [seconds]`` (default 60 s of flight at 100 Hz).
"""

from __future__ import annotations

import asyncio
import json
import threading
import time
from pathlib import Path
from tempfile import TemporaryDirectory
from typing import Any

from _cli import parser  # benchmarks/_cli.py: run as a script, its folder is on the path

from sitl_mock.endpoint import MockConfig
from sitl_mock.mock import SitlMock
from vt_offboard.bridge import Bridge, FlyConfig
from vt_offboard.config import build_controller
from vt_offboard.flight import FlightConfig
from vt_offboard.flightlog import read_flight_log
from vt_offboard.trajectory import paper_trajectory
from vt_offboard.viewer.live import LiveView
from vt_offboard.viewer.mcap_file import write_flight_mcap


def _client(port: int, ready: threading.Event, counts: dict[str, int]) -> None:
    import websockets

    async def run() -> None:
        async with websockets.connect(
            f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"], max_size=None
        ) as ws:
            try:
                while True:
                    frame = await ws.recv()
                    if isinstance(frame, str):
                        msg = json.loads(frame)
                        if msg["op"] == "advertise":
                            subs = [
                                {"id": ch["id"], "channelId": ch["id"]} for ch in msg["channels"]
                            ]
                            await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                            ready.set()
                    else:
                        counts["frames"] = counts.get("frames", 0) + 1
            except websockets.ConnectionClosed:
                return

    asyncio.run(run())


def fly(seconds: float, out: Path, live: LiveView | None) -> Any:
    mock_cfg = MockConfig.ideal(bind=("127.0.0.1", 0), target=None, lockstep=True)
    with SitlMock(mock_cfg) as mock:
        host, port = mock.address
        cfg = FlyConfig(
            connect=f"udpout:{host}:{port}",
            arm=True,
            log_dir=out,
            duration_s=seconds,
            flight=FlightConfig(takeoff_s=2.0, ramp_s=3.0),
            lockstep=True,
        )
        return Bridge(cfg, build_controller(g=9.80665), paper_trajectory(), live=live).run()


def main() -> None:
    cli = parser(__doc__)
    cli.add_argument("seconds", nargs="?", type=float, default=60.0, help="flight length (s)")
    seconds = cli.parse_args().seconds
    with TemporaryDirectory() as tmp:
        base = fly(seconds, Path(tmp) / "base", None)
        view = LiveView("127.0.0.1:0")
        ready, counts = threading.Event(), {}
        client = threading.Thread(target=_client, args=(view.port, ready, counts), daemon=True)
        client.start()
        if not ready.wait(30.0):
            raise SystemExit("the client did not subscribe")
        try:
            live = fly(seconds, Path(tmp) / "live", view)
        finally:
            view.close()
            client.join(timeout=30.0)
        lg = read_flight_log(Path(base.log_path))
        t0 = time.perf_counter()
        write_flight_mcap(lg, Path(tmp) / "again.mcap")
        export_s = time.perf_counter() - t0
    print(f"lockstep flight of {seconds:g} s at 100 Hz, {base.cycles} / {live.cycles} cycles")
    print(f"{'':22}{'p50 (ms)':>10}{'p99 (ms)':>10}")
    print(f"{'without --live':22}{base.latency_p50_ms:10.3f}{base.latency_p99_ms:10.3f}")
    print(f"{'with --live + viewer':22}{live.latency_p50_ms:10.3f}{live.latency_p99_ms:10.3f}")
    print(
        f"{'ratio live / baseline':22}{live.latency_p50_ms / base.latency_p50_ms:10.2f}"
        f"{live.latency_p99_ms / base.latency_p99_ms:10.2f}"
    )
    s = view.stats()
    print(
        f"live view: {s['published_rows']} rows published, {s['dropped_rows']} dropped, "
        f"{s['errors']} errors; the client received {counts.get('frames', 0)} message frames"
    )
    print(
        f"flight.mcap export: {export_s * 1000:.0f} ms for {len(lg)} rows "
        f"({export_s / max(len(lg), 1) * 1e6:.0f} µs per row)"
    )


if __name__ == "__main__":
    main()
