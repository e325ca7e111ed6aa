"""``fly --live`` and ``replay --live``: a Foxglove client receives the flight (issue 21, 4).

The client is the ``websockets`` package speaking Foxglove's WebSocket protocol by hand (the
``foxglove.sdk.v1`` subprotocol the SDK's server accepts: it answers ``foxglove.websocket.v1``
with HTTP 400 in 0.30): it reads the server's ``advertise``, subscribes, and decodes each binary
message-data frame (opcode 1, subscription id, log time, payload); protobuf payloads with the
schema the server advertised. What it received is checked against ``flight.npz``.
"""

from __future__ import annotations

import asyncio
import base64
import json
import math
import socket
import struct
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from sitl_mock.mock import SitlMock
from tests.e2e.conftest import mock_config
from vt_offboard.bridge import Bridge, FlyConfig
from vt_offboard.cli import main
from vt_offboard.config import build_controller
from vt_offboard.flight import FlightConfig
from vt_offboard.flightlog import FlightLog, read_flight_log
from vt_offboard.stop import StopRequest
from vt_offboard.trajectory import paper_trajectory

pytest.importorskip("foxglove")
websockets = pytest.importorskip("websockets")
Schema = pytest.importorskip("mcap.records").Schema
DecoderFactory = pytest.importorskip("mcap_protobuf.decoder").DecoderFactory

pytestmark = pytest.mark.e2e
Got = dict[str, list[tuple[int, Any]]]
WANTED = ("/law/lyapunov", "/tf", "/supervisor")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
    return port


async def _listen(
    port: int,
    deadline_s: float,
    ready: threading.Event | None = None,
    times: list[int] | None = None,
) -> Got:
    """Connect (retrying until the server is up), subscribe to WANTED as they are advertised
    (``ready`` set once all are), and collect (log time ns, decoded message) until the server
    closes the connection; the server's clock broadcasts (ns) into ``times`` when given."""
    end = time.monotonic() + deadline_s
    while True:
        try:
            ws = await websockets.connect(
                f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"], open_timeout=2
            )
            break
        except OSError:
            if time.monotonic() > end:
                raise
            await asyncio.sleep(0.05)
    got: dict[str, list[tuple[int, Any]]] = {t: [] for t in WANTED}
    decoders: dict[int, tuple[str, Any]] = {}
    protobuf = DecoderFactory()
    async with ws:
        try:
            while time.monotonic() < end:
                frame = await asyncio.wait_for(ws.recv(), timeout=end - time.monotonic())
                if isinstance(frame, str):
                    msg = json.loads(frame)
                    if msg["op"] != "advertise":
                        continue
                    subs = []
                    for ch in msg["channels"]:
                        if ch["topic"] not in WANTED:
                            continue
                        sub_id = len(decoders) + 1
                        if ch["encoding"] == "json":
                            decode: Any = json.loads
                        else:
                            schema = Schema(
                                id=sub_id,
                                name=ch["schemaName"],
                                encoding=ch["schemaEncoding"],
                                data=base64.b64decode(ch["schema"]),
                            )
                            decode = protobuf.decoder_for(ch["encoding"], schema)
                        decoders[sub_id] = (ch["topic"], decode)
                        subs.append({"id": sub_id, "channelId": ch["id"]})
                    if subs:
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                    if ready is not None and len(decoders) == len(WANTED):
                        ready.set()
                elif frame[0] == 1:  # message data
                    sub_id, log_time = struct.unpack_from("<IQ", frame, 1)
                    topic, decode = decoders[sub_id]
                    got[topic].append((log_time, decode(bytes(frame[13:]))))
                elif frame[0] == 2 and times is not None:  # time: u64 ns
                    times.append(struct.unpack_from("<Q", frame, 1)[0])
        except websockets.ConnectionClosed:
            pass  # the flight is over: the server stopped
    return got


