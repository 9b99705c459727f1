"""The control task: a lander step every `service.control_rate_hz` period, and one at once when
a new risk frame is ready, so the frame's setpoint does not wait for the next tick. Each step
takes the failsafe and cancel that came, the newest telemetry and frame, streams the setpoint
through MAVSDK offboard, carries out the lander's commands, records the step, and beats both
watchdogs: the in-process one, which hands back if this task stalls in control, and systemd's."""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable

from riskland.config import Config
from riskland.control.lander import CONTROLLING, TERMINAL, Command, Event, Lander, LanderInput, State
from riskland.daemon.perception_worker import NewestFrame
from riskland.daemon.recorder import FlightRecorder
from riskland.daemon.sd_notify import Notifier
from riskland.daemon.standby import TriggerHandler
from riskland.daemon.status import StatusLines
from riskland.daemon.timing import sleep_or_wake
from riskland.daemon.watchdog import ControlWatchdog
from riskland.daemon.vision_feed import VisionFeed
from riskland.geometry import CameraModel
from riskland.perception.visual_position import PositionState, lander_flags
from riskland.vehicle import statustext
from riskland.vehicle.statustext import GcsText
from riskland.vehicle.offboard import OffboardCommander
from riskland.vehicle.telemetry import TelemetryTracker

log = logging.getLogger("riskland")


class ControlTask:
    def __init__(self, config: Config, camera_model: CameraModel, tracker: TelemetryTracker, triggers: TriggerHandler, frames: NewestFrame,
                 recorder: FlightRecorder, status: StatusLines, notifier: Notifier, watchdog: ControlWatchdog, clock: Callable[[], float],
                 vision: VisionFeed | None = None, tell: Callable[[GcsText], object] = lambda text: None) -> None:
        self.config, self.camera_model = config, camera_model
        self.tracker, self.triggers, self.frames, self.recorder, self.status = tracker, triggers, frames, recorder, status
        self.notifier, self.watchdog, self.clock = notifier, watchdog, clock
        self.lander = Lander(config, camera_model)
        self.commander: OffboardCommander | None = None  # once connected
        self._last_state = self.lander.state
        self.vision, self.tell = vision, tell
        self._on_vision = False  # told the operator that this emergency goes on by vision

    def state(self) -> State:
        return self.lander.state

    def busy(self) -> bool:
        """Flying or landing the vehicle: what the companion's HEARTBEAT says as ACTIVE."""
        return self.lander.state in CONTROLLING or self.lander.state is State.TOUCHDOWN

    def connected(self, commander: OffboardCommander, config: Config) -> None:
        """Fly with the autopilot's commander, and the configuration within its limits."""
        self.commander, self.config = commander, config
        self.lander = Lander(config, self.camera_model)  # no frame has reached the old one yet

    async def run(self) -> None:
        period = 1.0 / self.config.service.control_rate_hz
        # systemd's watchdog hears from this task, so a stuck control loop gets the process
        # restarted; the in-process watchdog has handed back long before.
        ping_s = self.notifier.watchdog_s / 3 if self.notifier.watchdog_s else None
        next_t = last_ping = self.clock()
        while True:
            self.frames.ready.clear()
            self.step()
            self.watchdog.beat(self.lander.state in CONTROLLING)
            if ping_s is not None and self.clock() - last_ping >= ping_s:
                self.notifier.watchdog()
                last_ping = self.clock()
            next_t += period
            if next_t < self.clock() - period:
                next_t = self.clock()  # fell behind: step on from now, no burst
            if await sleep_or_wake(next_t - self.clock(), self.frames.ready):
                next_t = self.clock()

    def step(self) -> None:
        now = self.clock()
        telemetry = self.tracker.latest()
        seen = self.frames.take()
        frame = seen[0] if seen is not None else None
        failsafe, cancel = self.triggers.take()
        if failsafe is not None and self.lander.state is State.STANDBY:
            status = self.tracker.status
            self.recorder.begin(now, failsafe, status.autopilot.value if status else "", telemetry, self._warm_memory(), self.tracker.home_down_m)
        position_lost = self.tracker.position_lost
        position = None
        if self.vision is not None and telemetry is not None:
            telemetry, position = self.vision.correct(telemetry, position_lost is not None)
        flags = lander_flags(position_lost is not None, position)
        decision = self.lander.step(LanderInput(now, telemetry, frame, failsafe=failsafe is not None, cancel=cancel, **flags))
        self._tell_vision(decision.state, flags["vision_position"], position)
        self.status.decision(decision, telemetry, failsafe.kind if failsafe is not None else None)
        if decision.event is Event.FAILSAFE:
            self.frames.wanted.set()  # the emergency's first frame now, not at the next warm one
        self.recorder.observe(decision, telemetry, seen)
        commander, sent_t = self.commander, None
        if commander is not None:
            commander.without_position = flags["vision_position"]
            if self.busy() and self.tracker.status is not None:
                commander.keep_position_free(self.tracker.status.mode.name, now)
        if commander is not None and telemetry is not None and decision.setpoint is not None and not self.watchdog.fired:
            commander.stream(decision.setpoint, telemetry, now)
            sent_t = self.clock()
        self.recorder.record(decision, telemetry, now, sent_t, frame.pose if decision.frame is not None and frame is not None else None, position)
        if decision.state is not self._last_state:
            self.status.line(decision.state, decision.event.value if decision.event else "", telemetry)
            self._last_state = decision.state
            if decision.event is Event.POSITION_LOST:
                log.warning("position lost (%s): riskland can no longer place a spot on the ground; the autopilot's %s mode lands", position_lost, self.config.lander.abort_mode)
            if decision.event is Event.TELEMETRY_LOST:
                log.warning("telemetry lost for %g s: riskland stops commanding, and the autopilot's own failsafe acts", self.config.lander.telemetry_timeout_s)
        if commander is not None and decision.command is not Command.NONE:
            asyncio.get_running_loop().create_task(self._execute(commander, decision.command))
        if decision.state in TERMINAL:
            if decision.state is not State.LANDED:
                self.triggers.guard.let_go(f"{decision.state.value} on {decision.event.value if decision.event else decision.reason}")
            self.lander = Lander(self.config, self.camera_model)
            self._last_state = State.STANDBY
            self.recorder.finish()

    def _tell_vision(self, state: State, on_vision: bool, position: PositionState | None) -> None:
        """Once per emergency: the landing goes on by vision, and how well vision reads now."""
        if on_vision and state in CONTROLLING and not self._on_vision and position is not None:
            step = position.step
            corners = step.inliers if step is not None else 0
            log.warning("position lost (%s): the landing goes on by visual odometry (%d ground corners agree)", self.tracker.position_lost, corners)
            self.tell(statustext.vision(corners))
        self._on_vision = on_vision and (self._on_vision or state in CONTROLLING)

    def _warm_memory(self) -> dict[str, float] | None:
        """What the warm memory holds at the trigger; None for a cold start."""
        if not self.lander.warm_frames:
            return None
        seen, high = self.lander.pipeline.memory.coverage_m2(self.config.risk.high_level)
        return {"frames": self.lander.warm_frames, "seen_m2": round(seen, 1), "high_m2": round(high, 1)}

    async def _execute(self, commander: OffboardCommander, command: Command) -> None:
        error = await commander.execute(command)
        self.recorder.event("command", command=command.value, error=error)
