"""Our reference, fed to an autopilot's own position controller and rebuilt to judge a flight.

Shared by the PX4 and the ArduCopter flights of the autopilots' own controllers
(:func:`tests.px4.flights.fly_px4_cascade`, :func:`tests.ardupilot.flights.fly_ardupilot_cascade`)
so both are fed the same thing: the reference's position, velocity and acceleration (NED), yaw
held, and optionally the drag feed-forward ``k · v_ref`` added to the acceleration.

The drag's sign: PX4 SIH's drag force is ``F_a = −SIH_KDV · v`` in the inertial frame
(``Sih::generate_force_and_torques``), so along the reference ``v̇ = a_ref`` needs a thrust
acceleration of ``a_ref + (SIH_KDV / SIH_MASS) v_ref − g``; the position controllers turn an
acceleration setpoint into thrust against gravity alone, so the drag's share is fed forward as
``+k v_ref`` in the acceleration (the same vector in NED and ENU).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from pymavlink.dialects.v20 import common as mavlink

from vt_offboard.config import build_controller, build_trajectory
from vt_offboard.flight import Anchor, FlightConfig, FlightLaw
from vt_offboard.frames import enu_to_ned
from vt_offboard.mavlink.session import Session

Array = NDArray[np.float64]


def reference_ned(
    trajectory: dict[str, Any], takeoff_s: float, ramp_s: float, anchor: Anchor, t_s: Array
) -> Array:
    """The bridge's reference position (NED, m) at autopilot times ``t_s`` (s): the route
    ``trajectory`` (:func:`build_trajectory`'s keywords) anchored at ``anchor``, after the
    transfer ``takeoff_s`` and the clock's ramp ``ramp_s``. What a flight is judged against,
    whoever flew it."""
    law = FlightLaw(
        build_controller(g=9.80665),
        build_trajectory(**trajectory),
        FlightConfig(takeoff_s=takeoff_s, ramp_s=ramp_s),
    )
    law.anchor = anchor
    return np.array([enu_to_ned(law.reference(float(t)).position) for t in t_s])


def send_reference_target(
    s: Session, law: FlightLaw, now_s: float, yaw_ned: float, drag_ff_per_s: float = 0.0
) -> None:
    """SET_POSITION_TARGET_LOCAL_NED of ``law``'s reference at autopilot time ``now_s`` (s):
    position, velocity and acceleration (m, m/s, m/s², NED), the acceleration plus
    ``drag_ff_per_s`` (1/s) times the velocity; yaw ``yaw_ned`` (rad), yaw rate ignored."""
    assert s.info is not None
    ref = law.reference(now_s)
    p, v, a = (enu_to_ned(x) for x in (ref.position, ref.velocity, ref.acceleration))
    a = a + drag_ff_per_s * v
    s.link.send(
        s.link.mav.set_position_target_local_ned_encode(
            max(0, int(now_s * 1000)) & 0xFFFFFFFF,
            s.info.system_id,
            s.info.component_id,
            mavlink.MAV_FRAME_LOCAL_NED,
            mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE,
            *(float(x) for x in p),
            *(float(x) for x in v),
            *(float(x) for x in a),
            float(yaw_ned),
            0.0,
        )
    )