def _fly_with_live(tmp: Path, port: int, result: dict[str, int]) -> None:
    with SitlMock(mock_config(4.0, initial_yaw_deg=30.0)) as mock:
        host, mport = mock.address
        argv = [
            "fly", "--connect", f"udpout:{host}:{mport}", "--arm", "--lockstep",
            "--duration", "3", "--takeoff-s", "2", "--ramp-s", "3", "--log", str(tmp),
            "--no-plots", "-q", "--live", f"127.0.0.1:{port}",
        ]  # fmt: skip
        result["rc"] = main(argv, stop=StopRequest())


def _check_against_log(got: Got, lg: FlightLog) -> None:
    """Every message received is its row's values, the row found by the autopilot time (a
    time two rows share, a sample's cycle and a timer's in the hand-over: either row)."""
    c = lg.columns
    rows_at: dict[int, list[int]] = {}
    for k, t in enumerate(c["t_s"]):
        rows_at.setdefault(round(float(t) * 1e9), []).append(k)

    def same(got_v: Any, want: float) -> bool:
        return bool(got_v == want or (got_v is None and math.isnan(want)))

    for ns, msg in got["/law/lyapunov"]:
        assert any(all(same(msg[key], c[key][k]) for key in ("V", "W", "xi")) for k in rows_at[ns])
    for ns, tf in got["/tf"]:
        tr = tf.translation
        assert any(
            (tr.x, tr.y, tr.z) == (c["y_ned"][k], c["x_ned"][k], -c["z_ned"][k])
            for k in rows_at[ns]
        )
    for ns, sup in got["/supervisor"]:
        assert any(sup["action_code"] == c["action"][k] for k in rows_at[ns])
        assert sup["action"] in ("fly", "handover")


def test_every_row_of_a_flight_reaches_a_subscribed_viewer(tmp_path: Path) -> None:
    """The bridge with a live view whose client subscribed before the flight: each row is
    published or dropped (counted, never waited for), and each published row arrives."""
    from vt_offboard.viewer.live import LiveView

    view = LiveView("127.0.0.1:0")
    ready = threading.Event()
    got: Got = {}
    client = threading.Thread(
        target=lambda: got.update(asyncio.run(_listen(view.port, 120.0, ready)))
    )
    client.start()
    try:
        assert ready.wait(30.0), "the client did not subscribe"
        with SitlMock(mock_config(4.0, initial_yaw_deg=30.0)) as mock:
            host, mport = mock.address
            cfg = FlyConfig(
                connect=f"udpout:{host}:{mport}", arm=True, log_dir=tmp_path, duration_s=3.0,
                flight=FlightConfig(takeoff_s=2.0, ramp_s=3.0), lockstep=True,
            )  # fmt: skip
            bridge = Bridge(cfg, build_controller(g=9.80665), paper_trajectory(), live=view)
            report = bridge.run()
        assert report.outcome == "completed", report.reason
    finally:
        view.close()  # publishes what is queued, then stops the server: the client returns
        client.join(timeout=60.0)
    lg = read_flight_log(Path(report.log_path))
    # the 2 s transfer and 3 s route at 100 Hz: 500 rows and the hand-over's; 200 is a floor
    # for "a flight", the equality is the point
    assert view.published_rows + view.dropped_rows == len(lg) > 200
    assert view.errors == 0
    for topic in WANTED:
        assert len(got[topic]) == view.published_rows, topic
    _check_against_log(got, lg)


