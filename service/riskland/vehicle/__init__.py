"""The autopilot side of the service: the shared MAVLink link, telemetry, failsafe triggers,
offboard commands, and what differs between PX4 and ArduPilot."""
