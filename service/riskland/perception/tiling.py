"""Scale-aware segmentation of a large image: resampled to the ground scale the network was
trained at, cut into overlapping tiles of its input size, segmented, and stitched back from the
tiles' centres, where the network saw context on every side."""

from __future__ import annotations

import cv2
import numpy as np

TRAINED_GSD_M = 0.08  # the middle of the training range (about 30 m up)
_MARGIN_PX = 32  # of each tile's edge, dropped where a neighbouring tile covers it


def _spans(size: int, tile: int, margin: int) -> list[tuple[int, int, int]]:
    """(tile start, kept start, kept end) along one axis: kept spans cover [0, size), and drop
    `margin` of every tile edge that is not the image's."""
    if size <= tile:
        return [(0, 0, size)]
    margin = min(margin, (tile - 1) // 4)
    starts = list(range(0, size - tile, tile - 2 * margin)) + [size - tile]
    return [(s, s + margin if s > 0 else 0, s + tile - margin if s + tile < size else size) for s in starts]


def segment_at_scale(segmenter, image_bgr: np.ndarray, metres_per_pixel: float, gsd_m: float = TRAINED_GSD_M) -> np.ndarray:
    """Class ids at the image's size, each tile seen at `gsd_m` metres per network pixel."""
    h, w = image_bgr.shape[:2]
    ih, iw = segmenter.meta.input_hw
    scale = metres_per_pixel / gsd_m
    sh, sw = max(ih, round(h * scale)), max(iw, round(w * scale))
    resampled = cv2.resize(image_bgr, (sw, sh), interpolation=cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR)
    ids = np.zeros((sh, sw), np.uint8)
    for y, y0, y1 in _spans(sh, ih, _MARGIN_PX):
        for x, x0, x1 in _spans(sw, iw, _MARGIN_PX):
            tile = segmenter.classes(np.ascontiguousarray(resampled[y : y + ih, x : x + iw]))
            ids[y0:y1, x0:x1] = tile[y0 - y : y1 - y, x0 - x : x1 - x]
    return cv2.resize(ids, (w, h), interpolation=cv2.INTER_NEAREST)
