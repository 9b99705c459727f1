"""What the daemon sets up on the link (`daemon/link_setup.py`): the autopilot's parameters, the
message rates, and the companion's HEARTBEAT.

Pinned because each of these fails silently in flight: a parameter group read in part would
mix one autopilot version's limits with defaults, rates not asked for again after an autopilot
reboot leave riskland without telemetry (but asking every second floods the link), and a
HEARTBEAT that says STANDBY while riskland flies the vehicle misleads the ground station."""

from __future__ import annotations

import asyncio
from types import SimpleNamespace

import pytest
from pymavlink.dialects.v20 import all as mavlink

from riskland.daemon.link_setup import TelemetryRates, heartbeat_loop, read_params
from riskland.telemetry import Telemetry
from riskland.vehicle.dialect import Autopilot
from fake_clock import Clock


class Params:
    """An autopilot's parameter client: the names it knows answer, the others raise."""

    def __init__(self, known: dict[str, float]) -> None:
        self.known = known
        self.asked: list[str] = []

    def get_param_float(self, name: str) -> float:
        self.asked.append(name)
        if name not in self.known:
            raise RuntimeError(f"{name}: no such parameter")
        return self.known[name]


async def test_the_first_group_the_autopilot_knows_whole_is_read() -> None:
    params = Params({"A": 1.0, "C": 3.0, "D": 4.0})
    assert await read_params(params, (("B", "A"), ("C", "D"), ("A",))) == {"C": 3.0, "D": 4.0}
    # A group is dropped at its first unknown name (each may cost a timeout), and later groups are not asked.
    assert params.asked == ["B", "C", "D"]


async def test_an_autopilot_that_knows_no_group_gives_no_parameters() -> None:
    assert await read_params(Params({"A": 1.0}), (("A", "B"), ("C",))) == {}  # never a group in part


class Link:
    def __init__(self) -> None:
        self.requests: list[dict[int, float]] = []
        self.heartbeats: list[int] = []

    def request_message_rates(self, rates: dict[int, float]) -> None:
        self.requests.append(rates)

    def send_heartbeat(self, state: int) -> None:
        self.heartbeats.append(state)


class Tracker:
    def __init__(self, autopilot: Autopilot) -> None:
        self.status = SimpleNamespace(autopilot=autopilot)
        self.telemetry: Telemetry | None = None

    def latest(self) -> Telemetry | None:
        return self.telemetry


def rates(autopilot: Autopilot = Autopilot.PX4) -> tuple[TelemetryRates, Link, Tracker, Clock]:
    link, tracker, clock = Link(), Tracker(autopilot), Clock()
    return TelemetryRates(link, tracker, 25.0, clock), link, tracker, clock  # type: ignore[arg-type]


@pytest.mark.parametrize(("autopilot", "mode_message"), [(Autopilot.PX4, mavlink.MAVLINK_MSG_ID_CURRENT_MODE), (Autopilot.ARDUPILOT, mavlink.MAVLINK_MSG_ID_HEARTBEAT)])
def test_the_rates_asked_for_are_the_pose_at_the_configured_rate_and_the_autopilots_mode(autopilot: Autopilot, mode_message: int) -> None:
    part, link, _, clock = rates(autopilot)
    clock.t = 3.0
    part.request()
    [asked] = link.requests
    assert asked[mavlink.MAVLINK_MSG_ID_ATTITUDE] == 25.0 and asked[mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED] == 25.0
    assert asked[mode_message] >= 5.0  # a pilot's mode change is seen within a few control steps
    for needed in ("SYS_STATUS", "BATTERY_STATUS", "EXTENDED_SYS_STATE", "HOME_POSITION"):
        assert asked[getattr(mavlink, f"MAVLINK_MSG_ID_{needed}")] > 0
    assert part.last_request == 3.0


def test_the_rates_are_asked_again_only_when_telemetry_stopped_and_not_too_often() -> None:
    part, link, tracker, clock = rates()
    part.request()  # at t = 0, at connection
    tracker.telemetry = Telemetry(0.0, 0.0, -30.0, t=0.0)
    clock.t = 1.5
    assert not part.reask_if_stopped()  # fresh telemetry
    clock.t = 4.0
    assert not part.reask_if_stopped()  # stopped, but asked 4 s ago
    clock.t = 5.5
    assert part.reask_if_stopped() and len(link.requests) == 2 and part.last_request == 5.5
    clock.t = 9.0
    assert not part.reask_if_stopped()  # still stopped: the next ask waits its turn
    clock.t = 11.0
    assert part.reask_if_stopped() and len(link.requests) == 3
    tracker.telemetry = Telemetry(0.0, 0.0, -30.0, t=19.0)
    clock.t = 20.0
    assert not part.reask_if_stopped() and len(link.requests) == 3  # flowing again


def test_no_telemetry_at_all_counts_as_stopped() -> None:
    part, link, _, clock = rates()
    clock.t = 100.0
    assert part.reask_if_stopped() and len(link.requests) == 1


async def test_the_heartbeat_says_the_status_it_is_given_once_a_second() -> None:
    link, statuses = Link(), iter([mavlink.MAV_STATE_ACTIVE, mavlink.MAV_STATE_CRITICAL, mavlink.MAV_STATE_STANDBY])
    task = asyncio.create_task(heartbeat_loop(link, lambda: next(statuses)))  # type: ignore[arg-type]
    await asyncio.sleep(1.1)  # two beats, 1 s apart
    task.cancel()
    with pytest.raises(asyncio.CancelledError):
        await task
    assert link.heartbeats == [mavlink.MAV_STATE_ACTIVE, mavlink.MAV_STATE_CRITICAL]
