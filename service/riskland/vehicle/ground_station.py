"""`riskland trigger`: send the companion its trigger (or cancel) the way a ground station does,
and report its answer. For trying the service against SITL, and for scripts on a GCS machine."""

from __future__ import annotations

import time

from pymavlink.dialects.v20 import all as mavlink

from riskland.errors import RisklandError
from riskland.vehicle.link import open_mavlink, parse_link_url



def result_name(result: int) -> str:
    """A MAV_RESULT as its name: ACCEPTED, DENIED…"""
    entry = mavlink.enums["MAV_RESULT"].get(result)
    return entry.name.removeprefix("MAV_RESULT_") if entry else str(result)


def send_command(url: str, command: int, target: tuple[int, int], source_system: int = 255, timeout_s: float = 5.0) -> int:
    """COMMAND_LONG `command` to `target` over `url`, as system `source_system`, retried with a
    rising confirmation as MAVLink asks; returns the MAV_RESULT of the target's COMMAND_ACK."""
    device, baud = parse_link_url(url).pymavlink()
    conn = open_mavlink(device, baud=baud or 57600, source_system=source_system, source_component=190)
    try:
        # A UDP listener learns where to send from what it hears first.
        if conn.wait_heartbeat(timeout=timeout_s) is None:
            raise RisklandError(f"{url}: no HEARTBEAT within {timeout_s:g} s")
        for confirmation in range(3):
            conn.mav.command_long_send(target[0], target[1], command, confirmation, 0, 0, 0, 0, 0, 0, 0)
            deadline = time.monotonic() + timeout_s / 3
            while time.monotonic() < deadline:
                ack = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.1)
                if ack is not None and ack.command == command and (ack.get_srcSystem(), ack.get_srcComponent()) == target:
                    return ack.result
        raise RisklandError(f"no COMMAND_ACK from {target[0]}/{target[1]} within {timeout_s:g} s: is riskland serve running, and does the autopilot route to it?")
    finally:
        conn.close()
