"""Ground truth around a point of a scene: what a landing there would have hit."""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from riskland.emulation.scene import Scene
from riskland.perception.classes import NO_GROUND

SUCCESS_RADIUS_M = 0.5


@dataclass(frozen=True)
class TouchdownTruth:
    success: bool  # no high-risk label within SUCCESS_RADIUS_M of the point
    nearest_hazard_m: float | None  # None: no hazard within the search radius
    risk_at_point: int


def labels_around(scene: Scene, t: float, centre_ne: tuple[float, float], radius_m: float) -> np.ndarray:
    """The scene's labels (agents drawn in, at time t) in a square of ±radius around a point,
    at the scene's own resolution; NO_GROUND outside the scene. The centre is the middle pixel."""
    h, w = scene.shape_px
    col, row = np.rint(scene.grid.to_cell(np.asarray(centre_ne, float))).astype(int)
    r = int(math.ceil(radius_m / scene.metres_per_pixel))
    patch = np.full((2 * r + 1, 2 * r + 1), NO_GROUND, np.uint8)
    r0, r1, c0, c1 = max(row - r, 0), min(row + r + 1, h), max(col - r, 0), min(col + r + 1, w)
    if r0 < r1 and c0 < c1 and scene.labels is not None:
        patch[r0 - row + r : r1 - row + r, c0 - col + r : c1 - col + r] = scene.labels[r0:r1, c0:c1]
    agents = scene.agents_at(t)
    for (x0, y0, x1, y1), cls in zip(agents.boxes, agents.classes):
        a, b = (int(x0) - col + r, int(y0) - row + r), (int(x1) - col + r, int(y1) - row + r)
        if b[0] >= 0 and b[1] >= 0 and a[0] <= 2 * r and a[1] <= 2 * r:
            cv2.rectangle(patch, a, b, int(cls), -1)
    return patch


def touchdown_truth(scene: Scene, t: float, point_ne: tuple[float, float], risk_lut: np.ndarray, high_level: int, search_radius_m: float = 20.0) -> TouchdownTruth:
    """Success and nearest hazard for a touchdown at `point_ne` at time t. Ground outside the
    scene, or never labelled, counts as a hazard: nobody knows it is safe."""
    patch = labels_around(scene, t, point_ne, search_radius_m)
    risk = cv2.LUT(patch, risk_lut)
    high = (risk >= high_level) & (risk <= 4) | (patch == NO_GROUND)
    centre = patch.shape[0] // 2
    if not high.any():
        return TouchdownTruth(True, None, int(risk[centre, centre]))
    distance_px = cv2.distanceTransform((~high).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    nearest = float(distance_px[centre, centre]) * scene.metres_per_pixel
    level = int(risk[centre, centre]) if patch[centre, centre] != NO_GROUND else 4
    return TouchdownTruth(nearest > SUCCESS_RADIUS_M, nearest, level)
