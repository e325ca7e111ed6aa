"""MAVLink 2 signing end to end (issue 10, item 1), over real UDP sockets against the mock.

The mock's signing (sitl_mock/link.py, ArduPilot's order of checks) and the bridge's
(vt_offboard/mavlink/signing.py) are two implementations; the frames on the wire are checked by
the other side's. What an injected command would change is read from the mock's own state (its
mode, armed state, parameters, what its handlers received) and the bridge's (its telemetry, its
mode view), and the drop counters must account for every injected datagram. Lockstep: nothing
here depends on the machine's speed; every wait has a deadline.
"""

from __future__ import annotations

import socket
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.mock import SitlMock
from sitl_mock.modes import Behaviour, Flavour
from sitl_mock.process import MockProcess
from tests.e2e.attacks import fly_under_attack, still_flying, wait_for
from tests.e2e.conftest import fly, mock_config, replace
from tests.e2e.tlog_frames import OUR_SYSTEM
from vt_offboard.bridge import Bridge, FlyConfig
from vt_offboard.cli import main
from vt_offboard.config import build_controller
from vt_offboard.errors import LinkTimeout
from vt_offboard.flightlog import read_flight_log
from vt_offboard.mavlink.link import Link, UdpIn, UdpOut
from vt_offboard.mavlink.signing import LinkSecurity, timestamp_now
from vt_offboard.settings.flight import FlightSettings
from vt_offboard.trajectory import paper_trajectory

pytestmark = pytest.mark.e2e
SPEED = 2.0
KEY = bytes(range(7, 39))
WRONG_KEY = bytes(range(40, 72))
INJECTED = 10_000
PX4_POSCTL = 3 << 16
#: the loop's rate (rate_hz's default, 100 Hz) and the default take-off transfer (5 s): in
#: lockstep one attitude sample (ATTITUDE_QUATERNION and LOCAL_POSITION_NED are both asked
#: at the loop's rate on UDP: vt_offboard.mavlink.budget) and one setpoint per 1/RATE_HZ
RATE_HZ, TAKEOFF_S = FlightSettings().rate_hz, FlightSettings().takeoff_s


def _key_file(tmp: Path, key: bytes = KEY) -> Path:
    p = tmp / "signing.key"
    p.write_bytes(key.hex().encode() + b"\n")
    p.chmod(0o600)
    return p


def _codec(system_id: int, component_id: int, key: bytes | None = None, **sig: Any) -> Any:
    mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
    if key is not None:
        mav.signing.secret_key, mav.signing.sign_outgoing = key, True
        mav.signing.link_id = sig.get("link_id", 0)
        mav.signing.timestamp = sig.get("timestamp", timestamp_now())
    return mav


def test_a_signed_flight_completes_and_every_frame_is_signed(tmp_path: Path) -> None:
    with SitlMock(mock_config(SPEED, signing_key=KEY)) as mock:
        _, rep = fly(
            mock, tmp_path / "signed", duration_s=3.0, security=LinkSecurity(signing_key=KEY)
        )
        c_mock = dict(mock.endpoint.link.counters)
        got_setpoints = mock.endpoint.received["SET_ATTITUDE_TARGET"]
    with SitlMock(mock_config(SPEED)) as mock:
        _, plain = fly(mock, tmp_path / "plain", duration_s=3.0)
    assert rep.outcome == "completed", rep.reason
    # signing changes the frames, not what they carry: in lockstep the signed flight is the
    # unsigned one, the same tracking to rounding (was rms < 0.03 m, 1.2 cm measured: a
    # bound of the law's on the ideal mock, loose to what signing could do to the setpoints)
    assert rep.rms_error_m == pytest.approx(plain.rms_error_m, rel=1e-9)
    # the mock's check accepted everything we sent, and refused nothing: every setpoint of
    # the 5 s transfer and the 3 s route, one per 100 Hz sample (906 measured, with the
    # pre-stream's; was > 250)
    assert got_setpoints >= (TAKEOFF_S + 3.0) * RATE_HZ
    assert c_mock.get("rx_unsigned", 0) == c_mock.get("rx_bad_signature", 0) == 0
    assert c_mock.get("rx_replayed", 0) == 0
    # ours accepted every frame of the mock's as signed with the key
    # (the flight's two 100 Hz streams alone are 1600 frames; 4159 measured, every stream;
    # was > 1000)
    c = rep.link_counters
    assert c["rx_signed"] == c["rx"] >= 2 * (TAKEOFF_S + 3.0) * RATE_HZ
    assert c.get("rx_unsigned", 0) == c.get("rx_bad_signature", 0) == c.get("rx_replayed", 0) == 0
    log_counters = read_flight_log(tmp_path / "signed" / "flight.npz").meta["link_counters"]
    assert log_counters["rx_signed"] == c["rx_signed"]


