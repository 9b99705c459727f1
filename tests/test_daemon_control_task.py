"""The control task (`daemon/control_task.py`): one step of the real lander between the daemon's
parts, with fakes for the link side.

Pinned because this is where a failsafe becomes an emergency: it must open exactly one landing
record with the trigger and the autopilot, hand the lander the failsafe, and ask for a frame at
once; in STANDBY nothing may be streamed to the autopilot; once the watchdog has handed back, no
setpoint may follow; each state change is said once; and a finished emergency returns the task
to a fresh STANDBY lander with its record closed."""

from __future__ import annotations

import asyncio
from dataclasses import replace
from types import SimpleNamespace

from riskland.config import Config
from riskland.control.lander import Command, LanderDecision, State
from riskland.control.setpoint import Setpoint
from riskland.daemon.control_task import ControlTask
from riskland.daemon.perception_worker import NewestFrame
from riskland.daemon.watchdog import ControlWatchdog
from riskland.geometry import CameraModel
from riskland.perception.visual_position import PositionState
from riskland.telemetry import FlightMode, Telemetry
from riskland.vehicle.dialect import Autopilot
from riskland.daemon.retake_guard import RetakeGuard
from riskland.vehicle.triggers import Action, Trigger
from fake_clock import Clock

TRIGGER = Trigger(100.0, Action.FAILSAFE, "command", (255, 190), "trigger command 31010", 31010)


class Tracker:
    """Fresh telemetry at 30 m, in whatever mode the test puts the autopilot."""

    def __init__(self, clock: Clock) -> None:
        self.clock = clock
        self.mode = FlightMode.OTHER
        self.status = SimpleNamespace(autopilot=Autopilot.ARDUPILOT, mode=SimpleNamespace(name="GUIDED"))
        self.home_down_m = -1.5
        self.position_lost: str | None = None

    def latest(self) -> Telemetry:
        return Telemetry(0.0, 0.0, -30.0, t=self.clock.t, mode=self.mode)


class Triggers:
    def __init__(self) -> None:
        self.failsafe: Trigger | None = None
        self.cancel = False
        self.guard = RetakeGuard()

    def take(self) -> tuple[Trigger | None, bool]:
        taken = self.failsafe, self.cancel
        self.failsafe, self.cancel = None, False
        return taken


class Recorder:
    def __init__(self) -> None:
        self.begun: list[tuple[float, Trigger, str, Telemetry | None, dict[str, float] | None]] = []
        self.observed: list[LanderDecision] = []
        self.recorded: list[tuple[LanderDecision, float, float | None]] = []
        self.finished = 0
        self.events: list[tuple[str, dict[str, object]]] = []

    def begin(self, now: float, failsafe: Trigger, autopilot: str, telemetry: Telemetry | None, warm_memory: dict[str, float] | None,
              home_down_m: float | None = None) -> None:
        self.begun.append((now, failsafe, autopilot, telemetry, warm_memory))
        self.home_down_m = home_down_m

    def observe(self, decision: LanderDecision, telemetry: Telemetry | None, seen: object) -> None:
        self.observed.append(decision)

    def record(self, decision: LanderDecision, telemetry: Telemetry | None, now: float, sent_t: float | None, frame_pose: object, position: object = None) -> None:
        self.recorded.append((decision, now, sent_t))

    def finish(self, final_state: str | None = None, reason: str = "") -> None:
        self.finished += 1

    def event(self, what: str, **fields: object) -> None:
        self.events.append((what, fields))


class StatusLines:
    def __init__(self) -> None:
        self.lines: list[tuple[State, str]] = []
        self.decisions: list[tuple[State, str | None]] = []

    def line(self, state: State, event: str, telemetry: Telemetry | None) -> str:
        self.lines.append((state, event))
        return state.value

    def decision(self, decision: LanderDecision, telemetry: Telemetry | None, trigger_kind: str | None) -> None:
        self.decisions.append((decision.state, trigger_kind))


class Commander:
    def __init__(self) -> None:
        self.streamed: list[tuple[Setpoint, float]] = []
        self.executed: list[Command] = []
        self.without_position = False
        self.kept: list[tuple[str, bool]] = []  # (mode, without a position) at each busy step

    def keep_position_free(self, mode: str, now: float) -> None:
        self.kept.append((mode, self.without_position))

    def stream(self, setpoint: Setpoint, telemetry: Telemetry, now: float) -> None:
        self.streamed.append((setpoint, now))

    async def execute(self, command: Command) -> str | None:
        self.executed.append(command)
        return None


class Vision:
    """A visual position that always reads the ground."""

    def correct(self, telemetry: Telemetry, lost: bool) -> tuple[Telemetry, PositionState]:
        return telemetry, PositionState("vision" if lost else "gps", 0.0, None, None)


class Setup:
    def __init__(self, vision: Vision | None = None) -> None:
        self.config = Config()
        self.clock = Clock(100.0)
        self.tracker, self.triggers, self.frames = Tracker(self.clock), Triggers(), NewestFrame()
        self.recorder, self.status, self.commander = Recorder(), StatusLines(), Commander()
        self.stalls: list[float] = []
        self.watchdog = ControlWatchdog(self.config.service.stall_timeout_s, self.stalls.append, self.clock)  # never started: check() by hand
        self.task = ControlTask(self.config, CameraModel.from_config(self.config.camera), self.tracker, self.triggers, self.frames,  # type: ignore[arg-type]
                                self.recorder, self.status, SimpleNamespace(watchdog_s=0), self.watchdog, self.clock, vision)  # type: ignore[arg-type]
        self.task.connected(self.commander, self.config)  # type: ignore[arg-type]

    def step(self, dt: float = 0.1) -> LanderDecision:
        self.clock.t += dt
        self.task.step()
        return self.recorder.recorded[-1][0]


