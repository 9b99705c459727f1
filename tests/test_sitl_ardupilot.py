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

from sitl import (
    ARDUPILOT,
    Flight,
    fly_foreign_trigger_then_cancel,
    fly_nominal_landing,
    fly_sigterm_during_descent,
    landings,
    mode_after,
    running_autopilot,
    serving,
    sitl_folder,
    static_truth,
)

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Flight]:
    folder = sitl_folder("ardupilot")
    # The shipped parameter file, as a user loads it; no dataflash logs in tests.
    params = tmp_path_factory.mktemp("ardupilot") / "riskland-test.parm"
    params.write_text((REPO / "sitl_configs/ardupilot/riskland.parm").read_text() + "\nLOG_BACKEND_TYPE 0\n")
    with running_autopilot(folder, {"SITL_EXTRA_PARAMS": str(params)}):
        f = Flight(ARDUPILOT)
        try:
            yield f
        finally:
            f.close()


def test_the_trigger_command_lands_it_safely(flight: Flight, tmp_path: Path) -> None:
    fly_nominal_landing(flight, tmp_path)


def test_a_foreign_trigger_is_ignored_and_the_cancel_hands_back(flight: Flight, tmp_path: Path) -> None:
    fly_foreign_trigger_then_cancel(flight, tmp_path)


def test_sigterm_during_the_descent_hands_back_before_exit(flight: Flight, tmp_path: Path) -> None:
    fly_sigterm_during_descent(flight, tmp_path)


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
