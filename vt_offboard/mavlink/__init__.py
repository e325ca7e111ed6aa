"""The MAVLink side of the bridge: transport and codec (link), telemetry assembly, offboard entry."""
