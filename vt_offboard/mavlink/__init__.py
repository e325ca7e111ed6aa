"""The bridge's MAVLink side: link (transport, codec), telemetry, session, offboard entry."""
