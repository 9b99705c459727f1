"""A camera for vehicles that have none: a scene rendered at the pose the autopilot reports.

SITL simulates no camera (PX4's SIH, ArduPilot's built-in physics), so `camera.source =
"scene"` flies riskland over an emulation scene instead: each frame is the view from the
vehicle's reported pose, and the landing can be judged against the scene's labels. The
scene's centre lies at `camera.origin_ne_m` in the autopilot's local NED frame.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np

from riskland.config import CameraConfig
from riskland.emulation.scene import Scene, load_scene
from riskland.camera_view import CameraView
from riskland.emulation.scene_camera import SceneCamera
from riskland.emulation.synthetic import generate_scene
from riskland.emulation.truth import TouchdownTruth, touchdown_truth
from riskland.geometry import CameraModel, Pose


def open_scene(config: CameraConfig) -> Scene:
    """The scene `camera.scene` names: the built-in synthetic block, or a manifest."""
    return generate_scene(config.seed) if config.scene == "builtin" else load_scene(Path(config.scene))


class SceneSource:
    def __init__(self, scene: Scene, camera: CameraModel, origin_ne_m: tuple[float, float], t0: float = 0.0) -> None:
        self.scene = scene
        self.camera = SceneCamera(scene, camera)
        self.origin = np.asarray(origin_ne_m, float)
        self.t0 = t0  # the daemon's time at the scene's t = 0

    def to_scene(self, north_m: float, east_m: float) -> tuple[float, float]:
        """A local NED point in the scene's frame, whose origin is the scene's centre."""
        return north_m - float(self.origin[0]), east_m - float(self.origin[1])

    def grab(self, now: float, pose_at: Callable[[float], Pose | None]) -> CameraView | None:
        """The frame captured now, rendered at the pose of now; its `pose` is that local one,
        and its `t` the daemon's time, like a real camera's frame."""
        pose = pose_at(now)
        if pose is None:
            return None
        north, east = self.to_scene(pose.north_m, pose.east_m)
        return replace(self.camera.render(replace(pose, north_m=north, east_m=east), now - self.t0), pose=pose, t=now)

    def covers(self, north_m: float, east_m: float) -> bool:
        half_ns, half_ew = (e / 2 for e in self.scene.extent_m)
        north, east = self.to_scene(north_m, east_m)
        return abs(north) <= half_ns and abs(east) <= half_ew

    def truth(self, touchdown_ne: tuple[float, float], t: float, risk_lut: np.ndarray, high_level: int) -> TouchdownTruth | None:
        """What a touchdown at a local NED point, at the daemon's time `t`, hit in the scene's
        labels; None without labels."""
        if self.scene.labels is None or not all(math.isfinite(v) for v in touchdown_ne):
            return None
        return touchdown_truth(self.scene, t - self.t0, self.to_scene(*touchdown_ne), risk_lut, high_level)
