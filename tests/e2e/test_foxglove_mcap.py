"""``flight.mcap`` beside the log (issue 21, item 3), read with the ``mcap`` package's reader.

One lockstep flight of the mock; its MCAP file is opened with ``mcap.reader`` (the protobuf
channels decoded by ``mcap-protobuf-support`` from the schemas the file carries), not with our
reader, and checked against ``flight.npz`` read with ``read_flight_log``. The frame checks use
scipy's rotations, not :mod:`vt_offboard.frames`.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("foxglove")
pytest.importorskip("mcap_protobuf")

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
from scipy.spatial.transform import Rotation

from sitl_mock.mock import SitlMock
from tests.e2e.conftest import fly, mock_config
from vt_offboard.flight import FlightConfig
from vt_offboard.flightlog import FlightLog, read_flight_log
from vt_offboard.replay.readers import detect_format
from vt_offboard.replay.report import analyse

pytestmark = pytest.mark.e2e

PER_CYCLE_JSON = (
    "/vehicle/telemetry",
    "/law/reference",
    "/law/error",
    "/law/attitude",
    "/law/command",
    "/law/lyapunov",
    "/supervisor",
    "/timing",
)


class Flown:
    """One flight: its log directory, the flight log and everything in the MCAP."""

    def __init__(self, directory: Path) -> None:
        self.dir = directory
        self.log: FlightLog = read_flight_log(directory / "flight.npz")
        self.schemas: dict[str, tuple[str, str, str]] = {}
        self.counts: dict[str, int] = {}
        self.meta: dict[str, Any] = {}
        self.json: dict[str, list[tuple[int, dict[str, Any]]]] = {}
        self.proto: dict[str, list[tuple[int, Any]]] = {}
        with open(directory / "flight.mcap", "rb") as fh:
            reader = make_reader(fh)
            summary = reader.get_summary()
            assert summary is not None
            for ch in summary.channels.values():
                sc = summary.schemas[ch.schema_id]
                self.schemas[ch.topic] = (sc.name, sc.encoding, ch.message_encoding)
            assert summary.statistics is not None
            self.counts = {
                summary.channels[i].topic: n
                for i, n in summary.statistics.channel_message_counts.items()
            }
            for rec in reader.iter_metadata():
                self.meta[rec.name] = dict(rec.metadata)
            protobuf = DecoderFactory()
            for sc, ch, msg in reader.iter_messages(log_time_order=False):
                if ch.message_encoding == "json":
                    self.json.setdefault(ch.topic, []).append((msg.log_time, json.loads(msg.data)))
                else:
                    decode = protobuf.decoder_for(ch.message_encoding, sc)
                    assert decode is not None, ch.topic
                    self.proto.setdefault(ch.topic, []).append((msg.log_time, decode(msg.data)))


@pytest.fixture(scope="module")
def flown(tmp_path_factory: pytest.TempPathFactory) -> Flown:
    d = tmp_path_factory.mktemp("mcap")
    with SitlMock(mock_config(4.0, initial_yaw_deg=30.0)) as mock:
        _, report = fly(mock, d, duration_s=3.0, flight=FlightConfig(takeoff_s=2.0, ramp_s=3.0))
    assert report.outcome == "completed", report.reason
    assert report.mcap_path == str(d / "flight.mcap")
    assert not report.log_problems
    return Flown(d)


def test_the_mcap_holds_our_channels_with_foxglove_schemas(flown: Flown) -> None:
    s = flown.schemas
    assert s["/tf"] == ("foxglove.FrameTransform", "protobuf", "protobuf")
    assert s["/scene"] == ("foxglove.SceneUpdate", "protobuf", "protobuf")
    for topic in PER_CYCLE_JSON:
        name, encoding, message_encoding = s[topic]
        assert (encoding, message_encoding) == ("jsonschema", "json"), topic
        assert name.startswith("vt_offboard."), name
    assert set(s) == {"/tf", "/scene", *PER_CYCLE_JSON}
    # the flight log's metadata rides along: the replay rebuilds the law from it
    meta = json.loads(flown.meta["vt-offboard"]["meta"])
    assert meta["anchor"] == flown.log.meta["anchor"]
    assert meta["limits"] == flown.log.meta["limits"]


def test_one_message_per_row_on_every_per_cycle_channel(flown: Flown) -> None:
    n = len(flown.log)
    # the 2 s transfer and 3 s of the route at the default 100 Hz (lockstep: a row per sample,
    # 10 ms apart), then the hand-over's rows: at least 500
    assert n >= 500, n
    for topic in (*PER_CYCLE_JSON, "/tf"):
        assert flown.counts[topic] == n, topic
    # the scene on the first row, then on the first row at least 0.2 s of the autopilot's time
    # after the last (SCENE_PERIOD_S; rows 10 ms apart: 0.20..0.21 s), and once more for the
    # last piece (flush): span / 0.21 + 1 ..span / 0.2 + 2 (26 in 5.0 s here)
    t = flown.log.columns["t_s"]
    span = float(t[-1] - t[0])
    assert span / 0.21 + 1 <= flown.counts["/scene"] <= span / 0.2 + 2, flown.counts["/scene"]


def _rows_at(lg: FlightLog, fractions: tuple[float, ...]) -> list[int]:
    """Row indexes at those fractions of the flight whose t_s no other row shares."""
    t = lg.columns["t_s"]
    out = []
    for f in fractions:
        k = int(f * (len(t) - 1))
        while np.count_nonzero(t == t[k]) != 1:
            k += 1
        out.append(k)
    return out


def test_values_at_given_times_are_the_logs_columns(flown: Flown) -> None:
    lg, c = flown.log, flown.log.columns
    tf = dict(flown.proto["/tf"])
    by_time = {topic: dict(flown.json[topic]) for topic in PER_CYCLE_JSON}
    law_rows = np.flatnonzero(np.isfinite(c["T"]))
    for k in _rows_at(lg, (0.1, 0.5, 0.9)):
        ns = round(float(c["t_s"][k]) * 1e9)
        # the pose: ENU translation of the NED position, exactly (a swap and a sign)
        m = tf[ns]
        assert (m.parent_frame_id, m.child_frame_id) == ("world", "base_link")
        tr = m.translation
        assert (tr.x, tr.y, tr.z) == (c["y_ned"][k], c["x_ned"][k], -c["z_ned"][k])
        # the rotation (FLU → ENU): its z axis is the law's thrust axis n, its x axis the
        # vehicle's nose (the FRD x axis of the MAVLink quaternion, expressed in ENU)
        r = m.rotation
        R_enu_flu = Rotation.from_quat([r.x, r.y, r.z, r.w]).as_matrix()
        # 1e-12: the pose's rotation and n are float64 functions of the same float32 sample
        # (no float32 step between them: they differ by rounding, ~1e-16); an axis or a sign
        # mixed up is off by the tilt's sine, not 1e-12
        if k in law_rows:
            np.testing.assert_allclose(R_enu_flu[:, 2], lg.vec("n")[k], atol=1e-12)
        q_ned_frd = [c["qx"][k], c["qy"][k], c["qz"][k], c["qw"][k]]
        nose_ned = Rotation.from_quat(q_ned_frd).as_matrix()[:, 0]
        np.testing.assert_allclose(R_enu_flu[:, 0], nose_ned[[1, 0, 2]] * [1, 1, -1], atol=1e-12)
        assert m.timestamp.seconds * 10**9 + m.timestamp.nanos == ns
        # the JSON channels: the log's values, bit for bit
        ly = by_time["/law/lyapunov"][ns]
        # ξ's bound: this law's linear V_θ has ε = ∞ (logged), which JSON carries as null
        assert lg.meta["xi_eps"] == math.inf and ly["xi_eps"] is None and ly["W_bound"] == 0
        for key in ("V", "W", "xi"):
            assert ly[key] == c[key][k] or (ly[key] is None and math.isnan(c[key][k]))
        cmd = by_time["/law/command"][ns]
        assert cmd["thrust_norm"] == c["thrust_norm"][k]
        assert cmd["rate_cmd_frd_rad_s"] == [c[f"rate_cmd_{a}"][k] for a in "xyz"]
        err = by_time["/law/error"][ns]
        assert err["p_m"] == [c[f"p_{a}"][k] for a in "xyz"]
        # the same norm summed in another order than numpy's: a few ulp apart (1e-15 ≈ 4.5 ulp)
        assert err["norm_m"] == pytest.approx(float(np.linalg.norm(lg.vec("p")[k])), rel=1e-15)
        ref = by_time["/law/reference"][ns]
        assert ref["p_ref_enu_m"] == [c[f"p_ref_{a}"][k] for a in "xyz"]
        sup = by_time["/supervisor"][ns]
        assert (sup["action"], sup["reason"], sup["mode"]) == ("fly", "", "OFFBOARD")
        assert sup["action_code"] == c["action"][k] == 0.0
    # the last rows are the hand-over's: their action and the reason the bridge gave
    last = dict(flown.json["/supervisor"])[round(float(c["t_s"][-1]) * 1e9)]
    assert c["action"][-1] == 3.0
    assert (last["action"], last["reason"]) == ("handover", "hand-over")


def test_the_scene_draws_the_flown_path_the_reference_and_the_fence(flown: Flown) -> None:
    c = flown.log.columns
    pieces: dict[str, list[Any]] = {"path": [], "reference": []}
    fences = []
    vehicles = 0
    for _, update in flown.proto["/scene"]:
        for e in update.entities:
            kind = e.id.split("/")[0]
            if kind in pieces:
                pieces[kind].append((e.id, [(p.x, p.y, p.z) for p in e.lines[0].points]))
            elif e.id == "geofence":
                fences.append([(p.x, p.y, p.z) for p in e.lines[0].points])
            elif e.id == "vehicle":
                vehicles += 1
                assert e.frame_id == "base_link"
                assert e.frame_locked
    # the pieces, in order, joined where each starts (at the last point of the one before)
    for kind, want in (
        ("path", np.column_stack([c["y_ned"], c["x_ned"], -c["z_ned"]])),
        ("reference", flown.log.vec("p_ref")[np.isfinite(c["p_ref_x"])]),
    ):
        ids = [i for i, _ in pieces[kind]]
        assert ids == sorted(ids)
        got = [pieces[kind][0][1][0]] + [p for _, pts in pieces[kind] for p in pts[1:]]
        np.testing.assert_array_equal(np.array(got), want, err_msg=kind)
    # the geofence: the log's limits around its centre, the start the supervisor armed it at.
    # Resent with the vehicle on the first row, then every 1.0 s (STATIC_PERIOD_S) on the first
    # row at or past it (rows 10 ms apart: 1.00..1.01 s): 1 + int(span / 1.01) at least (5 in
    # 5.0 s), at most span / 1.0 + 1
    t = c["t_s"]
    span = float(t[-1] - t[0])
    assert 1 + int(span / 1.01) <= len(fences) <= span / 1.0 + 1, len(fences)
    assert vehicles == len(fences)
    box = np.array(fences[-1])
    lim = flown.log.meta["limits"]
    centre = np.array(flown.log.meta["fence_center_enu"])
    # 1e-12 m: the box's corners are the centre ± the limits in float64, nothing else (a
    # rounding of ~1e-15 m on a 15 m half-width); a limit mixed up with another is metres off
    np.testing.assert_allclose(
        box.min(axis=0),
        centre - [lim["fence_xy_m"], lim["fence_xy_m"], lim["fence_down_m"]],
        rtol=0,
        atol=1e-12,
    )
    np.testing.assert_allclose(
        box.max(axis=0),
        centre + np.array([lim["fence_xy_m"], lim["fence_xy_m"], lim["fence_up_m"]]),
        rtol=0,
        atol=1e-12,
    )
    assert len(box) == 24  # 12 edges
    first = np.array([c["y_ned"][0], c["x_ned"][0], -c["z_ned"][0]])
    # the start: where the first cycle stood. The ideal mock reports its truth and the vehicle
    # stands still on the ground from the fence's arming to the first cycle: the same float32
    # position (0.0 m apart here); 1e-6 m is slack only. A fence centred on the autopilot's local
    # origin instead is 0.3 m off (MockConfig.local_origin_offset_ned)
    assert np.linalg.norm(centre - first) < 1e-6, centre - first


def _same(a: Any, b: Any, where: str = "") -> None:
    if isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), where
        for k in a:
            _same(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _same(x, y, f"{where}[{i}]")
    elif isinstance(a, float) and math.isnan(a):
        assert isinstance(b, float) and math.isnan(b), where
    else:
        assert a == b, f"{where}: {a!r} != {b!r}"


def test_a_replay_of_the_mcap_is_the_replay_of_the_npz(flown: Flown) -> None:
    """Tolerance zero, by design: JSON carries each float64 as its shortest repr, which parses
    back to the same double, and the reader maps fields to columns with no arithmetic (the
    telemetry is carried as received, NED/FRD, not rebuilt from the ENU pose). So the replay
    sees the same arrays, and any difference in a metric is a value lost or altered."""
    mcap, npz = flown.dir / "flight.mcap", flown.dir / "flight.npz"
    assert detect_format(mcap) == "mcap"
    data_m, rep_m, m_mcap = analyse(mcap, None)
    data_n, rep_n, m_npz = analyse(npz, None)
    assert data_m.own is not None and data_n.own is not None
    assert set(data_m.own.columns) == set(data_n.own.columns)
    for name, col in data_n.own.columns.items():
        np.testing.assert_array_equal(data_m.own.columns[name], col, err_msg=name)
    assert (m_mcap.pop("format"), m_npz.pop("format")) == ("mcap", "own")
    assert (m_mcap.pop("file"), m_npz.pop("file")) == (str(mcap), str(npz))
    _same(m_mcap, m_npz)
    assert m_npz["samples"] > 200 and math.isfinite(m_npz["xi_max"])  # a replay of substance
    np.testing.assert_array_equal(rep_m.law.thrust, rep_n.law.thrust)
