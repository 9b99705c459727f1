"""The paper's metrics (Table 1), judged on the risk map of a "metric camera" C_M: nadir, 30 m
above the vehicle's x-y, heading with it. Pure functions of risk images; the trials render the
images.

At a touchdown, C_M hangs 30 m above the touchdown point, so the point is C_M's image centre:
- Success: no high-risk pixel (level ≥ γ_r) within 0.5 m of the point;
- Risk %: the high-risk share of the 2 m-diameter circle around it;
- Proximity: the distance to the nearest high-risk pixel, capped at the largest distance the
  view can show in every direction (and flagged) when there is none in view;
- W1 and W2: the nearest hazard within 1 m, or between 1 and 2 m;
- what the nearest hazard is, where the judge has class labels (the maps): a failed landing's
  cause, a tree or a person, is what tells perception's misses from the policy's.
Ground outside the scene (UNKNOWN) counts as high risk: nobody knows it is safe.
During the descent below 30 m, IoU compares the high-risk pixels of the vehicle's own view with
C_M's over the ground the vehicle sees, in C_M's image.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from riskland.geometry import CameraModel, Pose

METRIC_ALTITUDE_M = 30.0
SUCCESS_RADIUS_M = 0.5
RISK_CIRCLE_RADIUS_M = 1.0
W1_M, W2_M = 1.0, 2.0


@dataclass(frozen=True)
class TouchdownMetrics:
    success: bool
    risk_pct: float
    proximity_m: float
    proximity_capped: bool  # no high-risk pixel in view: proximity is the view's reach
    w1: bool
    w2: bool
    nearest_class: int | None = None  # the class id of the nearest hazard; None: no labels, or none in view


def high_risk(risk: np.ndarray, high_level: int) -> np.ndarray:
    """The high-risk mask of a risk image: level ≥ γ_r, and ground nobody saw (UNKNOWN)."""
    return risk >= high_level


def touchdown_metrics(high: np.ndarray, gsd_m: float, point_px: tuple[float, float] | None = None, classes: np.ndarray | None = None) -> TouchdownMetrics:
    """The metrics of a touchdown at `point_px` (C_M's centre by default) of a high-risk mask
    whose pixels are `gsd_m` wide on the ground; `classes`, the labels the mask was drawn from,
    name the nearest hazard."""
    h, w = high.shape
    cx, cy = point_px if point_px is not None else ((w - 1) / 2, (h - 1) / 2)
    rows, cols = np.nonzero(high)
    reach_m = min(cx + 0.5, w - 0.5 - cx, cy + 0.5, h - 0.5 - cy) * gsd_m
    nearest_class = None
    if len(rows):
        distance_m = np.hypot(cols - cx, rows - cy) * gsd_m
        i = int(np.argmin(distance_m))
        proximity, capped = float(distance_m[i]), False
        if classes is not None:
            nearest_class = int(classes[rows[i], cols[i]])
    else:
        distance_m, proximity, capped = np.zeros(0), reach_m, True
    ys, xs = np.mgrid[0:h, 0:w]
    in_circle = np.hypot(xs - cx, ys - cy) * gsd_m <= RISK_CIRCLE_RADIUS_M
    risk_pct = 100.0 * float(high[in_circle].mean()) if in_circle.any() else 0.0
    return TouchdownMetrics(
        success=bool(not (distance_m <= SUCCESS_RADIUS_M).any()),
        risk_pct=risk_pct,
        proximity_m=proximity,
        proximity_capped=capped,
        w1=proximity < W1_M,
        w2=W1_M <= proximity < W2_M,
        nearest_class=nearest_class,
    )


def metric_pose(vehicle: Pose, altitude_m: float = METRIC_ALTITUDE_M) -> Pose:
    """C_M's pose for a vehicle pose: nadir, `altitude_m` above the ground below it, same heading."""
    return Pose(vehicle.north_m, vehicle.east_m, -altitude_m, 0.0, 0.0, vehicle.yaw_rad)


def view_in_metric_camera(high: np.ndarray, camera: CameraModel, pose: Pose, metric: Pose) -> tuple[np.ndarray, np.ndarray]:
    """A mask seen by `camera` at `pose`, drawn into C_M's image at `metric` (same camera model):
    the mask there, and where the vehicle's view covers C_M's image."""
    size = (camera.width_px, camera.height_px)
    # C_M pixel → ground → vehicle pixel: the map warpPerspective samples the vehicle image with.
    metric_to_view = camera.ground_to_image_homography(pose) @ np.linalg.inv(camera.ground_to_image_homography(metric))
    flags = cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP
    warped = cv2.warpPerspective(high.astype(np.uint8), metric_to_view, size, flags=flags, borderValue=0)
    covered = cv2.warpPerspective(np.ones_like(high, np.uint8), metric_to_view, size, flags=flags, borderValue=0)
    return warped.astype(bool), covered.astype(bool)


def high_risk_iou(seen: np.ndarray, reference: np.ndarray, where: np.ndarray | None = None) -> float | None:
    """IoU of two high-risk masks (within `where`); None when neither holds a high pixel there,
    since agreement on nothing says nothing."""
    if where is not None:
        seen, reference = seen & where, reference & where
    union = np.count_nonzero(seen | reference)
    return None if union == 0 else np.count_nonzero(seen & reference) / union
