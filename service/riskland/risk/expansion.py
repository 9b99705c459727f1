"""Altitude-dependent risk expansion (the paper's R_f).

Above the switch altitude: R_f = G_large * R_local. Below it: R_f = G_moderate * Dilate_kd(z)(R_local),
with k_d(z) moving linearly from `dilation_high_m` at the switch altitude to `dilation_low_m`
at the ground. Sizes are configured in metres and turned into pixels with the view's ground
sampling distance.

The paper shrinks k_d as the vehicle descends, trusting a closer view with narrower gaps. The
defaults keep it at 1.5 m all the way down: over real campus ground a network reads a clipped
hedge or a planted bed 1.5–2.5 m wide as lawn, and only a margin that stays wide rules such a strip
out (docs/trials.md, "A margin kept to the ground").
"""

from __future__ import annotations

import math
from functools import lru_cache

import cv2
import numpy as np

from riskland.config import ExpansionConfig

# Past this σ (pixels) the blur runs on a copy shrunk so that σ is about this size again: a
# Gaussian that wide carries no detail finer than the shrunk grid, and the direct blur costs
# grow with the kernel (6 ms at σ = 20 px on 640×360, against 0.3 ms this way).
_DIRECT_SIGMA_PX = 3.0


@lru_cache(maxsize=64)
def _disc(radius_px: int) -> np.ndarray:
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius_px + 1, 2 * radius_px + 1))


def gaussian_blur(image: np.ndarray, sigma_px: float) -> np.ndarray:
    """Gaussian blur of a float32 image, edge-replicated, in time independent of σ."""
    if sigma_px < 0.3:
        return image.copy()
    if sigma_px <= _DIRECT_SIGMA_PX:
        return cv2.GaussianBlur(image, (0, 0), sigma_px, borderType=cv2.BORDER_REPLICATE)
    h, w = image.shape
    factor = sigma_px / _DIRECT_SIGMA_PX
    small_size = (max(1, math.ceil(w / factor)), max(1, math.ceil(h / factor)))
    small = cv2.resize(image, small_size, interpolation=cv2.INTER_AREA)
    sigma_small = sigma_px * small_size[0] / w
    small = cv2.GaussianBlur(small, (0, 0), sigma_small, borderType=cv2.BORDER_REPLICATE)
    return cv2.resize(small, (w, h), interpolation=cv2.INTER_LINEAR)


class RiskExpansion:
    """Turns the local risk levels into the smooth field R_f that selection minimises."""

    def __init__(self, config: ExpansionConfig) -> None:
        self.config = config

    def dilation_radius_m(self, altitude_m: float) -> float:
        """k_d(z): the dilation radius below the switch altitude, linear in the altitude."""
        c = self.config
        frac = min(max(altitude_m / c.switch_altitude_m, 0.0), 1.0)
        return c.dilation_low_m + frac * (c.dilation_high_m - c.dilation_low_m)

    def __call__(self, levels: np.ndarray, altitude_m: float, gsd_m: float) -> np.ndarray:
        """R_f (float32, same shape) from uint8 levels 0..4 seen at `gsd_m` metres per pixel."""
        c = self.config
        if altitude_m > c.switch_altitude_m:
            return gaussian_blur(levels.astype(np.float32), c.large_sigma_m / gsd_m)
        radius_px = round(self.dilation_radius_m(altitude_m) / gsd_m)
        dilated = cv2.dilate(levels, _disc(radius_px)) if radius_px >= 1 else levels
        return gaussian_blur(dilated.astype(np.float32), c.moderate_sigma_m / gsd_m)
