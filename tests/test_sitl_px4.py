"""End to end against real PX4 v1.15 SITL with the SIH quadrotor (`../shared/sitl/px4`, or
RISKLAND_SITL): `riskland serve` in its own process, with the real MAVSDK core and pymavlink,
over the scene camera and the shipped network; a pymavlink ground station (system 255) flies
the vehicle and judges what happened from the autopilot's own telemetry. Loopback only. One
SITL start for the module; its scenarios fly one after another."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from sitl import PX4, Flight, fly_foreign_trigger_then_cancel, fly_nominal_landing, fly_sigterm_during_descent, running_autopilot, sitl_folder

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Flight]:
    folder = sitl_folder("px4")
    # The shipped parameter file, as a user loads it; no ulogs in tests.
    params = tmp_path_factory.mktemp("px4") / "riskland-test.params"
    params.write_text((REPO / "sitl_configs/px4/riskland.params").read_text() + "\nparam set SDLOG_MODE -1\n")
    with running_autopilot(folder, {"PX4_EXTRA_PARAMS": str(params), "RUN_DIR": ""}):
        f = Flight(PX4)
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
