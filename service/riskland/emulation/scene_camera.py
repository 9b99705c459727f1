"""A camera flying over a Scene: the frame and its exact labels for a pose, at a time.

The background is warped through the pose's ground→image homography (roll, pitch and yaw
honoured). Ground outside the scene is not invented: it is NO_GROUND in the labels, so its risk
is UNKNOWN. Its pixels mirror the scene across the edge, because a network sees a frame whole: a
black void beside a lawn made the shipped one read the lawn as vehicles (over hyang_video8's
edge, 30 m up), which no real camera, seeing ground all round, would show it. Agents are
projected as ground polygons and drawn into both, so the labels of what moves are exact too.

A scene with heights is seen in true perspective (emulation/relief.py casts the rays): roofs and
crowns lean away from the point below the camera, shift as it moves and hide what lies behind
them. Agents walk on the ground, so they show only where the ray meets the ground. Every view
carries the depth along the optical axis: the truth for tests, and a depth camera's frame.

Below the altitude where the camera's pixels are finer than the scene's, the ground gets the
texture that its photo is too coarse to hold (emulation/ground_detail.py), as real ground has.
"""

from __future__ import annotations


import cv2
import numpy as np

from riskland.camera_view import CameraView
from riskland.emulation.agents import AgentBoxes
from riskland.emulation.ground_detail import GroundDetail
from riskland.emulation.relief import Relief, ray_depth_m
from riskland.emulation.scene import Scene
from riskland.emulation.synthetic import car_top
from riskland.geometry import CameraModel, Pose, render_from_ground
from riskland.perception.classes import NO_GROUND, Cls

METRIC_ALTITUDE_M = 30.0
_ON_GROUND_M = 0.3  # a ray that meets the scene lower than this sees the ground, and its agents
_AGENT_BGR = {
    Cls.VEHICLE: [(30, 30, 200), (200, 200, 200), (25, 25, 25), (160, 90, 30), (235, 235, 240), (40, 120, 200)],
    Cls.PERSON: [(40, 40, 180), (180, 60, 40), (30, 160, 200), (200, 200, 200), (60, 60, 60), (150, 40, 150)],
    Cls.BIKE: [(20, 20, 20), (0, 140, 255), (200, 60, 60)],
}


def _agent_corners(agents: AgentBoxes, scene: Scene) -> np.ndarray:
    """(n, 4, 2) ground corners (north, east) of the agents' boxes."""
    x0, y0, x1, y1 = (agents.boxes[:, i] - 0.5 for i in range(4))
    x1, y1 = x1 + 1.0, y1 + 1.0  # boxes are inclusive pixel ranges
    cols = np.stack([x0, x1, x1, x0], axis=1)
    rows = np.stack([y0, y0, y1, y1], axis=1)
    return scene.grid.to_ground(np.stack([cols, rows], axis=-1))


def draw_agents(image: np.ndarray, labels: np.ndarray, agents: AgentBoxes, polygons_px: np.ndarray) -> None:
    """Fill each agent's polygon (pixels of `image`) with its colour and class."""
    for poly, cls, track in zip(polygons_px, agents.classes, agents.track_ids):
        if not np.isfinite(poly).all():
            continue
        pts = np.round(poly).astype(np.int32)
        palette = _AGENT_BGR.get(Cls(int(cls)), [(128, 128, 128)])
        colour = palette[int(track) % len(palette)]
        cv2.fillConvexPoly(labels, pts, int(cls))
        if cls == Cls.VEHICLE:
            car_top(image, poly, colour)
            continue
        cv2.fillConvexPoly(image, pts, colour)
        centre = poly.mean(axis=0)
        inner = np.round(centre + 0.45 * (poly - centre)).astype(np.int32)  # a head, a rider
        cv2.fillConvexPoly(image, inner, tuple(int(v * 0.35) for v in colour))


