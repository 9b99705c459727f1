"""End to end against real ArduCopter 4.7 SITL (`../shared/sitl/ardupilot`, or RISKLAND_SITL):
`riskland serve` in its own process, with the real MAVSDK core and pymavlink, over the scene
camera and the shipped network; a pymavlink ground station (system 255) flies the vehicle and
judges what happened from the autopilot's own telemetry. Loopback only. One SITL start for the
module; its scenarios fly one after another, the battery failsafe last (it latches until a
restart)."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from sitl import ARDUPILOT, Flight, FlightScenarios, landings, mode_after, serving, sitl_flight, static_truth


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Flight]:
    with sitl_flight("ardupilot", ARDUPILOT, tmp_path_factory.mktemp("ardupilot"), "SITL_EXTRA_PARAMS", "LOG_BACKEND_TYPE 0") as f:  # no dataflash logs
        yield f


class TestArduPilot(FlightScenarios):
    pass


def test_the_battery_failsafe_land_is_taken_over_and_lands_safely(flight: Flight, tmp_path: Path) -> None:
    gcs = flight.gcs
    flight.hover_at(40)
    with serving(flight, tmp_path, "battery") as (_, log_dir):
        gcs.set_param("BATT_LOW_TIMER", 2)
        t = time.monotonic()
        gcs.set_param("SIM_BATT_VOLTAGE", 10.0)  # below BATT_LOW_VOLT 10.5; BATT_FS_LOW_ACT 1 is LAND
        seen = gcs.wait("the autopilot's battery failsafe (LAND)", lambda s: mode_after(s, t, {"LAND"}) is not None, 15)
        t_land = mode_after(seen, t, {"LAND"})
        seen = gcs.wait("riskland's takeover from LAND", lambda s: mode_after(s, t_land, {"GUIDED"}) is not None, 5)
        assert mode_after(seen, t_land, {"GUIDED"}) - t_land < 2.0  # type: ignore[operator]
        seen = gcs.wait("touchdown and disarm", lambda s: not s.armed, 180)
        deadline = time.monotonic() + 10
        while not landings(log_dir) and time.monotonic() < deadline:
            time.sleep(0.2)
    record = landings(log_dir)[-1]
    assert record["trigger"]["kind"] == "heartbeat" and "CRITICAL" in record["trigger"]["detail"], record["trigger"]
    assert record["landed"] and record["final_state"] == "LANDED" and record["success"] is True, record
    assert static_truth((seen.north, seen.east)).success
