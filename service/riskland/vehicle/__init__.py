"""The autopilot side of the service: the shared MAVLink link, telemetry, failsafe triggers,
offboard commands, and what differs between PX4 and ArduPilot. It may import the foundations
and `control/` (the commands and setpoints it carries out); never the emulator."""
