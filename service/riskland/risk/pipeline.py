"""One perception-rate step of the method: memory update, local view, expansion, selection and
stabilizer, with a record of what each decided and how long it took.

The local view, the expansion and the selection run at a working resolution: the camera's own
when its ground sampling distance is coarser than the memory's cells, and a power-of-two
fraction of it lower down, where the memory holds no finer detail than its cells anyway. That
keeps metric kernels a bounded number of pixels wide at every altitude (between one and two
memory cells per pixel).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from riskland.config import Config
from riskland.geometry import CameraModel, Pose
from riskland.risk.expansion import RiskExpansion
from riskland.risk.memory import MemoryUpdate, RiskMemory
from riskland.risk.selection import Candidate, SpotSelector
from riskland.risk.stabilizer import Stabilizer
from riskland.risk.surface import SurfaceSample

STAGES = ("memory_update", "local_view", "expansion", "selection", "stabilizer")
_MIN_WORKING_WIDTH_PX = 32


@dataclass(frozen=True)
class Spot:
    """A candidate landing spot: camera pixel (full resolution), ground point, cost and R_f."""

    u_px: float
    v_px: float
    north_m: float
    east_m: float
    cost: float
    risk: float


@dataclass(frozen=True)
class FrameAssessment:
    """What the risk pipeline decided for one frame."""

    t: float
    accepted: bool
    reason: str = ""
    spot: Spot | None = None
    alternatives: tuple[Spot, ...] = ()
    mean_ne: tuple[float, float] | None = None
    mean_px: tuple[float, float] | None = None
    distance_m: float | None = None
    consistency: int = 0
    consistent: bool = False
    safe: bool = False
    clearance_m: float | None = None  # from p̄ to the nearest high-risk ground, up to descent.clear_m
    working_scale: float = 1.0
    timings_ms: dict[str, float] = field(default_factory=dict)


def hazard_clearance_m(levels: np.ndarray, point_px: np.ndarray, gsd_m: float, radius_m: float, high_level: int) -> float:
    """Ground distance from a point of a risk-level image to the nearest pixel at or above
    `high_level`, searched only within `radius_m` (that value when none is nearer) and only
    inside the image: what lies beyond the view is for the memory's unknown ground to answer.
    A point outside the image is 0 m clear."""
    if not np.isfinite(point_px).all():
        return 0.0
    u, v = (int(round(c)) for c in point_px)
    h, w = levels.shape
    if not (0 <= u < w and 0 <= v < h):
        return 0.0
    r = int(math.ceil(radius_m / gsd_m))
    top, left = max(v - r, 0), max(u - r, 0)
    rows, cols = np.nonzero(levels[top : v + r + 1, left : u + r + 1] >= high_level)
    if not len(rows):
        return radius_m
    return min(float(np.sqrt(np.min((rows + top - v) ** 2 + (cols + left - u) ** 2))) * gsd_m, float(radius_m))


class RiskPipeline:
    def __init__(self, config: Config, camera: CameraModel, timer: Callable[[], float] = time.perf_counter) -> None:
        self.config = config
        self.camera = camera
        self.memory = RiskMemory(config.memory)
        self.expansion = RiskExpansion(config.expansion)
        self.selector = SpotSelector(config.selection)
        self.stabilizer = Stabilizer(config.stabilizer)
        self._timer = timer
        self._kept_risk: float | None = None  # R_f at p̄ when it was last in view
        # Up to this risk p̄ is kept against any other spot (selection.keep_while_safe).
        self._keep_risk_max = config.risk.safe_max if config.selection.keep_while_safe else -math.inf

    def reset(self, centre_ne: tuple[float, float], keep_memory: bool = False) -> None:
        """The emergency begins: forget the candidates, and the map unless it was warmed."""
        if not keep_memory:
            self.memory.reset(centre_ne)
        self.stabilizer.reset()
        self._kept_risk = None

    def warm(self, risk: np.ndarray, pose: Pose, t: float, surface: SurfaceSample | None = None) -> MemoryUpdate:
        """Fold a frame seen before the emergency into the map, choosing nothing."""
        update = self.memory.update(self.camera, pose, risk, t)
        self._fold_standing(update, surface, t)
        return update

    def _fold_standing(self, update: MemoryUpdate, surface: SurfaceSample | None, t: float) -> None:
        """What the height cue saw standing up, raised where it stands (RiskMemory.raise_points)."""
        if update.accepted and surface is not None and surface.standing.any():
            self.memory.raise_points(surface.standing_ne, self.config.risk.high_level, surface.spacing_m, t)

    def working_scale(self, altitude_m: float) -> float:
        """The largest power-of-two scale whose ground sampling distance is no finer than the
        memory's cells (finer would only repeat cells, at a cost)."""
        ratio = self.camera.gsd_m(max(altitude_m, 1e-3)) / self.config.memory.resolution_m
        floor = _MIN_WORKING_WIDTH_PX / self.camera.width_px
        return max(min(2.0 ** math.floor(math.log2(ratio)), 1.0), floor)

    def _spot(self, view_camera: CameraModel, pose: Pose, scale: float, c: Candidate) -> Spot:
        north, east = view_camera.image_to_ground(pose, np.array([c.u_px, c.v_px], dtype=float))
        return Spot((c.u_px + 0.5) / scale - 0.5, (c.v_px + 0.5) / scale - 0.5, float(north), float(east), c.cost, c.risk)

    @staticmethod
    def _in_view(camera: CameraModel, px: tuple[int, int] | None) -> bool:
        return px is not None and 0 <= px[0] < camera.width_px and 0 <= px[1] < camera.height_px

    def _kept_spot(self, kept_ne: np.ndarray, pose: Pose, best: Spot) -> Spot:
        """p̄ out of view: flying towards a spot tilts a body-fixed camera away from it, so the
        view loses the spot it is flying to, and the best spot left in view (often behind) would
        take over, to be dropped in turn once the vehicle turns. The memory still holds p̄'s
        ground as it was last seen, so p̄ stays the choice unless the view offers a spot cheaper
        by the switch margin and (with selection.keep_while_safe) p̄ is no longer safe."""
        c = self.config.selection
        kept_cost = c.alpha * self._kept_risk + c.beta_per_m * float(np.hypot(*(kept_ne - pose.ground_xy)))
        if not self.selector.keeps(kept_cost, self._kept_risk, best.cost, self._keep_risk_max):
            return best
        u, v = self.camera.ground_to_image(pose, kept_ne)
        return Spot(float(u), float(v), float(kept_ne[0]), float(kept_ne[1]), kept_cost, self._kept_risk)

    def step(self, risk: np.ndarray, pose: Pose, t: float, require_safe: bool = True, surface: SurfaceSample | None = None) -> FrameAssessment:
        """Fold in one risk image seen from `pose` at time `t` (and what the height cue saw
        standing up in it, where it stands), and choose the spot.

        `require_safe` False lets an unsafe best spot count towards consistency (the
        "descend on the best spot" policy)."""
        timings: dict[str, float] = {}
        tick = self._timer()

        def lap(stage: str) -> None:
            nonlocal tick
            now = self._timer()
            timings[stage] = (now - tick) * 1e3
            tick = now

        update = self.memory.update(self.camera, pose, risk, t)
        self._fold_standing(update, surface, t)
        lap("memory_update")
        if not update.accepted:
            return FrameAssessment(t, False, update.reason, timings_ms=timings)

        scale = self.working_scale(pose.altitude_m)
        view_camera = self.camera.scaled(scale)
        gsd = view_camera.gsd_m(pose.altitude_m)
        levels = self.memory.local_view(view_camera, pose, unknown_as=self.config.risk.unknown_level)
        lap("local_view")

        risk_f = self.expansion(levels, pose.altitude_m, gsd)
        lap("expansion")

        nadir = view_camera.ground_to_image(pose, pose.ground_xy)
        keep = kept_ne = None
        if self.stabilizer.mean_ne is not None:
            kept_ne = np.array(self.stabilizer.mean_ne)
            kept = view_camera.ground_to_image(pose, kept_ne)
            keep = (round(kept[0]), round(kept[1])) if np.isfinite(kept).all() else None
        candidates = self.selector.select(
            risk_f, (round(nadir[0]), round(nadir[1])), gsd, keep, self.config.stabilizer.tau_m, self._keep_risk_max
        )
        spots = [self._spot(view_camera, pose, scale, c) for c in candidates]
        best = spots[0]
        if kept_ne is not None and self.config.selection.keep_out_of_view and self._kept_risk is not None and not self._in_view(view_camera, keep):
            best = self._kept_spot(kept_ne, pose, best)
        lap("selection")

        safe = best.risk <= self.config.risk.safe_max
        stability = self.stabilizer.update(np.array([best.north_m, best.east_m]), pose.ground_xy, safe or not require_safe)
        if np.hypot(best.north_m - stability.mean_ne[0], best.east_m - stability.mean_ne[1]) < self.config.stabilizer.tau_m:
            self._kept_risk = best.risk
        mean_px = self.camera.ground_to_image(pose, np.array(stability.mean_ne))
        clearance = hazard_clearance_m(levels, view_camera.ground_to_image(pose, np.array(stability.mean_ne)), gsd, self.config.descent.clear_m, self.config.risk.high_level)
        lap("stabilizer")

        return FrameAssessment(
            t=t,
            accepted=True,
            spot=best,
            alternatives=tuple(spots[1:]),
            mean_ne=stability.mean_ne,
            mean_px=(float(mean_px[0]), float(mean_px[1])),
            distance_m=stability.distance_m,
            consistency=stability.count,
            consistent=stability.consistent,
            safe=safe,
            clearance_m=clearance,
            working_scale=scale,
            timings_ms=timings,
        )
