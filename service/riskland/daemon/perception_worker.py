"""The perception worker: it grabs the newest camera frame, pairs it with the pose of its
capture time, and segments it in a worker thread, so the event loop never waits on inference.
It runs at `service.perception_rate_hz` in control, and at the low `service.warm_rate_hz` in
STANDBY while the vehicle could be taken over: the warm memory, so hazards seen before a
failsafe are already in the risk map when it fires. A failsafe wakes it at once."""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from riskland.camera.opencv_source import OpenCVSource
from riskland.camera.scene_source import SceneSource
from riskland.config import Config
from riskland.control.lander import CONTROLLING, RiskFrame, State
from riskland.daemon.standby import TriggerHandler
from riskland.daemon.timing import sleep_or_wake
from riskland.daemon.vision_feed import VisionFeed
from riskland.emulation.segmenters import Segmenter
from riskland.geometry import CameraModel
from riskland.perception.height_cue import HeightCue
from riskland.telemetry import Telemetry
from riskland.vehicle.telemetry import PoseHistory, TelemetryTracker

log = logging.getLogger("riskland")

Seen = tuple[RiskFrame, np.ndarray]  # a risk frame and the image it was read from


class NewestFrame:
    """What passes between the worker and the control task: the newest risk frame, the wake of
    the control task when one is ready, and the worker's when a frame is wanted now."""

    def __init__(self) -> None:
        self.seen: Seen | None = None
        self.ready = asyncio.Event()
        self.wanted = asyncio.Event()

    def put(self, seen: Seen) -> None:
        self.seen = seen
        self.ready.set()

    def take(self) -> Seen | None:
        seen, self.seen = self.seen, None
        return seen


class PerceptionWorker:
    def __init__(self, config: Config, tracker: TelemetryTracker, triggers: TriggerHandler, source: SceneSource | OpenCVSource,
                 segmenter: Segmenter, state: Callable[[], State], frames: NewestFrame, clock: Callable[[], float], vision: VisionFeed | None = None) -> None:
        self.config, self.tracker, self.triggers, self.source, self.segmenter = config, tracker, triggers, source, segmenter
        self.vision = vision
        self.state, self.frames, self.clock = state, frames, clock
        self._inference = ThreadPoolExecutor(max_workers=1, thread_name_prefix="riskland-inference")
        # Height from motion runs in the same worker thread, on the same frames and poses.
        self._height = HeightCue(config.height, CameraModel.from_config(config.camera)) if config.height.enabled else None

    def warm(self, now: float) -> bool:
        """Whether to fill the memory now, in STANDBY: only while the vehicle could be taken over."""
        return (
            self.config.service.warm_rate_hz > 0 and self.state() is State.STANDBY and self.triggers.failsafe is None
            and self.triggers.takeover_refusal(now) is None
        )

    async def run(self) -> None:
        service = self.config.service
        loop = asyncio.get_running_loop()
        while True:
            started = self.clock()
            self.frames.wanted.clear()
            controlling = self.state() in CONTROLLING
            if controlling or self.warm(started):
                try:
                    # The worker gets copies: the event loop keeps feeding the tracker meanwhile.
                    seen = await loop.run_in_executor(self._inference, self.perceive, started, self.tracker.latest(), self.tracker.history())
                except Exception:
                    log.exception("perception failed; the lander's frame timeout decides")
                else:
                    if seen is not None:
                        self.frames.put(seen)
            period = 1.0 / (service.perception_rate_hz if controlling else service.warm_rate_hz or service.perception_rate_hz)
            await sleep_or_wake(period - (self.clock() - started), self.frames.wanted)

    def perceive(self, t: float, latest: Telemetry | None, history: PoseHistory) -> Seen | None:
        """The newest frame, segmented, with the pose at its capture time from the telemetry's
        ring buffer (the scene source renders its frame at that very pose), and its image;
        None without a new frame or recent telemetry."""
        if latest is None or t - latest.t > self.config.lander.telemetry_timeout_s:
            return None
        view = self.source.grab(t, history.pose_at)
        if view is None:
            return None
        pose = view.pose
        if self.vision is not None:  # every frame feeds the odometry; without the GPS it places the frame
            pose = self.vision.on_frame(view.image, view.pose, view.t, self.tracker.position_lost is not None)
        risk = self.segmenter.risk(view)
        surface = None
        if self._height is not None:
            # The scene source renders a depth frame with each view; a real camera gives none yet.
            reading = self._height.read(risk, view.image, pose, view.t, self.config.risk.high_level, view.depth_m)
            risk, surface = reading.risk, reading.surface
        return RiskFrame(view.t, risk, pose, surface), view.image

    def close(self) -> None:
        self._inference.shutdown(wait=False, cancel_futures=True)
