"""Scale-aware segmentation of a large image: resampled to the ground scale the network was
trained at, cut into tiles of its input size, segmented, and stitched back."""

from __future__ import annotations

import math

import cv2
import numpy as np

TRAINED_GSD_M = 0.08  # the middle of the training range (about 30 m up)


def segment_at_scale(segmenter, image_bgr: np.ndarray, metres_per_pixel: float, gsd_m: float = TRAINED_GSD_M) -> np.ndarray:
    """Class ids at the image's size, each tile seen at `gsd_m` metres per network pixel."""
    h, w = image_bgr.shape[:2]
    ih, iw = segmenter.meta.input_hw
    scale = metres_per_pixel / gsd_m
    sh, sw = max(ih, round(h * scale)), max(iw, round(w * scale))
    resampled = cv2.resize(image_bgr, (sw, sh), interpolation=cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR)
    ids = np.zeros((sh, sw), np.uint8)
    rows, cols = math.ceil(sh / ih), math.ceil(sw / iw)
    for r in range(rows):
        for c in range(cols):
            y, x = min(r * ih, sh - ih), min(c * iw, sw - iw)  # the last tile overlaps inwards
            ids[y : y + ih, x : x + iw] = segmenter.classes(np.ascontiguousarray(resampled[y : y + ih, x : x + iw]))
    return cv2.resize(ids, (w, h), interpolation=cv2.INTER_NEAREST)
