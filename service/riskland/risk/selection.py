"""Landing-spot selection: p* = argmin over the view of V(p) = α·R_f(p) + β·L(p).

L is the ground distance (metres) from p to the point straight below the vehicle. The paper
measures it from the image centre; below a tilted body-fixed camera the two differ by metres,
and it is the point below the vehicle that the vehicle can reach soonest.

With a spot already chosen (p̄), the best spot within τ of it is kept unless another beats it by
`switch_margin`. Without that hysteresis two far-apart spots of nearly equal cost take turns
as the argmin, each switch resets the consistency count, and the vehicle hovers. While that
spot stays safe it is kept whatever the margin: the ground right below a low vehicle can read
riskier than the same lawn seen from afar, so two safe spots would take turns all the same.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from riskland.config import SelectionConfig


@dataclass(frozen=True)
class Candidate:
    """A spot in the selection image: pixel, cost V and expanded risk R_f there."""

    u_px: int
    v_px: int
    cost: float
    risk: float


class SpotSelector:
    def __init__(self, config: SelectionConfig) -> None:
        self.config = config
        self._distance_cache: dict[tuple[int, int], np.ndarray] = {}

    def _distance_px(self, shape: tuple[int, int], origin_px: tuple[int, int]) -> np.ndarray:
        """Pixel distance to origin_px, cut from a cached image twice the size: no per-frame
        hypot over the whole image."""
        h, w = shape
        big = self._distance_cache.get(shape)
        if big is None:
            rows = np.arange(2 * h - 1, dtype=np.float32)[:, None] - (h - 1)
            cols = np.arange(2 * w - 1, dtype=np.float32)[None, :] - (w - 1)
            big = self._distance_cache[shape] = np.hypot(rows, cols)
        u0 = min(max(origin_px[0], 0), w - 1)
        v0 = min(max(origin_px[1], 0), h - 1)
        return big[h - 1 - v0 : 2 * h - 1 - v0, w - 1 - u0 : 2 * w - 1 - u0]

    def cost(self, risk_f: np.ndarray, origin_px: tuple[int, int], gsd_m: float) -> np.ndarray:
        """V over the image. `origin_px` is the point below the vehicle (clamped into view)."""
        c = self.config
        distance = self._distance_px(risk_f.shape, origin_px)
        return cv2.addWeighted(risk_f, c.alpha, distance, c.beta_per_m * gsd_m, 0.0)

    def _best_near(self, cost: np.ndarray, centre_px: tuple[int, int], radius_px: int) -> tuple[float, tuple[int, int]] | None:
        """The least cost within `radius_px` of a pixel, or None when that disc is out of view."""
        h, w = cost.shape
        u0, v0 = centre_px
        x0, x1, y0, y1 = max(u0 - radius_px, 0), min(u0 + radius_px + 1, w), max(v0 - radius_px, 0), min(v0 + radius_px + 1, h)
        if x0 >= x1 or y0 >= y1:
            return None
        disc = np.zeros((y1 - y0, x1 - x0), np.uint8)
        cv2.circle(disc, (u0 - x0, v0 - y0), radius_px, 255, -1)
        if not disc.any():
            return None
        min_cost, _, (u, v), _ = cv2.minMaxLoc(cost[y0:y1, x0:x1], disc)
        return min_cost, (u + x0, v + y0)

    def keeps(self, kept_cost: float, kept_risk: float, best_cost: float, keep_risk_max: float) -> bool:
        """Whether p̄ (or the best spot near it) stays the choice against the best spot elsewhere:
        while its risk is at most `keep_risk_max`, or its cost is within the switch margin."""
        return kept_risk <= keep_risk_max or kept_cost <= best_cost + self.config.switch_margin

    def select(
        self,
        risk_f: np.ndarray,
        origin_px: tuple[int, int],
        gsd_m: float,
        keep_px: tuple[int, int] | None = None,
        keep_radius_m: float = 1.0,
        keep_risk_max: float = -math.inf,
    ) -> list[Candidate]:
        """The best spot first, then up to `alternatives` next-best spots, each at least
        `separation_m` from those before it. `keep_px` is the spot chosen so far (p̄), if any: the
        best spot near it comes first while it `keeps`."""
        cost = self.cost(risk_f, origin_px, gsd_m)
        separation_px = max(1, round(self.config.separation_m / gsd_m))
        found: list[Candidate] = []
        for k in range(1 + self.config.alternatives):
            min_cost, _, (u, v), _ = cv2.minMaxLoc(cost)
            if not np.isfinite(min_cost):
                break
            if k == 0 and keep_px is not None:
                near = self._best_near(cost, keep_px, max(1, round(keep_radius_m / gsd_m)))
                if near is not None and self.keeps(near[0], float(risk_f[near[1][1], near[1][0]]), min_cost, keep_risk_max):
                    min_cost, (u, v) = near
            found.append(Candidate(int(u), int(v), float(min_cost), float(risk_f[v, u])))
            # Ruling out the neighbourhood in the cost itself is cheaper than a masked search.
            cv2.circle(cost, (u, v), separation_px, np.inf, thickness=-1)
        return found