def test_an_unsigned_bridge_cannot_command_a_signing_mock(tmp_path: Path) -> None:
    with SitlMock(mock_config(SPEED, signing_key=KEY)) as mock:
        # refused, our HEARTBEATs do not make us a peer: the mock never answers
        with pytest.raises(LinkTimeout, match="no autopilot HEARTBEAT"):
            fly(mock, tmp_path, duration_s=2.0, discover_timeout_s=2.0)
        assert not mock.autopilot.armed
        # our 1 Hz HEARTBEAT over the 2 s discovery wait: at its start and a second later
        assert mock.endpoint.link.refused["HEARTBEAT"] >= 2
        assert sum(mock.endpoint.received.values()) == 0
        assert not mock.endpoint.link.peers


def test_a_wrong_key_is_reported_at_discovery(tmp_path: Path) -> None:
    """The mock sends to our port (PX4 SITL's way, ``udpin``) with its key; ours differs."""
    udp = UdpIn("127.0.0.1", 0)
    link = Link(udp, signing_key=WRONG_KEY)
    here = ("127.0.0.1", int(udp.sock.getsockname()[1]))
    cfg = FlyConfig(connect="unused", arm=True, duration_s=2.0, discover_timeout_s=1.5)
    try:
        with SitlMock(replace(mock_config(SPEED, signing_key=KEY), target=here)) as mock:
            bridge = Bridge(cfg, build_controller(g=9.80665), paper_trajectory(), link=link)
            with pytest.raises(LinkTimeout, match=r"signing: dropped 0 unsigned, [1-9]\d* badly"):
                bridge.run()
            assert not mock.autopilot.armed
            assert sum(mock.endpoint.received.values()) == 0
    finally:
        link.close()


def test_the_cli_flies_signed_against_a_signing_mock_process(tmp_path: Path) -> None:
    """The pinned names: ``sitl-mock --signing-key FILE`` and ``vt-offboard fly --signing-key
    FILE``, each its own process's way (the mock in a subprocess)."""
    key = _key_file(tmp_path)
    args = ["--lockstep", "--ideal", "--speedup", "2", "--signing-key", str(key)]
    with MockProcess([*args, "--bind", "127.0.0.1:0", "--no-target"]) as mock:
        host, port = mock.address
        rc = main(
            [
                "fly",
                "--connect",
                f"udpout:{host}:{port}",
                "--arm",
                "--duration",
                "2",
                "--lockstep",
                "--log",
                str(tmp_path / "log"),
                "--signing-key",
                str(key),
            ]
        )
    assert rc == 0
    counters = read_flight_log(tmp_path / "log" / "flight.npz").meta["link_counters"]
    # the 5 s transfer and 2 s route's two 100 Hz streams alone (3942 measured; was > 500)
    assert counters["rx_signed"] == counters["rx"] >= 2 * (TAKEOFF_S + 2.0) * RATE_HZ


