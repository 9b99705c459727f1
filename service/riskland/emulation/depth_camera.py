"""The emulator's depth camera: the scene camera's rendered depth with a stereo pair's noise.

A stereo pair's depth noise grows as the square of the depth (perception/depth_heights.py); past
its range, and where the noise takes the depth below zero, it reports no depth (0), as a
RealSense's z16 stream does.
"""

from __future__ import annotations

import numpy as np

from riskland.geometry import CameraModel
from riskland.perception.depth_heights import StereoDepthModel, depth_sigma_m


def noisy_depth(depth_m: np.ndarray, camera: CameraModel, model: StereoDepthModel, rng: np.random.Generator) -> np.ndarray:
    """A depth frame as the stereo camera would report it: noisy, 0 where it has none."""
    with np.errstate(invalid="ignore"):
        in_range = np.isfinite(depth_m) & (depth_m > 0) & (depth_m <= model.max_range_m)
    depth = np.where(in_range, depth_m, 0.0).astype(np.float32)
    noisy = depth + depth_sigma_m(depth, camera, model) * rng.standard_normal(depth.shape, dtype=np.float32)
    return np.where(in_range & (noisy > 0), noisy, 0.0).astype(np.float32)
