"""Where each camera ray first meets a height field: the 2.5D scene camera's ray caster.

A ray crosses the horizontal plane at height h at ground point p(h) = p₀ + h·g, affine in h;
and what a camera at altitude z sees of that plane is what it would see of the ground from
z − h: one homography per plane. So the caster sweeps planes from the top of what is in view
down to the ground, every `step_m`, warping the height raster through each plane's homography:
the first plane at which the raster stands at or above the plane is where the ray has entered
the relief. Above a flat roof that plane's sample is the roof's own height, which places the hit
exactly on the roof; a ray that enters through a wall (its sample stands higher than one step
above the plane, or the roof it points at is not there) takes the wall's plane, so it shows the
building at its edge. Domes are placed within a step and one fixed-point pass refines them.

The sweep runs at `sweep_scale` of the camera's size, and only over the planes the view can
reach (the highest height under the view's footprint, from a coarse max map made once).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from riskland.geometry import CameraModel, GroundGrid, Pose, ray_down

_TILE_PX = 32  # the coarse max map's tile: bounds which planes a view must sweep


@dataclass(frozen=True)
class RayHits:
    """Per pixel: where to read the scene raster (its cell column and row) and the height of
    the surface seen there (metres)."""

    map_col: np.ndarray
    map_row: np.ndarray
    height_m: np.ndarray


class Relief:
    def __init__(self, heights_m: np.ndarray, grid: GroundGrid, step_m: float = 1.0, sweep_scale: float = 0.5) -> None:
        self.heights = np.ascontiguousarray(heights_m, np.float32)
        self.grid = grid
        self.step_m = step_m
        self.sweep_scale = sweep_scale
        h, w = self.heights.shape
        pad = np.zeros((-(-h // _TILE_PX) * _TILE_PX, -(-w // _TILE_PX) * _TILE_PX), np.float32)
        pad[:h, :w] = self.heights
        self._tile_max = pad.reshape(pad.shape[0] // _TILE_PX, _TILE_PX, -1, _TILE_PX).max(axis=(1, 3))
        self._pixels: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}

    def _cells_from_pixels(self, camera: CameraModel, pose: Pose, height_m: float) -> np.ndarray:
        """3×3 taking image pixels to raster cells on the plane at `height_m`."""
        lifted = Pose(pose.north_m, pose.east_m, pose.down_m + height_m, pose.roll_rad, pose.pitch_rad, pose.yaw_rad)
        return self.grid.cell_from_ground() @ np.linalg.inv(camera.ground_to_image_homography(lifted))

    def _pixel_grid(self, camera: CameraModel) -> tuple[np.ndarray, np.ndarray]:
        key = (camera.width_px, camera.height_px)
        if key not in self._pixels:
            u, v = np.meshgrid(np.arange(camera.width_px, dtype=np.float32), np.arange(camera.height_px, dtype=np.float32))
            self._pixels[key] = (u, v)
        return self._pixels[key]

    def _top_in_view(self, corners: np.ndarray) -> float:
        """The highest height under the cells `corners` (n, 2) span."""
        ty, tx = self._tile_max.shape
        c0, r0 = np.floor(np.nanmin(corners, axis=0) / _TILE_PX).astype(int)
        c1, r1 = np.floor(np.nanmax(corners, axis=0) / _TILE_PX).astype(int)
        c0, c1, r0, r1 = max(c0, 0), min(c1, tx - 1), max(r0, 0), min(r1, ty - 1)
        if c0 > c1 or r0 > r1:
            return 0.0
        return float(self._tile_max[r0 : r1 + 1, c0 : c1 + 1].max())

    def cast(self, camera: CameraModel, pose: Pose) -> RayHits | None:
        """The rays' hits, or None when nothing in view stands above the ground (the flat
        homography is then exact)."""
        if not np.isfinite(camera.footprint(pose)).all():
            return None  # a view of the horizon: the flat path gives it no ground at all
        corners_px = camera.corners_px()
        ground = self._cells_from_pixels(camera, pose, 0.0)
        reach = []
        for h in (0.0, float(self._tile_max.max())):
            H = self._cells_from_pixels(camera, pose, min(h, pose.altitude_m - 0.5))
            c = np.c_[corners_px, np.ones(4)] @ H.T
            reach.append(c[:, :2] / c[:, 2:3])
        top = min(self._top_in_view(np.concatenate(reach)), pose.altitude_m - 0.5)
        if top <= 0.0:
            return None
        levels = np.arange(np.floor(top / self.step_m), 0, -1) * self.step_m

        # The sweep, coarse: the first plane (from the top) each ray enters the relief at.
        small = camera.scaled(self.sweep_scale)
        first = np.zeros((small.height_px, small.width_px), np.float32)
        for level in levels:
            H = self._cells_from_pixels(small, pose, float(level))
            sample = cv2.warpPerspective(self.heights, H, (small.width_px, small.height_px), flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_REFLECT)
            np.copyto(first, np.float32(level), where=(first == 0) & (sample >= level))
        level = cv2.resize(first, (camera.width_px, camera.height_px), interpolation=cv2.INTER_NEAREST)

        # Per pixel at full size: p(h) = p₀ + h·g in raster cells.
        u, v = self._pixel_grid(camera)
        p0 = _apply(ground, u, v)
        p1 = _apply(self._cells_from_pixels(camera, pose, 1.0), u, v)
        g = (p1[0] - p0[0], p1[1] - p0[1])

        def at(h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            return p0[0] + h * g[0], p0[1] + h * g[1]

        def sample(h: np.ndarray) -> np.ndarray:
            return cv2.remap(self.heights, *at(h), cv2.INTER_NEAREST, borderMode=cv2.BORDER_REFLECT)

        entered = sample(level)
        # Over a roof the sample is the roof's height; one pass moves a dome's hit onto it.
        height = np.where(entered <= level + self.step_m, entered, level)
        height = np.where(level > 0, np.clip(sample(height), level, level + self.step_m), height)
        # A ray whose point at that height is off the relief came in through a wall.
        height = np.where(sample(height) < height - 0.05, level, height).astype(np.float32)
        return RayHits(*at(height), height)


def _apply(H: np.ndarray, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    H = H.astype(np.float32)
    x, y, z = (H[i, 0] * u + H[i, 1] * v + H[i, 2] for i in range(3))
    return x / z, y / z


def ray_depth_m(camera: CameraModel, pose: Pose, height_m: np.ndarray | float) -> np.ndarray:
    """Depth along the optical axis (what a depth camera reports) of the surface at `height_m`
    seen at each pixel; inf where the ray never comes down to it."""
    down = ray_down(camera, pose)
    down[down < 1e-6] = 0.0
    with np.errstate(divide="ignore"):
        return (np.float32(pose.altitude_m) - height_m) / down
