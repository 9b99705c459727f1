"""Heights from a depth camera's frame: the same HeightEstimate the parallax gives, from depth.

A depth camera (a stereo pair such as a RealSense or an OAK-D) reports, per pixel, the depth Z
along its optical axis. With the camera's pose, the height of the point seen there above the
ground plane is h = altitude − Z·d, where d is the down component (in the world) of the pixel's
ray scaled to unit length along the optical axis. A stereo pair of baseline B and focal f
measures disparity with a noise σ_d, so its depth's noise grows as the square of the depth:
σ_Z = Z²·σ_d / (f·B); the height's σ is that times d. Past `max_range_m` (15 m for the 5–8 cm
baselines of the small stereo cameras), or where the camera gives no depth (0, NaN, inf), the
height is unknown; what is left goes to the same fusion (height_cue.height_risk) as the parallax.

Pure: a frame, a pose and the camera's parameters in, the estimate out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from riskland.geometry import CameraModel, Pose, ray_down
from riskland.perception.parallax import HeightEstimate


@dataclass(frozen=True)
class StereoDepthModel:
    baseline_m: float = 0.065  # between the pair's two imagers
    disparity_sigma_px: float = 0.1  # the matcher's noise, at the depth frame's own size
    max_range_m: float = 15.0


def depth_sigma_m(depth_m: np.ndarray, camera: CameraModel, model: StereoDepthModel) -> np.ndarray:
    """σ_Z = Z²·σ_d / (f·B)."""
    return (depth_m * depth_m * (model.disparity_sigma_px / (camera.fx * model.baseline_m))).astype(np.float32)


def fuse_estimates(a: HeightEstimate, b: HeightEstimate) -> HeightEstimate:
    """Per pixel, the more certain of two estimates of the same frame (either may be unknown)."""
    take_b = b.sigma_m < a.sigma_m
    return HeightEstimate(
        np.where(take_b, b.height_m, a.height_m), np.where(take_b, b.sigma_m, a.sigma_m), max(a.baseline_m, b.baseline_m), a.ground_offset_m
    )


def heights_from_depth(depth_m: np.ndarray, camera: CameraModel, pose: Pose, model: StereoDepthModel = StereoDepthModel()) -> HeightEstimate:
    """Each pixel's height above the ground plane from a depth frame of `camera`'s size."""
    if depth_m.shape != (camera.height_px, camera.width_px):
        raise ValueError(f"depth frame is {depth_m.shape[1]}×{depth_m.shape[0]} px, the camera {camera.width_px}×{camera.height_px}")
    down = ray_down(camera, pose)
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(depth_m) & (depth_m > 0) & (depth_m <= model.max_range_m)
    depth = np.where(valid, depth_m, 0.0).astype(np.float32)
    height = np.where(valid, pose.altitude_m - depth * down, np.nan).astype(np.float32)
    sigma = np.where(valid, depth_sigma_m(depth, camera, model) * np.abs(down), np.inf).astype(np.float32)
    return HeightEstimate(height, sigma, 0.0, 0.0)
