"""End to end against real ArduCopter 4.7 SITL (`../shared/sitl/ardupilot`, or RISKLAND_SITL):
`riskland serve` in its own process, with the real MAVSDK core and pymavlink, over the scene
camera and the shipped network; a pymavlink ground station (system 255) flies the vehicle and
judges what happened from the autopilot's own telemetry. Loopback only. One SITL start for the
module; its scenarios fly one after another, the lost GPS next to last and the battery failsafe
last (it latches until a restart)."""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from sitl import ARDUPILOT, Flight, FlightScenarios, descending, landings, mode_after, read_flight_log, serving, sitl_flight, static_truth, wait_for_state


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Flight]:
    with sitl_flight("ardupilot", ARDUPILOT, tmp_path_factory.mktemp("ardupilot"), "SITL_EXTRA_PARAMS", "LOG_BACKEND_TYPE 0") as f:  # no dataflash logs
        yield f


class TestArduPilot(FlightScenarios):
    pass


def test_a_lost_gps_during_the_descent_hands_back_to_land(flight: Flight, tmp_path: Path) -> None:
    """The simulated GPS switched off during the descent: ArduCopter reports no fix and its EKF
    loses the absolute position, and riskland, which can no longer place its spot, aborts to
    LAND at once. The GPS comes back for the next scenario once the vehicle is down."""
    gcs = flight.gcs
    try:
        with descending(flight, tmp_path, "gps") as (proc, log_dir):
            t_off = time.monotonic()
            gcs.set_param("SIM_GPS_DISABLE", 1.0)  # before 4.6
            gcs.set_param("SIM_GPS1_ENABLE", 0.0)  # and after
            wait_for_state(log_dir, "ABORT", 10)
            seen = gcs.wait("LAND after the GPS went", lambda s: mode_after(s, t_off, {"LAND"}) is not None, 3)
            gcs.wait("riskland's ABORT text", lambda s: any(w >= t_off and text == "riskland: ABORT position lost -> land" for w, _, text in s.companion_texts), 3)
            assert proc.poll() is None
        abort = next(r for r in read_flight_log(log_dir) if r["kind"] == "decision" and r["state"] == "ABORT")
        assert abort["event"] == "position_lost" and abort["command"] == "land", abort
        measured = {"abort_after_s": round(abort["t"] - t_off, 2), "land_after_s": round(mode_after(seen, t_off, {"LAND"}) - t_off, 2)}  # type: ignore[operator]
        (tmp_path / "measured.json").write_text(json.dumps(measured))
        gcs.wait("the autopilot's own landing", lambda s: not s.armed, 180)
    finally:
        gcs.set_param("SIM_GPS_DISABLE", 0.0)
        gcs.set_param("SIM_GPS1_ENABLE", 1.0)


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
