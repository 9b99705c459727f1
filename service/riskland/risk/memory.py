"""The global risk memory: R_global(x) = max(R_global_prev(x), R_k(x)) on a ground-fixed grid,
with hazards that expire once the camera has not seen them for `hold_s`.

Cells store `level + 1`, so 0 means "never seen". With that encoding the paper's update is a
plain pixel-wise maximum: any observation beats "unknown", and a hazard, once seen, is never
lowered. Beyond the paper, each cell also keeps when its level was last seen (at that level or
higher). Where the camera now sees a lower level and the stored one has gone unseen for longer
than `hold_s`, the cell takes what the camera sees. A pure maximum ratchets: every pedestrian
leaves a permanent trail, and every frame in which the network misreads a lawn as paving raises
it for good, so the longer a search hovers, the less safe ground it has. A hazard the network
misses for a frame or two still holds, and ground out of view keeps its maximum. `hold_s` = 0
turns expiry off: the paper's memory.

The grid is a square window of `size_cells` that scrolls (by whole cells, so it stays aligned)
when the camera footprint leaves it; memory is bounded by `size_cells²` bytes (5· with
expiry: a time per cell), and ground that scrolls out is forgotten, which on a long flight is
ground far behind the vehicle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from riskland.config import MemoryConfig
from riskland.errors import InvalidInputError
from riskland.geometry import CameraModel, GroundGrid, Pose, render_from_ground

MAX_LEVEL = 4
UNKNOWN = 255
"""Never-seen ground in level images the memory returns, and "no ground seen here" (outside a
scene, a masked pixel) in risk images given to it: such pixels leave the map as it was."""

# risk level -> stored cell (level + 1); UNKNOWN -> 0, which the max leaves alone.
_ENCODE = np.zeros(256, np.uint8)
_ENCODE[: MAX_LEVEL + 1] = np.arange(1, MAX_LEVEL + 2)


@lru_cache(maxsize=8)
def _decode(unknown_as: int) -> np.ndarray:
    """Stored cell -> risk level, never-seen cells reading `unknown_as`."""
    lut = np.full(256, UNKNOWN, np.uint8)
    lut[0] = unknown_as
    lut[1 : MAX_LEVEL + 2] = np.arange(MAX_LEVEL + 1)
    lut.flags.writeable = False
    return lut


@dataclass(frozen=True)
class MemoryUpdate:
    """What one update did."""

    accepted: bool
    reason: str = ""
    cells_written: int = 0
    scrolled: bool = False
    clipped: bool = False


def _translation(dx: float, dy: float) -> np.ndarray:
    return np.array([[1.0, 0.0, dx], [0.0, 1.0, dy], [0.0, 0.0, 1.0]])


def check_risk_image(camera: CameraModel, risk: np.ndarray) -> None:
    """Refuse a risk image that does not fit the camera or holds values other than 0..4 and UNKNOWN."""
    expected = (camera.height_px, camera.width_px)
    if not isinstance(risk, np.ndarray) or risk.dtype != np.uint8 or risk.shape != expected:
        got = f"{risk.dtype} {risk.shape}" if isinstance(risk, np.ndarray) else type(risk).__name__
        raise InvalidInputError(f"risk image must be uint8 of shape {expected}, got {got}")
    bad = (risk > MAX_LEVEL) & (risk != UNKNOWN)
    if bad.any():
        raise InvalidInputError(f"risk image holds level {int(risk[bad][0])}; levels are 0..{MAX_LEVEL}, or {UNKNOWN} for no ground")


class RiskMemory:
    """Ground-fixed, bounded, max-accumulating risk map whose unseen hazards expire."""

    def __init__(self, config: MemoryConfig, centre_ne: tuple[float, float] = (0.0, 0.0)) -> None:
        self.resolution_m = config.resolution_m
        self.size_cells = config.size_cells
        self.hold_s = config.hold_s
        self._cells = np.zeros((self.size_cells, self.size_cells), np.uint8)
        # When each cell's level was last seen, at that level or above; kept only for expiry.
        self._seen_t = np.full((self.size_cells, self.size_cells), -np.inf, np.float32) if self.hold_s > 0 else None
        self.grid = self._grid_centred_on(centre_ne)

    def _grid_centred_on(self, centre_ne: tuple[float, float]) -> GroundGrid:
        half = (self.size_cells - 1) / 2.0 * self.resolution_m
        return GroundGrid(centre_ne[0] + half, centre_ne[1] - half, self.resolution_m)

    def reset(self, centre_ne: tuple[float, float] = (0.0, 0.0)) -> None:
        """Forget everything (the emergency begins, t = 0) and centre the window."""
        self._cells.fill(0)
        if self._seen_t is not None:
            self._seen_t.fill(-np.inf)
        self.grid = self._grid_centred_on(centre_ne)

    @property
    def cells(self) -> np.ndarray:
        """Read-only encoded grid (0 unknown, level+1 otherwise)."""
        view = self._cells.view()
        view.flags.writeable = False
        return view

    def coverage_m2(self, high_level: int) -> tuple[float, float]:
        """Ground seen so far, and the part of it at `high_level` or above, in square metres."""
        cell = self.resolution_m**2
        return float(np.count_nonzero(self._cells)) * cell, float(np.count_nonzero(self._cells > high_level)) * cell

    def level_at(self, ne: tuple[float, float]) -> int:
        """The remembered level at a ground point, or UNKNOWN."""
        col, row = np.rint(self.grid.to_cell(np.asarray(ne, dtype=float))).astype(int)
        if not (0 <= row < self.size_cells and 0 <= col < self.size_cells):
            return UNKNOWN
        value = int(self._cells[row, col])
        return UNKNOWN if value == 0 else value - 1

    def _scroll(self, centre_ne: np.ndarray) -> None:
        target = self._grid_centred_on((float(centre_ne[0]), float(centre_ne[1])))
        shift_col = round((target.east0_m - self.grid.east0_m) / self.resolution_m)
        shift_row = round((self.grid.north0_m - target.north0_m) / self.resolution_m)
        n = self.size_cells
        src_r0, src_c0 = max(0, shift_row), max(0, shift_col)
        dst_r0, dst_c0 = max(0, -shift_row), max(0, -shift_col)
        rows, cols = n - abs(shift_row), n - abs(shift_col)

        def shifted(layer: np.ndarray, empty: float) -> np.ndarray:
            moved = np.full_like(layer, empty)
            if rows > 0 and cols > 0:
                moved[dst_r0 : dst_r0 + rows, dst_c0 : dst_c0 + cols] = layer[src_r0 : src_r0 + rows, src_c0 : src_c0 + cols]
            return moved

        self._cells = shifted(self._cells, 0)
        if self._seen_t is not None:
            self._seen_t = shifted(self._seen_t, -np.inf)
        # Whole-cell shift keeps old and new cells on the same lattice.
        self.grid = GroundGrid(
            self.grid.north0_m - shift_row * self.resolution_m,
            self.grid.east0_m + shift_col * self.resolution_m,
            self.resolution_m,
        )

    def update(self, camera: CameraModel, pose: Pose, risk: np.ndarray, t: float) -> MemoryUpdate:
        """Fold one risk image (uint8 levels 0..4, or UNKNOWN where no ground was seen; the
        camera's size) seen from `pose` at time `t` (seconds, any one clock) in."""
        if not isinstance(pose, Pose):
            raise InvalidInputError(f"pose must be a Pose, got {type(pose).__name__}")
        pose.check()
        check_risk_image(camera, risk)
        if pose.altitude_m <= 0:
            return MemoryUpdate(False, "camera at or below the ground")
        footprint = camera.footprint(pose)
        if not np.isfinite(footprint).all():
            return MemoryUpdate(False, "view reaches the horizon")

        corners = self.grid.to_cell(footprint)
        lo, hi = np.floor(corners.min(axis=0)).astype(int), np.ceil(corners.max(axis=0)).astype(int)
        scrolled = False
        if (lo < 0).any() or (hi >= self.size_cells).any():
            self._scroll(footprint.mean(axis=0))
            scrolled = True
            corners = self.grid.to_cell(footprint)
            lo, hi = np.floor(corners.min(axis=0)).astype(int), np.ceil(corners.max(axis=0)).astype(int)
        clipped = bool((lo < 0).any() or (hi >= self.size_cells).any())
        c0, r0 = np.maximum(lo, 0)
        c1, r1 = np.minimum(hi, self.size_cells - 1)

        # Nearest-neighbour sampling would skip hazards between samples when the image is finer
        # than the grid; a max filter the size of one cell first makes it a max-pool.
        cell_in_px = self.resolution_m / camera.gsd_m(pose.altitude_m)
        encoded = cv2.LUT(risk, _ENCODE)
        if cell_in_px >= 1.5:
            k = math.ceil(cell_in_px)
            encoded = cv2.dilate(encoded, cv2.getStructuringElement(cv2.MORPH_RECT, (k, k)))

        dst_to_src = camera.ground_to_image_homography(pose) @ self.grid.ground_from_cell() @ _translation(c0, r0)
        size = (int(c1 - c0 + 1), int(r1 - r0 + 1))
        warped = cv2.warpPerspective(
            encoded, dst_to_src, size, flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_CONSTANT, borderValue=0
        )
        window = self._cells[r0 : r1 + 1, c0 : c1 + 1]
        if self._seen_t is None:
            np.maximum(window, warped, out=window)
        else:
            seen_t = self._seen_t[r0 : r1 + 1, c0 : c1 + 1]
            replace = ((warped >= window) | (seen_t < t - self.hold_s)) & (warped > 0)
            np.copyto(window, warped, where=replace)
            seen_t[replace] = t
        return MemoryUpdate(True, "", size[0] * size[1], scrolled, clipped)

    def raise_points(self, ne: np.ndarray, level: int, radius_m: float, t: float) -> int:
        """Raise the ground within `radius_m` of each point (n, 2) to at least `level`, as if
        seen at time `t`; points outside the window are left out. The risk images the memory
        folds in are placed on the ground plane, which puts what stands up where its pixels'
        rays meet the ground, not where it stands: these points say where it stands. Returns
        how many cells were raised."""
        if not len(ne):
            return 0
        cells = np.rint(self.grid.to_cell(np.asarray(ne, dtype=float))).astype(int)
        r = math.ceil(radius_m / self.resolution_m)
        lo, hi = np.maximum(cells.min(axis=0) - r, 0), np.minimum(cells.max(axis=0) + r, self.size_cells - 1)
        if (lo > hi).any():
            return 0
        (c0, r0), (c1, r1) = lo, hi
        inside = (cells[:, 0] >= c0) & (cells[:, 0] <= c1) & (cells[:, 1] >= r0) & (cells[:, 1] <= r1)
        mark = np.zeros((r1 - r0 + 1, c1 - c0 + 1), np.uint8)
        mark[cells[inside, 1] - r0, cells[inside, 0] - c0] = 1
        if r > 0:
            offsets = np.arange(-r, r + 1)
            disc = (offsets[:, None] ** 2 + offsets[None, :] ** 2 <= (radius_m / self.resolution_m) ** 2).astype(np.uint8)
            mark = cv2.dilate(mark, disc)
        window = self._cells[r0 : r1 + 1, c0 : c1 + 1]
        # A cell's time is when its own level was last seen: one already above `level` keeps its.
        seen = (mark > 0) & (window <= level + 1)
        raise_to = seen & (window < level + 1)
        window[raise_to] = level + 1
        if self._seen_t is not None:
            self._seen_t[r0 : r1 + 1, c0 : c1 + 1][seen] = t
        return int(raise_to.sum())

    def encoded_view(self, camera: CameraModel, pose: Pose) -> np.ndarray:
        """The memory as `camera` at `pose` would see it, encoded (0 unknown, level+1)."""
        return render_from_ground(self._cells, self.grid, camera, pose)

    def local_view(self, camera: CameraModel, pose: Pose, unknown_as: int = UNKNOWN) -> np.ndarray:
        """R_local: remembered levels in the view; never-seen ground reads `unknown_as`."""
        return cv2.LUT(self.encoded_view(camera, pose), _decode(unknown_as))
