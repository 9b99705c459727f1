"""`riskland serve` end to end against the project's own MAVLink test vehicle, in both
dialects: the real daemon process, the real MAVSDK core and pymavlink, no SITL. The scenarios
are the ones the real autopilots fly (tests/sitl.py); a pymavlink ground station on the
vehicle's second link sends the triggers and judges by the vehicle's telemetry. Loopback only."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from collections.abc import Iterator

import pytest

from sitl import ARDUPILOT, PX4, Flight, FlightScenarios, free_udp_port

PROFILES = {"px4": PX4, "ardupilot": ARDUPILOT}



@pytest.fixture(scope="module", params=["px4", "ardupilot"])
def flight(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Flight]:
    companion, gcs = free_udp_port(), free_udp_port()
    # As PX4 SITL does: the vehicle sends to where the companion and the ground station listen.
    log = tmp_path_factory.mktemp(f"sim-{request.param}") / "vehicle.out"
    with log.open("w") as out:
        vehicle = subprocess.Popen(
            [sys.executable, "-m", "riskland.cli", "sim-vehicle", "--autopilot", request.param,
             "--out", f"udpout://127.0.0.1:{companion}", "--gcs", f"udpout://127.0.0.1:{gcs}", "--duration", "900"],
            stdout=out, stderr=subprocess.STDOUT,
        )
    profile = dataclasses.replace(PROFILES[request.param], gcs_url=f"udpin:127.0.0.1:{gcs}", companion_url=f"udpin://127.0.0.1:{companion}")
    try:
        f = Flight(profile)
        try:
            yield f
        finally:
            f.close()
    finally:
        vehicle.terminate()
        vehicle.wait(timeout=10)


class TestSimVehicle(FlightScenarios):
    pass
