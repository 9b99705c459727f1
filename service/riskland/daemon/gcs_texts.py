"""The operator's view on the autopilot's own link: STATUSTEXT from riskland's component, which
the autopilot routes to the ground station like the companion's HEARTBEAT, and the health that
HEARTBEAT reports. `vehicle.statustext` words the texts; this part sends them above
`gcs.min_severity` and within the rate limit, and watches the camera and the telemetry once a
second in STANDBY, so the operator hears of a lost camera before an emergency needs it."""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable

from pymavlink.dialects.v20 import all as mavlink

from riskland.camera.opencv_source import OpenCVSource
from riskland.camera.scene_source import SceneSource
from riskland.config import Config
from riskland.control.lander import LanderDecision, State
from riskland.daemon.link_setup import STALE_S
from riskland.telemetry import Telemetry
from riskland.vehicle import statustext
from riskland.vehicle.link import AutopilotLink
from riskland.vehicle.statustext import SEVERITY, GcsText, Narrator, TextLimit
from riskland.vehicle.telemetry import TelemetryTracker

log = logging.getLogger("riskland")


class GcsTexts:
    def __init__(self, config: Config, link: AutopilotLink, clock: Callable[[], float]) -> None:
        self.config, self.link, self.clock = config.gcs, link, clock
        self.floor = SEVERITY[config.gcs.min_severity]
        self.narrator = Narrator(config.gcs)
        self.limit = TextLimit(config.gcs.max_texts_per_s)

    def send(self, text: GcsText) -> bool:
        """Send one text unless it is below the floor or over the rate; whether it went."""
        if not self.config.statustext or text.severity > self.floor or self.link.conn is None:
            return False
        if not self.limit.allow(text.text, self.clock()):
            log.debug("STATUSTEXT held back by the rate limit: %s", text.text)
            return False
        self.link.send_statustext(text.severity, text.text)
        return True

    def decision(self, decision: LanderDecision, telemetry: Telemetry | None) -> None:
        for text in self.narrator.decision(decision, telemetry):
            self.send(text)


class Health:
    """Whether riskland could land now: a camera giving frames and telemetry that is fresh. A
    change is told to the ground station, and a camera that gives nothing makes the companion's
    HEARTBEAT CRITICAL: it cannot land."""

    def __init__(self, config: Config, source: SceneSource | OpenCVSource, tracker: TelemetryTracker, texts: GcsTexts, clock: Callable[[], float]) -> None:
        self.camera_timeout_s = config.lander.frame_timeout_s
        self.source, self.tracker, self.texts, self.clock = source, tracker, texts, clock
        self.camera_ok = True
        self.telemetry_ok = True

    def check(self) -> None:
        now = self.clock()
        camera_ok = self._camera_fresh(now)
        if camera_ok is not self.camera_ok:
            self.camera_ok = camera_ok
            (log.info if camera_ok else log.error)("camera %s", "back" if camera_ok else f"lost: no frame for {self.camera_timeout_s:g} s (lander.frame_timeout_s); riskland cannot land")
            self.texts.send(statustext.camera(lost=not camera_ok))
        telemetry = self.tracker.latest()
        telemetry_ok = telemetry is None or now - telemetry.t <= STALE_S
        if telemetry_ok is not self.telemetry_ok:
            self.telemetry_ok = telemetry_ok
            self.texts.send(statustext.telemetry(lost=not telemetry_ok))

    def _camera_fresh(self, now: float) -> bool:
        if isinstance(self.source, SceneSource):
            return True  # renders a frame for every pose
        frame = self.source.latest()
        return frame is not None and not self.source.ended and now - frame.t <= self.camera_timeout_s

    def system_status(self, busy: bool) -> int:
        """The companion's HEARTBEAT system_status: ACTIVE in control, CRITICAL when it could
        not land, STANDBY otherwise."""
        if busy:
            return mavlink.MAV_STATE_ACTIVE
        return mavlink.MAV_STATE_STANDBY if self.camera_ok else mavlink.MAV_STATE_CRITICAL

    async def run(self, state: Callable[[], State]) -> None:
        while True:
            await asyncio.sleep(1.0)
            if state() is State.STANDBY:  # in control, the lander's frame and telemetry timeouts speak
                self.check()