def test_the_live_clock_and_log_times_never_go_back() -> None:
    """A free-running flight's autopilot clock steps back a few ms now and then; a viewer
    (Lichtblick, Foxglove) takes a server clock going back as a seek and clears its 3-D scene and
    state transitions. The clock broadcast and the log times hold instead."""
    from vt_offboard.flightlog import COLUMNS
    from vt_offboard.viewer.live import LiveView

    t_s = [5.0 + 0.01 * k for k in range(40)]
    t_s[10] = t_s[9] - 0.003
    t_s[25] = t_s[24] - 0.001
    col = {c: i for i, c in enumerate(COLUMNS)}
    rows = []
    for t in t_s:
        row = [math.nan] * len(COLUMNS)
        row[col["t_s"]] = t
        for c in ("x_ned", "y_ned", "z_ned", "qx", "qy", "qz"):
            row[col[c]] = 0.0
        row[col["qw"]] = 1.0
        rows.append(row)
    held_ns = [round(max(t_s[: k + 1]) * 1e9) for k in range(len(t_s))]  # the running maximum

    view = LiveView("127.0.0.1:0")
    ready = threading.Event()
    got: Got = {}
    times: list[int] = []
    client = threading.Thread(
        target=lambda: got.update(asyncio.run(_listen(view.port, 60.0, ready, times)))
    )
    client.start()
    try:
        assert ready.wait(30.0), "the client did not subscribe"
        view.start_flight({})
        for row in rows:
            view.offer(row)
        # stopping the server may cut what is still in flight: wait for the last row's clock
        # (sent after its messages, on the same socket), 30 s at most
        end = time.monotonic() + 30.0
        while len(times) < len(rows) and time.monotonic() < end:
            time.sleep(0.01)
    finally:
        view.close()
        client.join(timeout=60.0)
    assert (view.published_rows, view.dropped_rows, view.errors) == (len(rows), 0, 0)
    assert times == held_ns
    assert [t for t, _ in got["/tf"]] == held_ns
    assert [t for t, _ in got["/law/lyapunov"]] == held_ns


def test_fly_live_from_the_command_line(tmp_path: Path) -> None:
    """``fly --live HOST:PORT`` starts the server and feeds it: a client that connects while
    the flight sets up receives the flight's rows (how many depends on when it connected: a
    lockstep flight takes well under a second here)."""
    port = _free_port()
    result: dict[str, int] = {}
    flight = threading.Thread(target=_fly_with_live, args=(tmp_path / "f", port, result))
    flight.start()
    try:
        got = asyncio.run(_listen(port, deadline_s=120.0))
    finally:
        flight.join(timeout=120.0)
    assert result.get("rc") == 0
    assert got["/law/lyapunov"] and got["/tf"]
    _check_against_log(got, read_flight_log(tmp_path / "f" / "flight.npz"))


def test_replay_live_plays_the_mcap_at_its_pace(tmp_path: Path) -> None:
    """The log of a flight, played from its MCAP 20 times faster: every row arrives, in order,
    with the flight log's values."""
    port = _free_port()
    result: dict[str, int] = {}
    flight = threading.Thread(target=_fly_with_live, args=(tmp_path / "f", _free_port(), result))
    flight.start()
    flight.join(timeout=120.0)
    assert result.get("rc") == 0
    mcap = tmp_path / "f" / "flight.mcap"
    out: dict[str, int] = {}

    def replay() -> None:
        out["rc"] = main(
            ["replay", str(mcap), "--out", str(tmp_path / "r"), "--no-plots",
             "--live", f"127.0.0.1:{port}", "--live-speed", "20"],
            stop=StopRequest(),
        )  # fmt: skip

    player = threading.Thread(target=replay)
    player.start()
    try:
        got = asyncio.run(_listen(port, deadline_s=120.0))
    finally:
        player.join(timeout=120.0)
    assert out.get("rc") == 0
    lg = read_flight_log(tmp_path / "f" / "flight.npz")
    # the player waits for a subscription (the client's one subscribe asks for all three),
    # then plays: every row arrives, in the log's order
    times = [ns for ns, _ in got["/law/lyapunov"]]
    assert times == [round(float(t) * 1e9) for t in lg.columns["t_s"]]
    V = np.array([np.nan if m["V"] is None else m["V"] for _, m in got["/law/lyapunov"]])
    np.testing.assert_array_equal(V, lg.columns["V"])
    assert len(got["/tf"]) == len(lg)
