"""Scenes that stand up, for the 2.5D tests: textured ground with a box of known height."""

from __future__ import annotations

import cv2
import numpy as np

from riskland.emulation.scene import Scene
from riskland.geometry import CameraModel, Pose, ray_down
from riskland.perception.classes import Cls

MPP = 0.05
BOX_M = 5.0  # the box's height


def box_scene(box_m: float = BOX_M, size_m: float = 40.0, ground: Cls = Cls.GRASS, half_ne_m: tuple[float, float] = (2.0, 3.0), centre_ne_m: tuple[float, float] = (3.0, 4.0)) -> Scene:
    """`size_m` of textured ground with a box of `2·half_ne_m` standing at `centre_ne_m`."""
    rng = np.random.default_rng(0)
    n = int(size_m / MPP)
    image = cv2.GaussianBlur(rng.integers(0, 255, (n, n, 3), dtype=np.uint8), (3, 3), 0)
    labels = np.full((n, n), int(ground), np.uint8)
    heights = np.zeros((n, n), np.float32)
    scene = Scene("box", image, MPP, labels)
    (cn, ce), (hn, he) = centre_ne_m, half_ne_m
    (c0, r0), (c1, r1) = np.rint(scene.grid.to_cell(np.array([[cn + hn, ce - he], [cn - hn, ce + he]]))).astype(int)
    labels[r0:r1, c0:c1] = Cls.BUILDING
    heights[r0:r1, c0:c1] = box_m
    return Scene("box", image, MPP, labels, heights_m=heights)


def project(camera: CameraModel, pose: Pose, ne: np.ndarray, height_m: np.ndarray) -> np.ndarray:
    """The pinhole projection of scene points (north, east, height)."""
    R = camera.rotation_world_from_camera(pose)
    points = np.stack([ne[..., 0], ne[..., 1], -height_m], axis=-1) - np.array([pose.north_m, pose.east_m, pose.down_m])
    cam = points @ R  # world → camera: Rᵀ·p, row-wise
    return np.stack([camera.fx * cam[..., 0] / cam[..., 2] + camera.cx, camera.fy * cam[..., 1] / cam[..., 2] + camera.cy], axis=-1)


def true_heights(view_depth_m: np.ndarray, camera: CameraModel, pose: Pose) -> np.ndarray:
    """The height of the surface each pixel sees, from the rendered depth."""
    return pose.altitude_m - view_depth_m * ray_down(camera, pose)
