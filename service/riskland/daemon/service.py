"""`riskland serve`: the companion service. It waits in STANDBY beside the autopilot, takes over
on a failsafe, lands with the core, and hands back when it must.

`Daemon` wires the parts and holds the order of starting and stopping; each part has one job:
- the link and its setup (`link_setup`): the autopilot's HEARTBEAT, the message rates, its
  parameters, the companion's HEARTBEAT;
- trigger handling (`standby`): every message the link hands over, and the triggers it makes;
- the control task (`control_task`): the lander stepped at a fixed rate, its setpoints and
  commands to the autopilot;
- the perception worker (`perception_worker`): frames segmented off the event loop, at the
  perception rate in control and the warm rate in STANDBY;
- the flight recorder (`recorder`): the flight log and each emergency's landing record;
- the hand-back (`handback`): at shutdown, and from the watchdog thread when the control task
  stalls in control;
- the ground station's view (`gcs_texts`): STATUSTEXT on each state change, progress, refusal
  and lost camera or telemetry, and the health the companion's HEARTBEAT reports;
- status lines for journald, and under systemd (`Type=notify`) READY=1 once the autopilot, the
  camera and the model are up, STATUS= with each line, and WATCHDOG=1 from the control task.
On SIGTERM or SIGINT it hands back first (`lander.abort_mode`), then exits. After each
emergency it writes `landing-<UTC time>.json` and returns to STANDBY. Killed in an emergency, it
resumes it when it starts again (`resumption`).
"""

from __future__ import annotations

import asyncio
import contextlib
import gc
import logging
import signal
import time
from typing import Any

from riskland.camera.opencv_source import OpenCVSource
from riskland.camera.scene_source import SceneSource, open_scene
from riskland.config import Config
from riskland.daemon.control_task import ControlTask
from riskland.daemon.gcs_texts import GcsTexts, Health
from riskland.daemon.handback import HandBack
from riskland.daemon.link_setup import TelemetryRates, connect, heartbeat_loop
from riskland.daemon.perception_worker import NewestFrame, PerceptionWorker
from riskland.daemon.recorder import FlightRecorder, open_flight_logs
from riskland.daemon.resumption import Resumption
from riskland.daemon.sd_notify import Notifier
from riskland.daemon.standby import TriggerHandler
from riskland.daemon.status import StatusLines
from riskland.daemon.vision_feed import VisionFeed
from riskland.daemon.watchdog import ControlWatchdog
from riskland.emulation.segmenters import open_segmenter
from riskland.geometry import CameraModel
from riskland.vehicle import statustext
from riskland.vehicle.link import AutopilotLink
from riskland.vehicle.simulator_truth import TRUTH_MESSAGES, SimulatorTruth
from riskland.vehicle.telemetry import TelemetryTracker

log = logging.getLogger("riskland")

_TASK_STOP_S = 2.0  # how long a stop waits for the tasks before it hands back regardless


