"""End to end against real PX4 v1.15 SITL with the SIH quadrotor (`../shared/sitl/px4`, or
RISKLAND_SITL): `riskland serve` in its own process, with the real MAVSDK core and pymavlink,
over the scene camera and the shipped network; a pymavlink ground station (system 255) flies
the vehicle and judges what happened from the autopilot's own telemetry. Loopback only. One
SITL start for the module; its scenarios fly one after another."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from sitl import PX4, Flight, FlightScenarios, sitl_flight


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Flight]:
    with sitl_flight("px4", PX4, tmp_path_factory.mktemp("px4"), "PX4_EXTRA_PARAMS", "param set SDLOG_MODE -1") as f:  # no ulogs
        yield f


class TestPX4(FlightScenarios):
    pass
