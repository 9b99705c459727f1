"""The visual position between the perception worker's thread, which feeds it every frame, and
the control task, which flies by it (`perception/visual_position.py`), behind one lock."""

from __future__ import annotations

import threading

import numpy as np

from riskland.config import OdometryConfig
from riskland.geometry import CameraModel, Pose
from riskland.perception.visual_position import PositionState, VisualPosition
from riskland.telemetry import Telemetry


class VisionFeed:
    def __init__(self, config: OdometryConfig, camera: CameraModel) -> None:
        self._position = VisualPosition(config, camera)
        self._lock = threading.Lock()

    def on_frame(self, image: np.ndarray, pose: Pose, t: float, lost: bool) -> Pose:
        """A frame and the autopilot's pose at its capture; the pose to register it by (the
        visual one while the position is lost)."""
        telemetry = Telemetry(pose.north_m, pose.east_m, pose.down_m, pose.roll_rad, pose.pitch_rad, pose.yaw_rad, t=t)
        with self._lock:
            self._position.on_frame(image, t, telemetry, lost)
            visual = self._position.position_at(t)
        return pose if visual is None else Pose(*visual, pose.down_m, pose.roll_rad, pose.pitch_rad, pose.yaw_rad)

    def correct(self, telemetry: Telemetry, lost: bool) -> tuple[Telemetry, PositionState]:
        with self._lock:
            return self._position.correct(telemetry, lost)