async def test_a_standby_step_streams_nothing_and_is_recorded() -> None:
    s = Setup()
    decision = s.step()
    assert decision.state is State.STANDBY and s.task.state() is State.STANDBY and not s.task.busy()
    assert s.commander.streamed == [] and s.commander.executed == []
    assert s.recorder.recorded == [(decision, 100.1, None)] and s.recorder.begun == [] and s.status.lines == []
    assert not s.frames.wanted.is_set()


async def test_a_failsafe_in_standby_begins_an_emergency_and_takes_over() -> None:
    s = Setup()
    s.triggers.failsafe = TRIGGER
    decision = s.step()
    [(now, trigger, autopilot, telemetry, warm)] = s.recorder.begun
    assert (now, trigger, autopilot, warm) == (100.1, TRIGGER, "ArduPilot", None)  # no warm frames: a cold start
    assert s.recorder.home_down_m == -1.5  # for the emergency record
    assert telemetry is not None and telemetry.t == 100.1
    assert decision.state is State.TAKEOVER and s.task.state() is State.TAKEOVER and s.task.busy()
    assert s.frames.wanted.is_set()  # the emergency's first frame now
    assert len(s.commander.streamed) == 1 and s.recorder.recorded[-1][2] is not None  # streamed, and when
    await asyncio.sleep(0)  # the command runs as its own task
    assert s.commander.executed == [Command.START_OFFBOARD]
    assert s.recorder.events == [("command", {"command": "start_offboard", "error": None})]


async def test_a_failsafe_during_an_emergency_begins_no_second_one() -> None:
    s = Setup()
    s.triggers.failsafe = TRIGGER
    s.step()
    s.triggers.failsafe = replace(TRIGGER, t=100.2)
    s.step()
    assert len(s.recorder.begun) == 1 and s.task.state() is State.TAKEOVER


async def test_each_state_change_makes_exactly_one_status_line() -> None:
    s = Setup()
    s.step()
    s.triggers.failsafe = TRIGGER
    s.step()
    s.step()
    s.tracker.mode = FlightMode.OFFBOARD
    s.step()
    s.step()
    assert s.status.lines == [(State.TAKEOVER, "failsafe"), (State.SEARCH, "offboard_confirmed")]
    # every step goes to the ground station's texts, and the takeover's with its trigger's kind
    assert s.status.decisions == [(State.STANDBY, None), (State.TAKEOVER, TRIGGER.kind), (State.TAKEOVER, None), (State.SEARCH, None), (State.SEARCH, None)]


async def test_after_the_watchdog_has_handed_back_no_setpoint_is_streamed() -> None:
    s = Setup()
    s.triggers.failsafe = TRIGGER
    s.step()
    s.watchdog.beat(in_control=True)
    s.clock.t += 1.0
    assert s.watchdog.check() and s.stalls
    streamed = len(s.commander.streamed)
    decision = s.step(0.0)
    assert decision.setpoint is not None  # the lander would still fly…
    assert len(s.commander.streamed) == streamed and s.recorder.recorded[-1][2] is None  # …but nothing goes out


async def test_a_finished_emergency_closes_its_record_and_returns_to_a_fresh_lander() -> None:
    s = Setup()
    s.triggers.failsafe = TRIGGER
    s.step()
    lander = s.task.lander
    s.triggers.cancel = True
    decision = s.step()
    assert decision.state is State.HANDBACK and s.recorder.finished == 1
    assert s.task.state() is State.STANDBY and s.task.lander is not lander
    assert s.triggers.guard.released == "HANDBACK on operator_cancel"  # let go in the air: no passive retake
    await asyncio.sleep(0)
    assert s.commander.executed[-1] is Command.HOLD  # lander.cancel_mode
    s.step()
    assert s.status.lines[-1][0] is State.HANDBACK and len(s.status.lines) == 2  # STANDBY again says nothing new


def test_connecting_flies_with_the_autopilots_commander_and_configuration() -> None:
    s = Setup()
    old = s.task.lander
    limited = replace(s.config, descent=replace(s.config.descent, fast_rate_m_s=3.0))
    commander = Commander()
    s.task.connected(commander, limited)  # type: ignore[arg-type]
    assert s.task.commander is commander and s.task.config is limited
    assert s.task.lander is not old and s.task.lander.config is limited and s.task.state() is State.STANDBY


async def test_on_vision_every_busy_step_asks_the_commander_for_a_mode_that_needs_no_position() -> None:
    """ArduCopter's GUIDED needs a position: once it is lost and vision flies, the commander is
    told at every step in control, with the mode the autopilot reports, and never in STANDBY."""
    s = Setup(Vision())
    s.step()
    s.tracker.position_lost = "GPS fix lost (fix type 0)"
    s.step()
    assert s.commander.kept == []  # STANDBY: nothing to keep
    s.triggers.failsafe = TRIGGER
    s.step()
    s.tracker.mode = FlightMode.OFFBOARD
    s.step()
    assert s.commander.kept == [("GUIDED", True), ("GUIDED", True)] and s.commander.without_position
    s.tracker.position_lost = None
    s.step()
    assert s.commander.kept[-1] == ("GUIDED", False) and not s.commander.without_position
