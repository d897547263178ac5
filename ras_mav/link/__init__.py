"""The MAVLink link behind intent facades: transport, action, offboard, telemetry."""