class Daemon:
    def __init__(self, config: Config, clock=time.monotonic, wall=time.time, notifier: Notifier | None = None) -> None:
        self.config = config
        self.clock = clock
        self.notifier = notifier or Notifier()
        camera_model = CameraModel.from_config(config.camera)
        self.tracker = TelemetryTracker(config.link.autopilot_system_id)
        # Opened before the link, so a bad scene, camera or model is an error before anything flies.
        self.segmenter = open_segmenter(config.perception)
        self.link = AutopilotLink(config.link, config.triggers.signing_key)
        cam = config.camera
        # Over SITL, the scene may be seen from where the simulator says the vehicle is.
        self.truth = SimulatorTruth(config.link.autopilot_system_id) if cam.source == "scene" and cam.render_at == "simulator" else None
        truth_rates = (lambda autopilot: dict.fromkeys(TRUTH_MESSAGES[autopilot], config.link.telemetry_rate_hz)) if self.truth else (lambda autopilot: {})
        self.rates = TelemetryRates(self.link, self.tracker, config.link.telemetry_rate_hz, clock, truth_rates)
        logs = open_flight_logs(config, wall)
        # The camera last: a real one starts its reader thread.
        self.source: SceneSource | OpenCVSource = (
            SceneSource(open_scene(cam), camera_model, cam.origin_ne_m, clock(), self.truth)
            if cam.source == "scene"
            else OpenCVSource(cam, (camera_model.width_px, camera_model.height_px), clock)
        )
        self.recorder = FlightRecorder(config, camera_model, logs, self.source, self.segmenter.name, clock, wall)
        self.texts = GcsTexts(config, self.link, clock)
        self.health = Health(config, self.source, self.tracker, self.texts, clock)
        self.status = StatusLines(self.tracker, self.notifier, clock, self.texts)
        self.handback = HandBack(config, self.recorder, self.texts.send)
        self.watchdog = ControlWatchdog(config.service.stall_timeout_s, self.handback.on_stall, clock)
        self.frames = NewestFrame()
        self.triggers = TriggerHandler(config, self.tracker, self.link, lambda: self.control.state(), self.recorder.event, self.texts.send)
        # One visual position, fed by every frame and flown by once the GPS is gone.
        self.vision = VisionFeed(config.odometry, camera_model) if config.odometry.enabled else None
        self.triggers.guard.vision_serves_position_loss = self.vision is not None
        self.control = ControlTask(config, camera_model, self.tracker, self.triggers, self.frames, self.recorder, self.status, self.notifier, self.watchdog, clock,
                                   self.vision, self.texts.send)
        self.resumption = Resumption(config, self.recorder, self.triggers, clock, wall)
        self.perception = PerceptionWorker(config, self.tracker, self.triggers, self.source, self.segmenter, self.control.state, self.frames, clock, self.vision)
        self._stop = asyncio.Event()
        self._stop_reason = ""
        self._tasks: list[asyncio.Task] = []

    def _on_message(self, msg: Any, t: float) -> None:
        if self.truth is not None:
            self.truth.feed(msg, t)
        self.triggers.on_message(msg, t)

    def request_stop(self, reason: str) -> None:
        if not self._stop.is_set():
            self._stop_reason = reason
            log.info("%s: stopping (handing back first if in control)", reason)
            self._stop.set()

    async def run(self) -> None:
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGTERM, signal.SIGINT):
            with contextlib.suppress(NotImplementedError, RuntimeError):  # not on the main thread
                loop.add_signal_handler(sig, self.request_stop, sig.name)
        stop = asyncio.create_task(self._stop.wait())
        try:
            connecting = asyncio.create_task(connect(self.link, self._on_message, self.tracker, self.rates, self.config, self.notifier, self.clock))
            await asyncio.wait([stop, connecting], return_when=asyncio.FIRST_COMPLETED)
            if not connecting.done():  # stopped while still connecting
                connecting.cancel()
                return
            connection = connecting.result()
            self.config = connection.config
            self.control.connected(connection.commander, connection.config)
            self.handback.commander = connection.commander
            self.recorder.started(self.config, str(self.link.url))
            status = self.tracker.status
            autopilot = status.autopilot.value if status else ""
            self.notifier.ready(f"STANDBY; {autopilot or 'autopilot'} on {self.link.url}")
            self.health.check()
            self.texts.send(statustext.standby(autopilot))
            await self.resumption.check()
            self._tasks = [
                asyncio.create_task(coro, name=name)
                for name, coro in (
                    ("control", self.control.run()),
                    ("perception", self.perception.run()),
                    ("heartbeat", heartbeat_loop(self.link, lambda: self.health.system_status(self.control.busy()))),
                    ("health", self.health.run(self.control.state)),
                    ("recorder", self.recorder.run(self.control.state)),
                    ("rates", self.rates.run()),
                    ("status", self.status.run(self.control.state, self.config.service.status_interval_s)),
                )
            ]
            # What is here now (torch, the model, the scene and, in a test, the test runner's
            # heap) lives as long as the process: out of the collector's sight, so that a full
            # collection during a landing scans only what the landing made. A full pass over a
            # heap of a few million objects holds the GIL for longer than `stall_timeout_s`.
            gc.collect()
            gc.freeze()
            self.watchdog.start()
            done, _ = await asyncio.wait([stop, *self._tasks], return_when=asyncio.FIRST_COMPLETED)
            for task in done:
                if task is not stop and task.exception() is not None:
                    raise task.exception()  # type: ignore[misc]
        finally:
            stop.cancel()
            await self._shutdown()

    async def _shutdown(self) -> None:
        self.notifier.stopping(f"stopping ({self._stop_reason or 'stop'}) in {self.control.state().value}")
        for task in self._tasks:
            task.cancel()
        if self._tasks:
            # Bounded, so that a task that will not stop cannot keep the hand-back from happening.
            _, pending = await asyncio.wait(self._tasks, timeout=_TASK_STOP_S)
            for task in pending:
                log.error("task %s did not stop within %g s of its cancel; handing back regardless", task.get_name(), _TASK_STOP_S)
        self.watchdog.stop()
        await self.handback.at_shutdown(self.control.state(), self._stop_reason)
        self.recorder.event("stopped", why=self._stop_reason)
        if isinstance(self.source, OpenCVSource):
            self.source.close()
        self.recorder.close()
        self.link.close()
        self.notifier.close()
        self.perception.close()