def test_setup_signing_hands_the_key_to_an_ardupilot_mock(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    key = _key_file(tmp_path)
    with SitlMock(mock_config(SPEED, Flavour.ARDUPILOT)) as mock:
        assert not mock.endpoint.link.signing
        host, port = mock.address
        rc = main(
            [
                "fly",
                "--connect",
                f"udpout:{host}:{port}",
                "--arm",
                "--duration",
                "1",
                "--lockstep",
                "--fix-guid-options",
                "--signing-key",
                str(key),
                "--setup-signing",
            ]
        )
        assert rc == 0
        link = mock.endpoint.link
        assert link.signing and link.counters["setup_signing"] >= 1
        # from now on an unsigned command is refused
        before = link.refused["COMMAND_LONG"]
        rogue = _codec(255, 190)
        _send([rogue.command_long_encode(1, 1, 400, 0, 0, 21196, 0, 0, 0, 0, 0).pack(rogue)], mock)
        wait_for(lambda: link.refused["COMMAND_LONG"] > before, "the unsigned command")
    out = capsys.readouterr()
    assert KEY.hex() not in out.out + out.err


def test_setup_signing_is_refused_for_px4_with_a_clear_message(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    key = _key_file(tmp_path)
    with SitlMock(mock_config(SPEED)) as mock:
        host, port = mock.address
        rc = main(
            [
                *("fly", "--connect", f"udpout:{host}:{port}", "--arm", "--lockstep"),
                *("--signing-key", str(key), "--setup-signing"),
            ]
        )
        assert not mock.autopilot.armed
    assert rc == 5
    assert "PX4 v1.16 does not implement MAVLink 2 signing" in capsys.readouterr().err


# -- 10,000 injected commands at each side ---------------------------------------------------------
def _send(frames: list[bytes], mock: SitlMock) -> None:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for f in frames:
            sock.sendto(f, mock.address)
    finally:
        sock.close()


class RecordingUdpOut(UdpOut):
    """``udpout`` that keeps a copy of every frame the bridge sends (genuine, signed: what an
    eavesdropper would record and replay)."""

    def __init__(self, host: str, port: int) -> None:
        super().__init__(host, port)
        self.sent: list[bytes] = []

    def send(self, data: bytes) -> None:
        super().send(data)
        if len(self.sent) < 5000:
            self.sent.append(bytes(data))


def _attacks_on_the_mock(recorded: list[bytes]) -> list[bytes]:
    """Disarm, a mode change, a full-thrust flip and a parameter change: unsigned (as us, as a
    ground station), signed with a wrong key, replayed (our own recorded frames) and signed
    with the key but stamped two minutes ago on a new stream (a recording of an earlier
    session)."""
    old = timestamp_now() - 120 * 100_000
    codecs = [
        _codec(OUR_SYSTEM, 191),
        _codec(255, 190),
        _codec(OUR_SYSTEM, 191, WRONG_KEY),
        _codec(255, 190, KEY, link_id=9, timestamp=old),
    ]
    out: list[bytes] = []
    for k in range(INJECTED):
        kind = k % 5
        if kind == 4:  # a replay of something we sent (setpoints, commands, heartbeats)
            out.append(recorded[k % len(recorded)])
            continue
        mav = codecs[(k // 5) % len(codecs)]
        if kind == 0:
            msg = mav.command_long_encode(1, 1, 400, 0, 0, 21196, 0, 0, 0, 0, 0)  # force disarm
        elif kind == 1:
            msg = mav.set_mode_encode(1, 1, PX4_POSCTL)
        elif kind == 2:
            msg = mav.set_attitude_target_encode(0, 1, 1, 128, [1, 0, 0, 0], 20.0, 0, 0, 1.0)
        else:
            msg = mav.param_set_encode(1, 1, b"COM_OF_LOSS_T", 60.0, 9)
        out.append(bytes(msg.pack(mav)))
    return out


def _attacks_on_the_bridge(sniffed: list[bytes]) -> list[bytes]:
    """What would change the bridge's view: a HEARTBEAT in POSCTL and disarmed, an upside-down
    attitude, a position 50 m away, another autopilot's HEARTBEAT; unsigned, signed with a
    wrong key, and the mock's own frames replayed."""
    codecs = [_codec(1, 1), _codec(1, 1, WRONG_KEY), _codec(77, 1)]
    out: list[bytes] = []
    t_ms = 10**9  # far in the future: only signing can refuse these
    for k in range(INJECTED):
        kind = k % 4
        if kind == 3:
            out.append(sniffed[k % len(sniffed)])
            continue
        mav = codecs[(k // 4) % len(codecs)]
        if kind == 0:
            msg = mav.heartbeat_encode(2, 12, 1, PX4_POSCTL, 4)
        elif kind == 1:
            msg = mav.attitude_quaternion_encode(t_ms + k, 0, 1, 0, 0, 9, 9, 9)
        else:
            msg = mav.local_position_ned_encode(t_ms + k, 50, 50, -50, 9, 9, 9)
        out.append(bytes(msg.pack(mav)))
    return out


def test_ten_thousand_injected_commands_change_nothing_on_either_side(tmp_path: Path) -> None:
    with SitlMock(mock_config(SPEED, signing_key=KEY)) as mock:
        host, port = mock.address
        mlink = mock.endpoint.link
        mlink.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        sniffer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sniffer.bind(("127.0.0.1", 0))
        sniffer.settimeout(0.2)
        mlink.peers.append(sniffer.getsockname())  # an eavesdropper on the mock's telemetry
        udp = RecordingUdpOut(host, port)
        link = Link(udp, signing_key=KEY)
        bridge_addr = udp.sock.getsockname()
        with mock.lock:
            loss_t = mock.autopilot.params["COM_OF_LOSS_T"]
        cfg = FlyConfig(
            connect="unused",
            arm=True,
            log_dir=tmp_path,
            # a cap: the flight is stopped (as Ctrl-C stops it) once the last injected datagram
            # was refused, since how fast they go out against how fast a lockstep flight runs
            # depends on the machine, and the attack must not outlast the flight
            duration_s=120.0,
            lockstep=True,
            security=LinkSecurity(signing_key=KEY),
        )
        bridge = Bridge(cfg, build_controller(g=9.80665), paper_trajectory(), link=link)
        seen: dict[str, Any] = {"modes": set(), "armed": set(), "views": set(), "sent": [0, 0]}

        def refused_by_mock() -> int:
            c = mlink.counters
            return c["rx_unsigned"] + c["rx_bad_signature"] + c["rx_replayed"]

        def dropped_by_bridge() -> int:
            c = link.counters
            return c["rx_unsigned"] + c["rx_bad_signature"] + c["rx_replayed"]

        def attack() -> None:
            sniffed = []
            while len(sniffed) < 200:
                sniffed.append(sniffer.recv(65535))
            assert bridge.session is not None and bridge.session.telem is not None
            # the start-up may refuse one quaternion (its ATTITUDE came first; telemetry.py)
            seen["rejected_before"] = dict(bridge.session.telem.rejected)
            at_mock = _attacks_on_the_mock(udp.sent[:2000])
            at_bridge = _attacks_on_the_bridge(sniffed)
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            try:
                for i in range(0, INJECTED, 50):
                    still_flying(bridge, f"{i} injected datagrams")
                    for f in at_mock[i : i + 50]:
                        sock.sendto(f, (host, port))
                    for f in at_bridge[i : i + 50]:
                        sock.sendto(f, bridge_addr)
                    seen["sent"] = [i + 50, i + 50]
                    # flow control: never more than 200 in flight, so none is lost in a buffer
                    wait_for(lambda i=i: refused_by_mock() >= i - 150, "the mock's refusals")
                    wait_for(lambda i=i: dropped_by_bridge() >= i - 150, "the bridge's drops")
                    with mock.lock:
                        seen["modes"].add(mock.autopilot.mode.behaviour)
                        seen["armed"].add(mock.autopilot.armed)
                    assert bridge.session is not None and bridge.session.telem is not None
                    hb = bridge.session.telem.heartbeat
                    seen["views"].add(hb.custom_mode if hb else None)
            finally:
                sock.close()

        try:
            rep, failures = fly_under_attack(bridge, attack, join_s=30.0)
        finally:
            link.close()
            sniffer.close()
        wait_for(lambda: refused_by_mock() >= INJECTED, "the mock's last refusals")
        with mock.lock:
            loss_t_after = mock.autopilot.params["COM_OF_LOSS_T"]
        refused = dict(mlink.refused)
    assert not failures, failures
    assert seen["sent"] == [INJECTED, INJECTED]
    # the mock: every injected datagram refused by signing, none reached a handler
    assert refused_by_mock() == INJECTED
    # by construction (_attacks_on_the_mock): every 5th datagram of each of the four kinds is
    # forged, 2000 each, all refused; the fifth kind, replays of our own frames, adds more
    # COMMAND_LONGs and setpoints (2229 and 3722 measured; COMMAND_LONG was ≥ 1600)
    assert refused["COMMAND_LONG"] >= 2000 and refused["SET_MODE"] == 2000
    assert refused["PARAM_SET"] == 2000 and refused["SET_ATTITUDE_TARGET"] >= 2000
    assert seen["modes"] == {Behaviour.OFFBOARD} and seen["armed"] == {True}
    assert loss_t_after == loss_t
    # the bridge: every injected datagram dropped by signing, none reached the telemetry
    assert dropped_by_bridge() == INJECTED
    assert link.counters["rx_replayed"] == INJECTED // 4
    assert seen["views"] == {6 << 16}, "the mode we saw changed (OFFBOARD is 6 << 16)"
    assert bridge.session is not None and bridge.session.telem is not None
    assert bridge.session.telem.foreign == 0
    assert dict(bridge.session.telem.rejected) == seen["rejected_before"]
    assert rep.outcome == "interrupted", rep.reason
    # the law on the ideal mock, lockstep (1.2 cm on the unattacked 3 s route above, 1.4 cm
    # measured here): the route's length depends on when the attack ends, so a bound rather
    # than the unattacked figure; a setpoint stream disturbed by the attack would show first
    # in fallback cycles, which must be none
    assert rep.rms_error_m < 0.03 and rep.fallback_cycles == 0
