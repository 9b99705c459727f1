"""The lander's commands as MAVSDK calls, with fakes of MAVSDK's plugins."""

from __future__ import annotations

import pytest

from riskland.control.lander import Command
from riskland.control.setpoint import Setpoint
from riskland.telemetry import Telemetry
from riskland.vehicle.dialect import ArduCopterThrust
from riskland.vehicle.offboard import OffboardCommander

TELEMETRY = Telemetry(0.0, 0.0, -40.0, t=0.0)


class FakeOffboard:
    def __init__(self, log: list, fail: set[str]) -> None:
        self.log, self.fail = log, fail

    def set_attitude(self, attitude) -> None:
        self.log.append(("set_attitude", round(attitude.roll_deg, 3), round(attitude.yaw_deg, 3), round(attitude.thrust_value, 3)))

    def start(self) -> None:
        self.log.append("start")
        if "start" in self.fail:
            raise RuntimeError("COMMAND_DENIED")

    def destroy(self) -> None:
        self.log.append("destroy")


class FakeAction:
    def __init__(self, log: list, fail: set[str]) -> None:
        self.log, self.fail = log, fail

    def land(self) -> None:
        self.log.append("land")
        if "land" in self.fail:
            raise RuntimeError("TIMEOUT")

    def hold(self) -> None:
        self.log.append("hold")

    def disarm(self) -> None:
        self.log.append("disarm")
        if "disarm" in self.fail:
            raise RuntimeError("COMMAND_DENIED")

    def kill(self) -> None:
        self.log.append("kill")


def commander(fail: set[str] = frozenset(), position_free: bool = False) -> tuple[OffboardCommander, list]:
    log: list = []
    mode = (lambda: log.append("GUIDED_NOGPS")) if position_free else None
    return OffboardCommander(lambda: FakeOffboard(log, fail), FakeAction(log, fail), ArduCopterThrust(2.5, 1.5), mode, frozenset({"GUIDED"})), log


async def test_without_a_position_arducopter_is_asked_for_guided_nogps_not_guided() -> None:
    """The takeover itself goes to the position-free mode, and so does a vehicle still in GUIDED
    when the position goes, once a second until it reports the new mode."""
    c, log = commander(position_free=True)
    c.stream(Setpoint(0.0, 0.0, 0.0, 0.0), TELEMETRY, 0.0)
    c.without_position = True
    assert await c.execute(Command.START_OFFBOARD) is None
    assert log[1:] == ["GUIDED_NOGPS"]  # not MAVSDK's start, which asks for GUIDED
    c.keep_position_free("GUIDED", 10.0)
    c.keep_position_free("GUIDED", 10.5)
    c.keep_position_free("GUIDED", 11.0)
    c.keep_position_free("GUIDED_NOGPS", 12.0)
    assert log[2:] == ["GUIDED_NOGPS", "GUIDED_NOGPS"]
    c.without_position = False
    c.keep_position_free("GUIDED", 20.0)
    assert await c.execute(Command.START_OFFBOARD) is None
    assert log[4:] == ["start"]


async def test_px4_has_no_position_free_mode_to_ask_for() -> None:
    c, log = commander()
    c.stream(Setpoint(0.0, 0.0, 0.0, 0.0), TELEMETRY, 0.0)
    c.without_position = True
    c.keep_position_free("OFFBOARD", 1.0)
    assert await c.execute(Command.START_OFFBOARD) is None and log[1:] == ["start"]


@pytest.mark.parametrize("fail, calls", [(set(), ["disarm"]), ({"disarm"}, ["disarm", "kill"])])
async def test_a_disarm_the_autopilot_refuses_is_forced(fail: set[str], calls: list[str]) -> None:
    """After its own touchdown on vision; PX4 refuses a disarm its land detector has not seen."""
    c, log = commander(fail)
    c.stream(Setpoint(0.0, 0.0, 0.0, -1.0), TELEMETRY, 0.0)
    assert await c.execute(Command.DISARM) is None
    assert log[1:] == calls + ["destroy"]


async def test_the_first_setpoint_goes_out_before_start() -> None:
    c, log = commander()
    c.stream(Setpoint(5.0, 0.0, 370.0, -1.5), TELEMETRY, 0.0)
    assert await c.execute(Command.START_OFFBOARD) is None
    assert log == [("set_attitude", 5.0, 10.0, 0.0), "start"]  # yaw wrapped; -1.5 m/s is ArduCopter's full sink


async def test_start_without_a_setpoint_is_an_error_not_a_call() -> None:
    c, log = commander()
    assert "no setpoint" in await c.execute(Command.START_OFFBOARD)
    assert log == []


@pytest.mark.parametrize("command, call", [(Command.LAND, "land"), (Command.HOLD, "hold"), (Command.RELEASE, None)])
async def test_handing_back_stops_mavsdk_repeating_the_last_setpoint(command: Command, call: str | None) -> None:
    c, log = commander()
    c.stream(Setpoint(0.0, 0.0, 0.0, 0.0), TELEMETRY, 0.0)
    assert await c.execute(command) is None
    assert log[1:] == ([call] if call else []) + ["destroy"]
    c.stream(Setpoint(0.0, 0.0, 0.0, 0.0), TELEMETRY, 1.0)  # the next emergency gets a fresh plugin
    assert log[-1][0] == "set_attitude"


async def test_a_mavsdk_error_is_returned_and_kept() -> None:
    c, log = commander({"start", "land"})
    c.stream(Setpoint(0.0, 0.0, 0.0, 0.0), TELEMETRY, 0.0)
    assert "COMMAND_DENIED" in await c.execute(Command.START_OFFBOARD)
    assert "TIMEOUT" in await c.execute(Command.LAND)
    assert len(c.errors) == 2 and log[-1] == "destroy"  # even a refused land stops the repeats


def test_the_watchdog_hands_back_without_the_event_loop() -> None:
    c, log = commander()
    c.stream(Setpoint(0.0, 0.0, 0.0, 0.0), TELEMETRY, 0.0)
    assert c.hand_back_blocking(Command.LAND) is None
    assert log[1:] == ["land", "destroy"]
