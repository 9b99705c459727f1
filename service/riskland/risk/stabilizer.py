"""Stabilizer: p̄ = mean of the last N candidates, and the consistency gate on descent.

Candidates are averaged on the ground (north, east), not in image pixels as in the paper: the
image moves with the vehicle, so a pixel average mixes views, while a ground average does not.
Descent is allowed once ‖p̄ − c‖ < τ has held for M consecutive steps, c being the point below
the vehicle; τ is a ground radius, which is the paper's τ(z) in pixels at altitude z.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from riskland.config import StabilizerConfig
from riskland.geometry import CameraModel


@dataclass(frozen=True)
class Stability:
    mean_ne: tuple[float, float]
    distance_m: float
    count: int
    consistent: bool


def tau_px(camera: CameraModel, tau_m: float, altitude_m: float) -> float:
    """τ(z): the ground radius τ as pixels of a nadir view at altitude z."""
    return tau_m / camera.gsd_m(altitude_m)


class Stabilizer:
    def __init__(self, config: StabilizerConfig) -> None:
        self.config = config
        self._window: deque[np.ndarray] = deque(maxlen=config.window)
        self.count = 0

    def _average(self, window: deque[np.ndarray]) -> np.ndarray:
        points = np.asarray(window)
        if self.config.average == "mean":
            return points.mean(axis=0)
        if self.config.average == "median":
            return np.median(points, axis=0)
        # The medoid: the candidate with the least summed distance to the others.
        spread = np.linalg.norm(points[:, None, :] - points[None, :, :], axis=-1).sum(axis=1)
        return points[int(np.argmin(spread))]

    def reset(self) -> None:
        self._window.clear()
        self.count = 0

    @property
    def mean_ne(self) -> tuple[float, float] | None:
        """p̄ so far, or None before the first candidate."""
        if not self._window:
            return None
        mean = self._average(self._window)
        return float(mean[0]), float(mean[1])

    def update(self, candidate_ne: np.ndarray, vehicle_ne: np.ndarray, acceptable: bool = True) -> Stability:
        """Add a candidate. `acceptable` False (an unsafe spot) breaks consistency like a far p̄."""
        self._window.append(np.asarray(candidate_ne, dtype=float))
        mean = self._average(self._window)
        distance = float(np.linalg.norm(mean - np.asarray(vehicle_ne, dtype=float)))
        self.count = self.count + 1 if (distance < self.config.tau_m and acceptable) else 0
        return Stability((float(mean[0]), float(mean[1])), distance, self.count, self.count >= self.config.consistency_steps)
