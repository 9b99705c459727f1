"""Recorded depth frames: single-channel 16-bit PNGs of millimetres, 0 where the camera had no
depth (the z16 format RealSense and DepthAI record). A live device streams the same frames through
its own library (pyrealsense2 or depthai, neither a dependency of riskland)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from riskland.errors import InvalidInputError

DEPTH_UNIT_M = 0.001


class DepthFileError(InvalidInputError):
    """A recorded depth frame cannot be read; the message names the file."""


def read_depth_png(path: str | Path, shape_px: tuple[int, int] | None = None) -> np.ndarray:
    """A depth frame in metres (float32, 0 where there is none); `shape_px` (height, width), when
    given, is the size it must have."""
    path = Path(path)
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise DepthFileError(f"{path}: cannot read a depth frame (missing, not an image, or corrupt)")
    if image.dtype != np.uint16 or image.ndim != 2:
        raise DepthFileError(f"{path}: a depth frame must be a single-channel 16-bit PNG of millimetres, got {image.dtype} with {1 if image.ndim == 2 else image.shape[2]} channel(s)")
    if shape_px is not None and image.shape != shape_px:
        raise DepthFileError(f"{path}: is {image.shape[1]}×{image.shape[0]} px, the camera {shape_px[1]}×{shape_px[0]} px")
    return image.astype(np.float32) * DEPTH_UNIT_M


def write_depth_png(path: str | Path, depth_m: np.ndarray) -> None:
    """The same format back (what a recording of the emulator's depth camera writes)."""
    mm = np.where(np.isfinite(depth_m) & (depth_m > 0), np.rint(depth_m / DEPTH_UNIT_M), 0)
    cv2.imwrite(str(path), np.clip(mm, 0, 65535).astype(np.uint16))