class SceneCamera:
    def __init__(self, scene: Scene, camera: CameraModel) -> None:
        self.scene = scene
        self.camera = camera
        # The ground's texture below the scene image's resolution, seen low down.
        self.detail = GroundDetail(scene.grid, scene.detail_contrast) if scene.detail_contrast > 0 else None
        self.relief = Relief(scene.heights_m, scene.grid) if scene.heights_m is not None else None
        # Without labels the scene still knows where it has ground, if not what it is.
        self._classes = scene.labels if scene.labels is not None else np.full(scene.shape_px, int(Cls.UNKNOWN), np.uint8)

    def render(self, pose: Pose, t: float, camera: CameraModel | None = None) -> CameraView:
        camera = camera or self.camera
        scene = self.scene
        classes = self._classes
        hits = self.relief.cast(camera, pose) if self.relief is not None else None
        if hits is None:
            image = render_from_ground(scene.image_at(t), scene.grid, camera, pose, interpolation=cv2.INTER_LINEAR, border_mode=cv2.BORDER_REFLECT)
            labels = render_from_ground(classes, scene.grid, camera, pose, border_value=NO_GROUND)
            image = self._detailed(image, labels, camera, pose, None)
            self._draw_agents(image, labels, pose, t, camera)
            return CameraView(image, labels, pose, t, ray_depth_m(camera, pose, 0.0))
        image = cv2.remap(scene.image_at(t), hits.map_col, hits.map_row, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
        labels = cv2.remap(classes, hits.map_col, hits.map_row, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=NO_GROUND)
        image = self._detailed(image, labels, camera, pose, (hits.map_col, hits.map_row))
        # Agents walk on the ground: where a ray meets a roof or a crown first, they are hidden.
        with_agents, agent_labels = image.copy(), labels.copy()
        if self._draw_agents(with_agents, agent_labels, pose, t, camera):
            ground = (hits.height_m < _ON_GROUND_M).astype(np.uint8)
            cv2.copyTo(with_agents, ground, image)
            cv2.copyTo(agent_labels, ground, labels)
        return CameraView(image, labels, pose, t, ray_depth_m(camera, pose, hits.height_m))

    def _detailed(self, image: np.ndarray, labels: np.ndarray, camera: CameraModel, pose: Pose, cells: tuple[np.ndarray, np.ndarray] | None) -> np.ndarray:
        """The view with the ground's fine texture, except on water, which has none."""
        if self.detail is None:
            return image
        factor = self.detail.factor(camera, pose, cells)
        if factor is None:
            return image
        factor[labels == Cls.WATER] = 0.0
        return np.clip(np.rint(image * (1.0 + factor[..., None])), 0, 255).astype(np.uint8)

    def _draw_agents(self, image: np.ndarray, labels: np.ndarray, pose: Pose, t: float, camera: CameraModel) -> bool:
        """Draw the agents in view as ground polygons; whether any was."""
        agents = self.scene.agents_at(t)
        if not len(agents.boxes):
            return False
        polygons = camera.ground_to_image(pose, _agent_corners(agents, self.scene))
        with np.errstate(invalid="ignore"):
            lo, hi = polygons.min(axis=1), polygons.max(axis=1)
            seen = (hi[:, 0] >= 0) & (hi[:, 1] >= 0) & (lo[:, 0] < camera.width_px) & (lo[:, 1] < camera.height_px)
        if not seen.any():
            return False
        draw_agents(image, labels, AgentBoxes(agents.boxes[seen], agents.classes[seen], agents.track_ids[seen]), polygons[seen])
        return True

    def metric_view(self, vehicle: Pose, t: float, altitude_m: float = METRIC_ALTITUDE_M) -> CameraView:
        """The metric camera C_M: nadir, `altitude_m` above the ground below the vehicle,
        heading with the vehicle."""
        return self.render(Pose(vehicle.north_m, vehicle.east_m, -altitude_m, 0.0, 0.0, vehicle.yaw_rad), t)
