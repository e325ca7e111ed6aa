"""Real MAVLink clients fly the mock: pymavlink (udpin, as PX4 SITL users connect) and MAVSDK.

Free-running on purpose (a client that does not answer samples leaves the mock free): the
clients stream their setpoints for wall seconds, so how high the climb goes depends on the
real-time factor the mock reaches. The heights asked for hold down to 1× (worked below from the
mock's default vehicle: 1 kg, linear drag 1 N per m/s, so at 15 % over the hover thrust
``v̇ = 0.15 g − v``, ``z(t) = 1.47 (t − 1 + e^−t)`` m, then at the hover thrust ``v̇ = −v``).
"""

from __future__ import annotations

import asyncio
import importlib
import math
import socket
import time
import warnings

import pytest
from pymavlink import mavutil

from sitl_mock.endpoint import MockConfig
from sitl_mock.mock import SitlMock

M = mavutil.mavlink


def free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = int(s.getsockname()[1])
    s.close()
    return port


@pytest.mark.e2e
def test_pymavlink_client_flies_offboard_hover_and_lands() -> None:
    port = free_udp_port()
    with SitlMock(MockConfig(bind=("127.0.0.1", 0), target=("127.0.0.1", port), speedup=4)) as mock:
        conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)
        try:
            hb = conn.wait_heartbeat(timeout=5)
            assert hb is not None and hb.autopilot == M.MAV_AUTOPILOT_PX4
            conn.mav.command_long_send(
                1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 32, 20000, 0, 0, 0, 0, 0
            )
            ack = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=3)
            assert ack.result == M.MAV_RESULT_ACCEPTED
            while not mock.autopilot.position_valid:
                time.sleep(0.01)
            hover = mock.config.vehicle.hover_thrust

            def stream(seconds: float, thrust: float) -> None:
                end = time.monotonic() + seconds
                while time.monotonic() < end:
                    conn.mav.set_attitude_target_send(0, 1, 1, 128, [1, 0, 0, 0], 0, 0, 0, thrust)
                    while conn.recv_match(blocking=False) is not None:  # keep the socket drained
                        pass
                    time.sleep(0.01)

            stream(0.5, 0.0)  # pre-stream setpoints
            conn.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0)
            assert conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=3).result == 0
            conn.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
            assert conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=3).result == 0
            stream(0.6, hover * 1.15)  # climb
            stream(1.0, hover)  # hover
            lp = conn.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=2)
            # reported z includes the local origin's −0.3 m (local_origin_offset_ned): a truth
            # height > 0.2 m. Climbed 0.6 s, held 1 s of wall: 3.5 m at 4×, 0.63 m at 1×
            # (module docstring); the estimate's 0.3 m position walk is inside that margin
            assert lp.z < -0.5, "the vehicle took off"
            truth = mock.truth()
            assert -truth.position_ned[2] > 0.2  # the same height, in the mock's truth
            conn.mav.command_long_send(1, 1, M.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0)
            assert conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=3).result == 0
            deadline = time.monotonic() + 30
            while time.monotonic() < deadline:
                hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=1)
                if hb and not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED:
                    break
            assert hb is not None and not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
            assert mock.truth().on_ground
        finally:
            conn.close()


def _import_mavsdk():  # type: ignore[no-untyped-def]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # mavsdk 3.x announces its rename on import
        try:
            return importlib.import_module("mavsdk"), importlib.import_module("mavsdk.offboard")
        except ImportError as exc:
            pytest.skip(f"MAVSDK-Python (mavsdk<4) is not installed: {exc}")


@pytest.mark.e2e
@pytest.mark.filterwarnings("ignore::DeprecationWarning")
def test_mavsdk_connects_arms_flies_offboard_rates_and_lands() -> None:
    mavsdk, offboard = _import_mavsdk()
    port, grpc_port = free_udp_port(), free_udp_port()

    async def fly(mock: SitlMock) -> None:
        drone = mavsdk.System(port=grpc_port)
        await drone.connect(system_address=f"udp://:{port}")
        async for state in drone.core.connection_state():
            if state.is_connected:
                break
        async for health in drone.telemetry.health():
            if health.is_local_position_ok and health.is_armable:
                break
        async for pv in drone.telemetry.position_velocity_ned():
            assert math.isfinite(pv.position.down_m)
            break
        async for att in drone.telemetry.attitude_euler():
            # level on the ground, to the estimate's errors (sitl_mock.estimator's defaults):
            # the fixed 1.5° tilt offset plus 3σ of its 0.5° tilt walk
            assert abs(att.roll_deg) < 3.0
            break
        await drone.action.arm()
        hover = mock.config.vehicle.hover_thrust
        await drone.offboard.set_attitude_rate(offboard.AttitudeRate(0.0, 0.0, 0.0, hover * 1.15))
        # PX4's rule (and the mock's): OFFBOARD needs setpoints at >= 2 Hz over the last second;
        # mavsdk_server streams this one at 20 Hz from now, but a busy machine may not have
        # sent the second before start() asks (seen once in CI: COMMAND_DENIED)
        await asyncio.sleep(0.5)
        await drone.offboard.start()
        await asyncio.sleep(0.8)
        await drone.offboard.set_attitude_rate(offboard.AttitudeRate(0.0, 0.0, 0.0, hover))
        await asyncio.sleep(0.5)
        async for pv in drone.telemetry.position_velocity_ned():
            # as above: a truth height > 0.2 m under the local origin's −0.3 m; climbed 0.8 s
            # (after the 0.5 s armed on the ground), held 0.5 s of wall: 3.2 m at 3×, 0.69 m
            # at 1×
            assert pv.position.down_m < -0.5
            break
        assert mock.autopilot.mode.name == "OFFBOARD"
        await drone.offboard.stop()
        assert mock.autopilot.mode.name == "AUTO.LOITER"
        await drone.action.land()
        async for armed in drone.telemetry.armed():
            if not armed:
                break

    with SitlMock(MockConfig(bind=("127.0.0.1", 0), target=("127.0.0.1", port), speedup=3)) as mock:
        asyncio.run(asyncio.wait_for(fly(mock), 120))
        assert mock.truth().on_ground
        assert not mock.autopilot.armed
