"""Every transition of the lander's state machine, driven through its inputs only."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

import numpy as np
import pytest

from riskland.config import Config, LanderConfig, StabilizerConfig, config_from_dict
from riskland.control.lander import (
    CONTROLLING,
    TRANSITIONS,
    Command,
    Event,
    Lander,
    LanderDecision,
    LanderInput,
    RiskFrame,
    State,
    mermaid_diagram,
)
from riskland.geometry import CameraModel, Pose
from riskland.risk.memory import UNKNOWN
from riskland.telemetry import FlightMode, Telemetry

CAMERA = CameraModel()
SAFE = np.zeros((360, 640), np.uint8)
HAZARD = np.full((360, 640), 4, np.uint8)
DT = 1 / 30


def rig_config(**lander: object) -> Config:
    return Config(
        stabilizer=StabilizerConfig(window=3, consistency_steps=3, tau_m=1.0),
        lander=replace(LanderConfig(search_timeout_s=0.5), **lander),
    )


class Rig:
    """A lander and the world it sees: telemetry and risk frames made to order."""

    def __init__(self, config: Config | None = None) -> None:
        self.config = config or rig_config()
        self.lander = Lander(self.config, CAMERA)
        self.t = 0.0
        self.north, self.east, self.altitude = 5.0, -3.0, 20.0
        self.mode = FlightMode.OTHER
        self.landed = False
        self.last: LanderDecision | None = None

    @property
    def state(self) -> State:
        return self.lander.state

    def telemetry(self) -> Telemetry:
        return Telemetry(self.north, self.east, -self.altitude, 0.0, 0.0, 0.3, t=self.t, mode=self.mode, landed=self.landed)

    def step(
        self,
        *,
        risk: np.ndarray | None = SAFE,
        telemetry: Telemetry | None | str = "fresh",
        failsafe: bool = False,
        cancel: bool = False,
        position_lost: bool = False,
        vision_blind: bool = False,
        dt: float = DT,
    ) -> LanderDecision:
        self.t += dt
        pose = Pose(self.north, self.east, -self.altitude, 0.0, 0.0, 0.3)
        frame = RiskFrame(self.t, risk, pose) if risk is not None else None
        tel = self.telemetry() if telemetry == "fresh" else telemetry
        vision = {"vision_position": True, "coasting": True, "vision_blind": True} if vision_blind else {}
        self.last = self.lander.step(LanderInput(self.t, tel, frame, failsafe, cancel, position_lost, **vision))  # type: ignore[arg-type]
        return self.last

    def until(self, state: State, action: Callable[[], LanderDecision], limit: int = 200) -> LanderDecision:
        for _ in range(limit):
            decision = action()
            if self.state is state:
                return decision
        raise AssertionError(f"never reached {state}, stuck in {self.state}")


def drive_to(state: State, config: Config | None = None) -> Rig:
    rig = Rig(config)
    if state is State.STANDBY:
        return rig
    rig.step(failsafe=True)
    if state is State.TAKEOVER:
        return rig
    rig.mode = FlightMode.OFFBOARD
    rig.step()
    if state is State.SEARCH:
        return rig
    rig.until(State.DESCEND, rig.step)
    if state is State.DESCEND:
        return rig
    rig.altitude = 1.5
    rig.step()
    rig.mode = FlightMode.LAND
    assert rig.state is State.TOUCHDOWN
    return rig


def trigger(rig: Rig, event: Event) -> LanderDecision:
    """Make `event` happen to the rig, in the least number of steps."""
    lc = rig.config.lander
    if event is Event.FAILSAFE:
        return rig.step(failsafe=True)
    if event is Event.OFFBOARD_CONFIRMED:
        rig.mode = FlightMode.OFFBOARD
        return rig.step()
    if event is Event.TAKEOVER_TIMEOUT:
        return rig.step(dt=lc.takeover_timeout_s + 0.1)
    if event is Event.CANCEL:
        return rig.step(cancel=True)
    if event is Event.TELEMETRY_LOST:
        return rig.step(telemetry=None, dt=lc.telemetry_timeout_s + 0.1)
    if event is Event.POSITION_LOST:
        return rig.step(position_lost=True)
    if event is Event.VISION_BLIND:
        return rig.step(vision_blind=True)
    if event is Event.PILOT_TAKEOVER:
        rig.mode = FlightMode.OTHER
        return rig.step()
    if event is Event.FRAME_TIMEOUT:
        return rig.step(risk=None, dt=lc.frame_timeout_s + 0.1)
    if event is Event.TOUCHED_DOWN:
        rig.landed = True
        return rig.step()
    if event is Event.FINAL_ALTITUDE:
        rig.altitude = lc.final_altitude_m - 0.5
        return rig.step()
    if event is Event.SPOT_LOST:
        return rig.step(risk=HAZARD)
    if event is Event.SPOT_CONSISTENT:
        for _ in range(rig.config.stabilizer.consistency_steps + 1):
            decision = rig.step()
            if decision.event is Event.SPOT_CONSISTENT:
                return decision
        return decision
    if event in (Event.SEARCH_TIMEOUT, Event.NO_SAFE_SPOT):
        for _ in range(int(max(lc.search_timeout_s, lc.no_safe_spot_s) / DT) + 3):
            decision = rig.step(risk=HAZARD)
            if decision.event is event:
                return decision
        return decision
    raise AssertionError(f"no trigger for {event}")


NO_SAFE_SPOT_2S = replace(Config(), lander=replace(Config().lander, no_safe_spot_s=2.0))
CONFIG_FOR = {Event.NO_SAFE_SPOT: NO_SAFE_SPOT_2S}  # an event that only a setting turns on


EXPECTED_COMMAND = {
    (State.STANDBY, Event.FAILSAFE): Command.START_OFFBOARD,
    (State.DESCEND, Event.FINAL_ALTITUDE): Command.LAND,
}

ALL_TRANSITIONS = [(s, e, t) for s, table in TRANSITIONS.items() for e, t in table.items()]


@pytest.mark.parametrize("source, event, target", ALL_TRANSITIONS, ids=[f"{s.value}-{e.value}" for s, e, _ in ALL_TRANSITIONS])
def test_every_transition_fires_on_its_event(source: State, event: Event, target: State) -> None:
    rig = drive_to(source, CONFIG_FOR.get(event))
    decision = trigger(rig, event)
    assert decision.event is event
    assert rig.state is target
    expected = EXPECTED_COMMAND.get((source, event))
    if target is State.ABORT:
        expected = Command.RELEASE if event is Event.TELEMETRY_LOST else Command.LAND  # abort_mode's default
    elif target is State.HANDBACK:
        expected = Command.RELEASE if event is Event.PILOT_TAKEOVER else Command.HOLD
    assert decision.command is (expected or Command.NONE)
    # On vision riskland flies its own touchdown: no autopilot mode holds the spot.
    own_touchdown = event is Event.VISION_BLIND
    assert (decision.setpoint is not None) == (target in CONTROLLING or own_touchdown)


@pytest.mark.parametrize("state", [State.LANDED, State.HANDBACK, State.ABORT])
def test_terminal_states_stay_put_and_send_no_setpoints(state: State) -> None:
    rig = drive_to(State.SEARCH)
    {State.LANDED: lambda: trigger(rig, Event.TOUCHED_DOWN), State.HANDBACK: lambda: trigger(rig, Event.CANCEL), State.ABORT: lambda: trigger(rig, Event.FRAME_TIMEOUT)}[state]()
    assert rig.state is state
    for event in Event:
        decision = rig.step(failsafe=True, cancel=True)
        assert rig.state is state and decision.setpoint is None and decision.command is Command.NONE


def test_standby_ignores_everything_but_the_failsafe() -> None:
    rig = Rig()
    for _ in range(5):
        decision = rig.step(cancel=True, telemetry=None)
        assert rig.state is State.STANDBY and decision.setpoint is None


def test_without_warm_frames_the_failsafe_resets_the_memory_around_the_vehicle() -> None:
    rig = Rig()
    rig.step(risk=None)
    rig.step(risk=None, failsafe=True)
    memory = rig.lander.pipeline.memory
    centre = memory.grid.to_ground(np.array([(memory.size_cells - 1) / 2] * 2))
    np.testing.assert_allclose(centre, [rig.north, rig.east])
    assert memory.level_at((rig.north + 500.0, rig.east)) == UNKNOWN


def test_frames_given_in_standby_stay_in_the_memory_through_the_failsafe() -> None:
    rig = Rig()
    seen_at = (rig.north, rig.east)
    for _ in range(3):
        decision = rig.step(risk=HAZARD)
        assert rig.state is State.STANDBY and decision.setpoint is None and decision.frame is None
    assert rig.lander.warm_frames == 3
    rig.north += 60.0  # far from there by the time of the failsafe
    rig.step(risk=None, failsafe=True)
    memory = rig.lander.pipeline.memory
    assert rig.state is State.TAKEOVER
    assert memory.level_at(seen_at) == 4
    assert memory.level_at((rig.north, rig.east)) == UNKNOWN


def test_the_warm_memory_is_forgotten_on_the_ground() -> None:
    rig = Rig()
    rig.step(risk=HAZARD)
    seen_at = (rig.north, rig.east)
    rig.landed = True
    rig.step(risk=None)
    assert rig.lander.warm_frames == 0 and rig.lander.pipeline.memory.level_at(seen_at) == UNKNOWN


def test_a_bad_frame_in_standby_is_refused_and_named() -> None:
    rig = Rig()
    decision = rig.step(risk=np.zeros((10, 10), np.uint8))
    assert rig.lander.warm_frames == 0 and any("risk image must be" in r for r in decision.rejected)


def test_touchdown_waits_while_the_autopilot_has_not_switched_to_land_yet() -> None:
    rig = drive_to(State.DESCEND)
    trigger(rig, Event.FINAL_ALTITUDE)
    rig.mode = FlightMode.OFFBOARD  # the LAND command is on its way
    rig.step()
    assert rig.state is State.TOUCHDOWN
    rig.step(telemetry=None, dt=2.0)  # the autopilot flies this part; no abort
    assert rig.state is State.TOUCHDOWN


def test_nan_telemetry_is_refused_naming_the_field_then_aborts_when_stale() -> None:
    rig = drive_to(State.SEARCH)
    bad = replace(rig.telemetry(), down_m=math.nan)
    decision = rig.step(telemetry=bad)
    assert "telemetry.down_m" in decision.rejected[0]
    assert rig.state is State.SEARCH
    decision = rig.until(State.ABORT, lambda: rig.step(telemetry=replace(rig.telemetry(), yaw_rad=math.inf)))
    assert decision.event is Event.TELEMETRY_LOST
    assert decision.t - bad.t == pytest.approx(rig.config.lander.telemetry_timeout_s, abs=2 * DT)
    assert decision.command is Command.RELEASE  # the autopilot's own failsafe acts


def test_a_malformed_frame_is_refused_without_harm() -> None:
    rig = drive_to(State.SEARCH)
    decision = rig.step(risk=np.zeros((10, 10), np.uint8))
    assert rig.state is State.SEARCH and decision.frame is None
    assert decision.rejected and decision.rejected[0].startswith("frame: risk image must be uint8")
    assert decision.setpoint is not None  # control goes on


def test_descend_best_policy_lands_on_the_best_spot_when_none_is_safe() -> None:
    rig = drive_to(State.SEARCH, rig_config(no_spot_policy="descend_best"))
    for _ in range(10):
        rig.step(risk=HAZARD)
    assert rig.state is State.SEARCH  # nothing safe: no descent yet
    trigger(rig, Event.SEARCH_TIMEOUT)
    rig.until(State.DESCEND, lambda: rig.step(risk=HAZARD))


def test_descend_best_commits_to_its_spot_when_even_the_best_will_not_come_under_the_vehicle() -> None:
    """The last resort: a second T without a consistent spot fixes the target where p̄ is, and
    the descent starts once the vehicle is over it, whatever the choice does next."""
    rig = drive_to(State.SEARCH, rig_config(no_spot_policy="descend_best"))
    hole = HAZARD.copy()
    hole[40:320, 440:640] = 0  # safe ground from about 6 m off; the rig never flies there itself
    timeouts = []
    for _ in range(int(2 * rig.config.lander.search_timeout_s / DT) + 6):
        decision = rig.step(risk=hole)
        assert rig.state is State.SEARCH
        if decision.event is Event.SEARCH_TIMEOUT:
            timeouts.append(decision)
        if len(timeouts) == 2:
            break
    assert len(timeouts) == 2
    committed = timeouts[1].target_ne
    assert committed is not None and math.hypot(committed[0] - rig.north, committed[1] - rig.east) > 5.0
    moved = HAZARD.copy()
    moved[40:320, 0:200] = 0  # the choice moves to the other side; the commitment stays
    for _ in range(5):
        decision = rig.step(risk=moved)
        assert rig.state is State.SEARCH and decision.target_ne == committed
    rig.north, rig.east = committed
    decision = rig.until(State.DESCEND, lambda: rig.step(risk=moved), limit=5)
    assert decision.target_ne == committed


def test_climb_policy_widens_the_view_up_to_the_ceiling_then_takes_the_best() -> None:
    rig = drive_to(State.SEARCH, rig_config(no_spot_policy="climb", climb_step_m=5.0, ceiling_m=28.0))
    targets = []
    for _ in range(2):
        decision = trigger(rig, Event.SEARCH_TIMEOUT)
        targets.append(decision.target_altitude_m)
        assert rig.state is State.SEARCH
    assert targets == [25.0, 28.0]
    assert decision.setpoint is not None and decision.setpoint.climb_m_s > 0
    for _ in range(10):
        rig.step(risk=HAZARD)
    assert rig.state is State.SEARCH  # still climbing-and-looking: nothing accepted yet
    trigger(rig, Event.SEARCH_TIMEOUT)  # at the ceiling: descend on the best there is
    rig.until(State.DESCEND, lambda: rig.step(risk=HAZARD))


def test_an_unknown_policy_is_a_config_error() -> None:
    from riskland.errors import ConfigError

    with pytest.raises(ConfigError, match="lander.no_spot_policy"):
        config_from_dict({"lander": {"no_spot_policy": "pray"}})


def test_the_diagram_shows_every_transition() -> None:
    diagram = mermaid_diagram()
    for source, event, target in ALL_TRANSITIONS:
        assert f"{source.value} --> {target.value}: {event.value}" in diagram


def _policy_events(rig: Rig, risk: np.ndarray, seconds: float) -> list[tuple[float, Event]]:
    events = []
    start = rig.t
    while rig.t - start < seconds and rig.state is State.SEARCH:
        decision = rig.step(risk=risk)
        if decision.event in (Event.SEARCH_TIMEOUT, Event.NO_SAFE_SPOT):
            events.append((rig.t - start, decision.event))
    return events


def test_a_view_with_no_safe_spot_ends_the_wait_long_before_t() -> None:
    """All paving or roofs: waiting out T shows nothing new, so the best spot is taken after
    lander.no_safe_spot_s, and the vehicle goes on to descend."""
    rig = drive_to(State.SEARCH, NO_SAFE_SPOT_2S)
    paving = np.full((360, 640), 2, np.uint8)
    events = _policy_events(rig, paving, 3.0)
    assert [e for _, e in events] == [Event.NO_SAFE_SPOT] and 2.0 <= events[0][0] < 2.2
    rig.until(State.DESCEND, lambda: rig.step(risk=paving), limit=int(rig.config.stabilizer.consistency_steps * 3))
    assert rig.t < rig.config.lander.search_timeout_s / 2


def test_a_safe_spot_in_view_keeps_the_search_going_to_t() -> None:
    """A safe spot the vehicle never reaches is no reason to give up early: only T ends that
    search. (The rig does not move, so the spot at the edge of the view never comes under it.)"""
    rig = drive_to(State.SEARCH, NO_SAFE_SPOT_2S)
    far_lawn = HAZARD.copy()
    far_lawn[:, 480:] = 0
    events = _policy_events(rig, far_lawn, rig.config.lander.search_timeout_s + 0.5)
    assert rig.last.frame is not None and rig.last.frame.safe and not rig.last.frame.consistent
    assert [e for _, e in events] == [Event.SEARCH_TIMEOUT]


def test_with_no_safe_spot_s_0_the_search_waits_out_t_as_the_paper_does() -> None:
    rig = drive_to(State.SEARCH, replace(Config(), lander=replace(Config().lander, no_safe_spot_s=0.0)))
    events = _policy_events(rig, HAZARD, rig.config.lander.search_timeout_s + 0.5)
    assert events and events[0][1] is Event.SEARCH_TIMEOUT and events[0][0] > rig.config.lander.search_timeout_s - 0.1


@pytest.mark.parametrize("sink_m_s, lands", [(1.0, False), (0.25, True), (0.0, True)])
def test_its_own_touchdown_on_vision_lands_once_the_vehicle_stops_sinking_and_disarms(sink_m_s: float, lands: bool) -> None:
    """Without a position no autopilot may ever report the landing (PX4's land detector wants
    still velocities). Told to sink at lander.touchdown_rate_m_s (1 m/s), a vehicle that falls
    by less than 30% of that over 2 s stands on the ground: LANDED, and riskland disarms it. One
    that sinks as told never counts as landed, however long it takes."""
    rig = drive_to(State.DESCEND)
    rig.altitude = 1.5
    rig.until(State.TOUCHDOWN, lambda: rig.step(vision_blind=True))
    decisions = []
    for _ in range(int(4.0 / DT)):
        rig.altitude -= sink_m_s * DT
        decisions.append(rig.step(vision_blind=True))
        if rig.state is State.LANDED:
            break
    assert (rig.state is State.LANDED) == lands
    if lands:
        assert decisions[-1].event is Event.TOUCHED_DOWN and decisions[-1].command is Command.DISARM
        assert 2.0 <= len(decisions) * DT < 2.0 + 2 * DT  # as soon as the 2 s window shows it
    else:
        assert all(d.setpoint is not None and d.setpoint.climb_m_s == -rig.config.lander.touchdown_rate_m_s for d in decisions)


def test_the_autopilots_own_landing_after_its_own_touchdown_is_disarmed_too() -> None:
    """ArduCopter in GUIDED_NOGPS reports the landing but disarms only on a zero throttle stick."""
    rig = drive_to(State.DESCEND)
    rig.until(State.TOUCHDOWN, lambda: rig.step(vision_blind=True))
    rig.landed = True
    decision = rig.step(vision_blind=True)
    assert rig.state is State.LANDED and decision.command is Command.DISARM
