"""The surface under the spot: how high the ground the vehicle is descending onto stands above
the datum its altitude is measured from (home, or the emulator's ground).

The lander's altitude is over the datum, and its descent law slows, and hands over to the land
mode, at altitudes over that datum. A spot on a platform or on ground that rises towards it is
nearer than the altitude says, and the vehicle would arrive early and fast. The height cue knows
better wherever it had parallax (or depth), so each estimate leaves a sample of the surface's
points on the ground, and the lander asks for the surface under p̄ from the newest sample that
saw it. Under the vehicle in the last metres of a descent a pure descent gives no parallax, so
the sample that answers is one taken higher up, while the vehicle still moved sideways.

Pure: samples in, heights out; no clock, no I/O.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class HeightSummary:
    """One height estimate in four numbers, for the decision log."""

    known_share: float  # of the frame's pixels, those with a confident height
    standing_share: float  # of those, the ones raised: standing height.elevated_m up, or a step
    baseline_m: float  # between the two views the parallax came from (0: a depth frame alone)
    ground_offset_m: float  # the fitted ground above the datum


@dataclass(frozen=True)
class SurfaceSample:
    """The surface one estimate saw: `points` (n, 3) float32 of north, east and height above
    the datum, each where its pixel's ray meets the surface, not where it meets the datum;
    `standing` (n,) where the fusion raised them, and `spacing_m` between neighbours."""

    t: float
    points: np.ndarray
    standing: np.ndarray
    spacing_m: float
    summary: HeightSummary

    @property
    def standing_ne(self) -> np.ndarray:
        """Where what stands up stands, (m, 2) north and east."""
        return self.points[self.standing, :2]


class SurfaceMemory:
    """The last `keep` samples, and the surface under a point from the newest that saw it."""

    def __init__(self, radius_m: float, min_points: int = 5, keep: int = 64) -> None:
        self.radius_m = radius_m
        self.min_points = min_points
        # Each sample with its points' bounds, so that a query skips the samples that cannot hold it.
        self._samples: deque[tuple[SurfaceSample, np.ndarray, np.ndarray]] = deque(maxlen=keep)

    def reset(self) -> None:
        self._samples.clear()

    def add(self, sample: SurfaceSample) -> None:
        if len(sample.points):
            ne = sample.points[:, :2]
            self._samples.append((sample, ne.min(axis=0), ne.max(axis=0)))

    def __len__(self) -> int:
        return len(self._samples)

    def height_at(self, ne: tuple[float, float] | np.ndarray) -> float | None:
        """The median height of the surface within `radius_m` of a ground point, from the newest
        sample with at least `min_points` there; None where no sample has (fly the datum)."""
        point = np.asarray(ne, dtype=float)[:2]
        r2 = self.radius_m * self.radius_m
        for sample, lo, hi in reversed(self._samples):
            if (point < lo - self.radius_m).any() or (point > hi + self.radius_m).any():
                continue
            p = sample.points
            near = (p[:, 0] - point[0]) ** 2 + (p[:, 1] - point[1]) ** 2 <= r2
            if np.count_nonzero(near) >= self.min_points:
                return float(np.median(p[near, 2]))
        return None
