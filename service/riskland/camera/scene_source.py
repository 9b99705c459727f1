"""A camera for vehicles that have none: a scene rendered at the vehicle's pose.

SITL simulates no camera (PX4's SIH, ArduPilot's built-in physics), so `camera.source =
"scene"` flies riskland over an emulation scene instead, and the landing can be judged against
the scene's labels. The scene's centre lies at `camera.origin_ne_m` in the autopilot's local
NED frame. Each frame is the view from the pose the autopilot reports or, with
`camera.render_at = "simulator"`, from where the simulator says the vehicle really is
(`vehicle/simulator_truth.py`); its `pose` is the autopilot's either way, as a real camera's
frame would be. With the simulator's truth the touchdown is judged where the vehicle really
stands, and the landing record says how far that is from where riskland believed.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from typing import Protocol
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
from riskland.telemetry import TRUE_POSE_FRESH_S

log = logging.getLogger("riskland")


class TruePoses(Protocol):
    """Where the simulator says the vehicle is (`vehicle/simulator_truth.py`)."""

    def pose_at(self, t: float, fresh_s: float = TRUE_POSE_FRESH_S) -> Pose | None: ...

    def newest_t(self) -> float | None: ...


def open_scene(config: CameraConfig) -> Scene:
    """The scene `camera.scene` names: the built-in synthetic block, or a manifest."""
    return generate_scene(config.seed) if config.scene == "builtin" else load_scene(Path(config.scene))


class SceneSource:
    def __init__(self, scene: Scene, camera: CameraModel, origin_ne_m: tuple[float, float], t0: float = 0.0, truth: TruePoses | None = None) -> None:
        self.scene = scene
        self.camera = SceneCamera(scene, camera)
        self.origin = np.asarray(origin_ne_m, float)
        self.t0 = t0  # the daemon's time at the scene's t = 0
        self.simulator = truth  # where the simulator says the vehicle is; None renders at the estimate
        self._last_t = -math.inf
        self._warned = False

    def to_scene(self, north_m: float, east_m: float) -> tuple[float, float]:
        """A local NED point in the scene's frame, whose origin is the scene's centre."""
        return north_m - float(self.origin[0]), east_m - float(self.origin[1])

    def grab(self, now: float, pose_at: Callable[[float], Pose | None]) -> CameraView | None:
        """The frame captured now, rendered at the true pose of now where the simulator gives
        it, else the reported one; its `pose` is the reported one, and its `t` the daemon's
        time, like a real camera's frame.

        With the simulator's truth the frame is taken at its newest sample's time (at most
        `TRUE_POSE_FRESH_S` ago), and paired with the estimate of that moment: at "now" each stream
        stands at its own newest sample, 10–30 ms stale and not alike, and at the 20°/s of a
        landing's turns that is 0.5–1° between the attitude the frame is seen from and the one
        it is paired with, which a real camera's timestamped frame does not have (at 35 m,
        0.3–0.6 m on the ground, frame by frame). None while that sample has had its frame."""
        t = now
        if self.simulator is not None and (newest := self.simulator.newest_t()) is not None and 0.0 <= now - newest <= TRUE_POSE_FRESH_S:
            if newest <= self._last_t:
                return None
            t = self._last_t = newest
        pose = pose_at(t)
        if pose is None:
            return None
        seen_from = self._true_pose(t) or pose
        north, east = self.to_scene(seen_from.north_m, seen_from.east_m)
        return replace(self.camera.render(replace(seen_from, north_m=north, east_m=east), t - self.t0), pose=pose, t=t)

    def _true_pose(self, t: float) -> Pose | None:
        if self.simulator is None:
            return None
        pose = self.simulator.pose_at(t, TRUE_POSE_FRESH_S)
        if pose is None and not self._warned:
            log.warning("camera.render_at = 'simulator', but the simulator sends no truth (HIL_STATE_QUATERNION, SIMSTATE): "
                        "rendering at the autopilot's estimate until it does")
        self._warned = pose is None
        return pose

    def true_ne(self, t: float) -> tuple[float, float] | None:
        """Where the simulator says the vehicle is at `t` (north, east, local NED), or at its
        newest report if `t` has left the history; None without the simulator's truth."""
        if self.simulator is None:
            return None
        pose = self.simulator.pose_at(t) or self.simulator.pose_at(math.inf, fresh_s=math.inf)
        return None if pose is None else (pose.north_m, pose.east_m)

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
