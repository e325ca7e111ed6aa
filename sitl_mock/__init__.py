"""sitl_mock: a mock PX4-like autopilot over MAVLink with rigid-body quadrotor dynamics (NED/FRD).

Never imports vt_offboard: it integrates natively in NED/FRD so that an end-to-end test checks the
bridge's frame conversions instead of mirroring them.
"""

__version__ = "0.1.0"
