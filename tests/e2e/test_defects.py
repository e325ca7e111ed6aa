"""Defects found by reading the integration code (issue 8, item 5), each over real UDP sockets
against the mock: the mock's own state (mode, parameters, what it received) is the truth."""

from __future__ import annotations

import os
import socket
import struct
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.mock import SitlMock
from sitl_mock.modes import Flavour
from sitl_mock.vehicle import VehicleParams
from tests.e2e.conftest import fly, mock_config, replace
from tests.e2e.tlog_frames import OUR_SYSTEM
from tests.mock.client import Client
from vt_offboard.bridge import Bridge, FlyConfig
from vt_offboard.cli import main
from vt_offboard.config import build_controller
from vt_offboard.errors import InvalidStateError
from vt_offboard.flight import FlightLaw
from vt_offboard.flightlog import read_flight_log
from vt_offboard.mavlink.link import Link, UdpIn
from vt_offboard.trajectory import paper_trajectory

pytestmark = pytest.mark.e2e
SPEED = 2.0  # the mock and the bridge share 2 loaded cores: 4x stalls


def test_law_refusals_land_after_fallback_s_and_exit_6(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """From 1 s into the route the law refuses every state: after ``--fallback-s`` the bridge
    must command the autopilot's land and exit 6 (today it falls back until the end)."""
    step = FlightLaw.step
    refuse_after_s = 5.0 + 1.0  # the 5 s transfer, then 1 s of the route

    def refusing(self: FlightLaw, t_s: float, *a: Any, **kw: Any) -> Any:
        assert self.anchor is not None
        if t_s - self.anchor.t0_s > refuse_after_s:
            raise InvalidStateError("xi = 1.5 >= eps = 1 (injected)")
        return step(self, t_s, *a, **kw)

    monkeypatch.setattr(FlightLaw, "step", refusing)
    with SitlMock(mock_config(SPEED)) as mock:
        host, port = mock.address
        argv = ["fly", "--connect", f"udpout:{host}:{port}", "--arm", "--duration", "10"]
        rc = main([*argv, "--lockstep", "--fallback-s", "0.5", "--log", str(tmp_path)])
        assert rc == 6, "a state the law refuses must end in a land (exit 6)"
        assert mock.autopilot.mode.name == "AUTO.LAND"
    log = read_flight_log(tmp_path / "flight.npz")
    assert "law refused the state" in log.meta["report"]["reason"]
    c = log.columns
    t, action = c["t_s"], c["action"]
    t0 = log.meta["anchor"]["t0_s"]
    # 1 ms: the rounding of t − t0 on the millisecond clock; a cycle is 10 ms
    assert not np.any((action == 0) & (t - t0 > refuse_after_s + 1e-3)), "a refused state flew"
    i_land = int(np.argmax(action == 2))
    assert action[i_land] == 2, "no land row in the log"
    i0 = i_land  # the fallback that led to the land: the run of FALLBACK rows before it
    while i0 > 0 and action[i0 - 1] == 1:
        i0 -= 1
    assert i0 < i_land
    # it began with the refusals: on the first cycle past refuse_after_s, one 10 ms period at
    # most later (lockstep: a cycle on every sample; 1e-6 s for the rounding)
    assert t[i0] - t0 <= refuse_after_s + 0.01 + 1e-6, t[i0] - t0
    # the land comes on the first cycle at or after --fallback-s of fallback, not before
    assert t[i_land] - t[i0] >= 0.5
    assert t[i_land - 1] - t[i0] < 0.5


# -- integer parameters, the ArduPilot way (defects 4 and 5) --------------------------------------
def test_mock_ardupilot_sends_int_params_cast_to_float() -> None:
    """ArduPilot's AP_Param::cast_to_float: GUID_OPTIONS = 8 goes out as 8.0 (PX4: bytewise)."""
    with SitlMock(mock_config(SPEED, Flavour.ARDUPILOT)) as mock:
        with mock.lock:
            assert mock.autopilot.params.set("GUID_OPTIONS", 8) is None
        c = Client(mock.address)
        try:
            t0 = time.monotonic()
            c.conn.mav.param_request_read_send(1, 1, b"GUID_OPTIONS", -1)
            pv = c.wait_for("PARAM_VALUE", lambda m: m.param_id == "GUID_OPTIONS", since=t0)
        finally:
            c.close()
    assert pv.param_type == mavlink.MAV_PARAM_TYPE_INT32
    assert pv.param_value == 8.0


def test_mock_ardupilot_reads_param_set_by_value() -> None:
    """ArduPilot's AP_Param::set_float: PARAM_SET 9.0 sets 9, and the echo says 9.0."""
    with SitlMock(mock_config(SPEED, Flavour.ARDUPILOT)) as mock:
        c = Client(mock.address)
        try:
            t0 = time.monotonic()
            c.conn.mav.param_set_send(1, 1, b"GUID_OPTIONS", 9.0, mavlink.MAV_PARAM_TYPE_INT32)
            pv = c.wait_for("PARAM_VALUE", lambda m: m.param_id == "GUID_OPTIONS", since=t0)
        finally:
            c.close()
        with mock.lock:
            assert mock.autopilot.params["GUID_OPTIONS"] == 9
    assert pv.param_value == 9.0


def test_mock_px4_keeps_int_params_bytewise() -> None:
    with SitlMock(mock_config(SPEED)) as mock:
        c = Client(mock.address)
        try:
            t0 = time.monotonic()
            raw = struct.unpack("<f", struct.pack("<i", 4))[0]
            c.conn.mav.param_set_send(1, 1, b"COM_OBL_RC_ACT", raw, mavlink.MAV_PARAM_TYPE_INT32)
            pv = c.wait_for("PARAM_VALUE", lambda m: m.param_id == "COM_OBL_RC_ACT", since=t0)
        finally:
            c.close()
        with mock.lock:
            assert mock.autopilot.params["COM_OBL_RC_ACT"] == 4
    assert struct.unpack("<i", struct.pack("<f", pv.param_value))[0] == 4


def _level_setpoint_thrusts(tlog: Path) -> list[float]:
    """The thrust of every level-attitude SET_ATTITUDE_TARGET we sent, read with pymavlink."""
    conn = mavutil.mavlink_connection(str(tlog))
    out = []
    try:
        while (m := conn.recv_match(type="SET_ATTITUDE_TARGET")) is not None:
            if (
                m.get_srcSystem() == OUR_SYSTEM and m.type_mask == 7
            ):  # rates ignored: attitude + thrust
                out.append(float(m.thrust))
    finally:
        conn.close()
    return out


def test_ardupilot_with_guid_options_8_flies_and_falls_back_at_hover_thrust(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A real ArduCopter's GUID_OPTIONS = 8 (sent as 8.0) flies without --fix-guid-options, and
    a fallback then sends the hover thrust (thrust is thrust), not ArduPilot's climb-rate 0.5.
    The fallback: the law refuses the states from 2 s to 2.3 s into the route (in lockstep, so
    the window is in the autopilot's time whatever the machine's load)."""
    step = FlightLaw.step

    def refusing(self: FlightLaw, t_s: float, *a: Any, **kw: Any) -> Any:
        assert self.anchor is not None
        if 5.0 + 2.0 < t_s - self.anchor.t0_s < 5.0 + 2.3:  # after the 5 s transfer
            raise InvalidStateError("xi = 1.5 >= eps = 1 (injected)")
        return step(self, t_s, *a, **kw)

    monkeypatch.setattr(FlightLaw, "step", refusing)
    heavy = VehicleParams.ideal(max_thrust_per_rotor_n=7.0)  # hover thrust 9.80665 / 28 = 0.350
    # by hand: 1 kg × g over 4 rotors × 7 N (to rounding only)
    assert heavy.hover_thrust == pytest.approx(9.80665 / 28, rel=1e-12)
    with SitlMock(mock_config(SPEED, Flavour.ARDUPILOT, vehicle=heavy)) as mock:
        assert mock.config.lockstep
        with mock.lock:
            assert mock.autopilot.params.set("GUID_OPTIONS", 8) is None
        _, rep = fly(mock, tmp_path, duration_s=3.0)
        assert rep.outcome == "completed"
        with mock.lock:
            assert mock.autopilot.params["GUID_OPTIONS"] == 8, "it was never changed"
    # the refusal window (2.0, 2.3) s of the route: 0.3 s of 10 ms cycles in lockstep, 30 of
    # them, 29 where both ends fall on a sample
    assert 29 <= rep.fallback_cycles <= 30, rep.fallback_cycles
    thrusts = _level_setpoint_thrusts(tmp_path / "flight.tlog")
    assert len(thrusts) >= 29  # those, and the hand-over's level setpoints after the route
    # the hover thrust, the vehicle's: MOT_THST_HOVER is reported exact (hover_param_exact)
    # and the in-flight estimate (FlightConfig.estimate_hover) moves it by 1.3e-5 on the
    # ideal vehicle here (float32 on the wire: 3e-8); 0.005 (1.4 %) is that with room. ArduPilot's
    # climb-rate 0.5 is 0.15 off, the law's own thrust on the route (its accelerations of
    # ~1 m/s², a tenth of g) ~0.035
    hover = heavy.hover_thrust
    worst = max(abs(t - hover) for t in thrusts)
    assert worst < 0.005, f"fallback thrusts {thrusts[:5]}… ({worst:.2e} from {hover})"


def test_ardupilot_fix_guid_options_sets_bit_3_by_value(tmp_path: Path) -> None:
    with SitlMock(mock_config(SPEED, Flavour.ARDUPILOT)) as mock:
        with mock.lock:
            assert mock.autopilot.params.set("GUID_OPTIONS", 1) is None
        _, rep = fly(mock, tmp_path, duration_s=1.0, fix_guid_options=True)
        assert rep.outcome == "completed"
        with mock.lock:
            assert mock.autopilot.params["GUID_OPTIONS"] == 1 | 8


# -- udpin: pinned to the autopilot (defect 2) ----------------------------------------------------
def test_udpin_pinned_to_the_autopilot_ignores_another_sender(tmp_path: Path) -> None:
    """The bridge listens (``udpin``) and the mock sends to it, as PX4 SITL does. Once flying, a
    rogue sender floods our port with junk, a ground station's HEARTBEAT and a HEARTBEAT that
    claims to be the autopilot in POSCTL: the flight must go on, nothing of ours may reach the
    rogue, and the spoofed messages are counted."""
    udp = UdpIn("127.0.0.1", 0)
    link = Link(udp)
    here = ("127.0.0.1", int(udp.sock.getsockname()[1]))
    rogue = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rogue.bind(("127.0.0.1", 0))
    rogue.setblocking(False)
    stop = threading.Event()
    got: list[int] = [0]  # bytes the rogue received from us

    def flood(mock: SitlMock) -> None:
        deadline = time.monotonic() + 60.0
        while not mock.autopilot.armed and time.monotonic() < deadline and not stop.is_set():
            time.sleep(0.005)
        spoof = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        posctl = 3 << 16
        while not stop.is_set():
            rogue.sendto(os.urandom(30), here)
            rogue.sendto(gcs.heartbeat_encode(6, 8, 0, 0, 4).pack(gcs), here)
            hb = spoof.heartbeat_encode(2, mavlink.MAV_AUTOPILOT_PX4, 129, posctl, 4)
            rogue.sendto(hb.pack(spoof), here)
            try:
                while True:
                    got[0] += len(rogue.recv(65535))
            except BlockingIOError:
                pass
            time.sleep(0.01)

    try:
        # lockstep: nothing here is about timing, and a loaded machine must not fail it
        with SitlMock(replace(mock_config(SPEED), target=here)) as mock:
            th = threading.Thread(target=flood, args=(mock,), daemon=True)
            th.start()
            cfg = FlyConfig(
                connect="unused",
                arm=True,
                log_dir=tmp_path,
                duration_s=3.0,
                lockstep=mock.config.lockstep,
            )
            bridge = Bridge(cfg, build_controller(g=9.80665), paper_trajectory(), link=link)
            try:
                rep = bridge.run()
            finally:
                stop.set()
                th.join(timeout=5.0)
            # the 5 s transfer and the 3 s route at 100 Hz: ~800; 100 says the flight streamed
            assert mock.endpoint.received["SET_ATTITUDE_TARGET"] > 100
    finally:
        link.close()
        rogue.close()
    assert rep.outcome == "completed", rep.reason
    assert got[0] == 0, f"{got[0]} bytes of ours went to the rogue sender"
    # three datagrams every 10 ms of wall time while it flew: hundreds; 10 says "counted"
    assert rep.link_counters.get("rx_foreign_addr", 0) > 10
