"""Camera model and the geometry between image pixels and the ground plane.

Frames (see DESIGN.md): the world is local NED (x north, y east, z down) and the ground is the
plane z = 0. The body is FRD, rotated from the world by yaw, then pitch, then roll (ZYX). The
camera frame is OpenCV's (x right, y down, z along the optical axis); it looks along body-down
with the top of the image towards body-forward, so a nadir view at yaw 0 has north up and
east right, like a scene image.

Ground points are written (north_m, east_m). Pixel (u, v) has u to the right, v downwards and
integer values at pixel centres (OpenCV's convention), so the image centre is ((W-1)/2, (H-1)/2).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from riskland.config import CameraConfig
from riskland.errors import InvalidInputError

# Columns: the camera's x, y, z axes written in the body frame (x_c = right, y_c = -forward).
_CAMERA_IN_BODY = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
# Rays closer to the horizon than this (cosine of the angle to straight down) do not meet the
# ground at a usable distance.
_MIN_RAY_DOWN = 1e-6


@dataclass(frozen=True)
class PoseValues:
    """Position in local NED (metres) and ZYX Euler attitude (radians), not yet checked."""

    north_m: float
    east_m: float
    down_m: float
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    yaw_rad: float = 0.0

    def non_finite_field(self) -> str | None:
        """The first pose field that is not a finite number, or None."""
        for f in dataclasses.fields(PoseValues):
            value = getattr(self, f.name)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                return f.name
        return None


@dataclass(frozen=True)
class Pose(PoseValues):
    """A vehicle pose the core can use: it refuses NaN and inf."""

    def __post_init__(self) -> None:
        self.check()

    def check(self) -> None:
        """Raise InvalidInputError naming the first field that is not a finite number."""
        name = self.non_finite_field()
        if name is not None:
            raise InvalidInputError(f"pose.{name} must be a finite number, got {getattr(self, name)!r}")

    @property
    def altitude_m(self) -> float:
        """Height above the ground plane z = 0."""
        return -self.down_m

    @property
    def ground_xy(self) -> np.ndarray:
        """The point on the ground straight below the vehicle, (north_m, east_m)."""
        return np.array([self.north_m, self.east_m])

    @classmethod
    def at(cls, north_m: float, east_m: float, altitude_m: float, yaw_rad: float = 0.0) -> "Pose":
        """A level pose at an altitude, the usual way tests and tools place the vehicle."""
        return cls(north_m, east_m, -altitude_m, 0.0, 0.0, yaw_rad)


@dataclass(frozen=True)
class CameraModel:
    """A pinhole camera with square pixels, given by resolution and horizontal field of view."""

    width_px: int = 640
    height_px: int = 360
    hfov_deg: float = 82.1
    gimballed: bool = False

    @classmethod
    def from_config(cls, config: CameraConfig) -> "CameraModel":
        return cls(config.width_px, config.height_px, config.hfov_deg, config.mount == "gimbal")

    @property
    def fx(self) -> float:
        return (self.width_px / 2.0) / math.tan(math.radians(self.hfov_deg) / 2.0)

    @property
    def fy(self) -> float:
        return self.fx

    @property
    def cx(self) -> float:
        return (self.width_px - 1) / 2.0

    @property
    def cy(self) -> float:
        return (self.height_px - 1) / 2.0

    @property
    def centre_px(self) -> np.ndarray:
        return np.array([self.cx, self.cy])

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def gsd_m(self, altitude_m: float) -> float:
        """Ground sampling distance (metres per pixel) of a nadir view at an altitude."""
        return altitude_m / self.fx

    def scaled(self, scale: float) -> "CameraModel":
        """The same camera at another resolution (same field of view), e.g. a working size."""
        return CameraModel(
            max(1, round(self.width_px * scale)),
            max(1, round(self.height_px * scale)),
            self.hfov_deg,
            self.gimballed,
        )

    def rotation_world_from_camera(self, pose: Pose) -> np.ndarray:
        """R such that a direction in the camera frame, R @ d, is written in NED."""
        if self.gimballed:
            body = rotation_z(pose.yaw_rad)
        else:
            body = rotation_world_from_body(pose.roll_rad, pose.pitch_rad, pose.yaw_rad)
        return body @ _CAMERA_IN_BODY

    def ground_to_image_homography(self, pose: Pose) -> np.ndarray:
        """H mapping (north_m, east_m, 1) on the ground to homogeneous image pixels."""
        r_cw = self.rotation_world_from_camera(pose).T
        centre = np.array([pose.north_m, pose.east_m, pose.down_m])
        return self.K @ np.column_stack([r_cw[:, 0], r_cw[:, 1], -r_cw @ centre])

    def image_to_ground(self, pose: Pose, uv: np.ndarray) -> np.ndarray:
        """Ground points (north_m, east_m) seen at pixels uv (shape (..., 2)).

        Pixels whose ray does not go down to the ground (at or above the horizon) give NaN.
        """
        uv = np.asarray(uv, dtype=float)
        rays_cam = np.stack(
            [(uv[..., 0] - self.cx) / self.fx, (uv[..., 1] - self.cy) / self.fy, np.ones(uv.shape[:-1])],
            axis=-1,
        )
        rays = rays_cam @ self.rotation_world_from_camera(pose).T
        down = rays[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            scale = np.where(down > _MIN_RAY_DOWN * np.linalg.norm(rays, axis=-1), -pose.down_m / down, np.nan)
        return np.stack([pose.north_m + scale * rays[..., 0], pose.east_m + scale * rays[..., 1]], axis=-1)

    def ground_to_image(self, pose: Pose, ne: np.ndarray) -> np.ndarray:
        """Pixels (u, v) where ground points ne (shape (..., 2)) appear; NaN behind the camera."""
        ne = np.asarray(ne, dtype=float)
        points = np.concatenate([ne, np.ones(ne.shape[:-1] + (1,))], axis=-1)
        projected = points @ self.ground_to_image_homography(pose).T
        depth = projected[..., 2:3]
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(depth > 0, projected[..., :2] / depth, np.nan)

    def corners_px(self) -> np.ndarray:
        """The outer corners of the image (pixel edges, not centres), clockwise from top-left."""
        w, h = self.width_px - 0.5, self.height_px - 0.5
        return np.array([[-0.5, -0.5], [w, -0.5], [w, h], [-0.5, h]])

    def footprint(self, pose: Pose) -> np.ndarray:
        """The ground quadrilateral the image covers, (4, 2) in (north_m, east_m); NaN rows
        where a corner looks at or above the horizon."""
        return self.image_to_ground(pose, self.corners_px())


@lru_cache(maxsize=8)
def _normalised_pixels(camera: CameraModel) -> tuple[np.ndarray, np.ndarray]:
    """(x/z, y/z) of each pixel's ray in the camera frame, float32."""
    u, v = np.meshgrid(np.arange(camera.width_px, dtype=np.float32), np.arange(camera.height_px, dtype=np.float32))
    return (u - np.float32(camera.cx)) / np.float32(camera.fx), (v - np.float32(camera.cy)) / np.float32(camera.fy)


def ray_down(camera: CameraModel, pose: Pose) -> np.ndarray:
    """Per pixel, how far down (in the world) its ray goes per metre along the optical axis: a
    point at depth Z there lies Z·ray_down below the camera."""
    r = camera.rotation_world_from_camera(pose)[2].astype(np.float32)
    xn, yn = _normalised_pixels(camera)
    return r[0] * xn + r[1] * yn + r[2]


def rotation_z(yaw_rad: float) -> np.ndarray:
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rotation_world_from_body(roll_rad: float, pitch_rad: float, yaw_rad: float) -> np.ndarray:
    """ZYX (yaw, pitch, roll) rotation from FRD body to NED."""
    cr, sr = math.cos(roll_rad), math.sin(roll_rad)
    cp, sp = math.cos(pitch_rad), math.sin(pitch_rad)
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return rotation_z(yaw_rad) @ ry @ rx


def ned_to_heading(delta_ne: np.ndarray, yaw_rad: float) -> np.ndarray:
    """A horizontal NED vector written as (forward, right) along a heading."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    n, e = float(delta_ne[0]), float(delta_ne[1])
    return np.array([c * n + s * e, -s * n + c * e])


@dataclass(frozen=True)
class GroundGrid:
    """A north-up raster on the ground: cell (col, row) centre at
    (north0 - row·res, east0 + col·res). Used by the risk memory and by scenes."""

    north0_m: float
    east0_m: float
    resolution_m: float

    def cell_from_ground(self) -> np.ndarray:
        """Affine 3×3 taking (north_m, east_m, 1) to (col, row, 1)."""
        r = self.resolution_m
        return np.array([[0.0, 1.0 / r, -self.east0_m / r], [-1.0 / r, 0.0, self.north0_m / r], [0.0, 0.0, 1.0]])

    def ground_from_cell(self) -> np.ndarray:
        r = self.resolution_m
        return np.array([[0.0, -r, self.north0_m], [r, 0.0, self.east0_m], [0.0, 0.0, 1.0]])

    def to_cell(self, ne: np.ndarray) -> np.ndarray:
        ne = np.asarray(ne, dtype=float)
        return np.stack(
            [(ne[..., 1] - self.east0_m) / self.resolution_m, (self.north0_m - ne[..., 0]) / self.resolution_m], axis=-1
        )

    def to_ground(self, cr: np.ndarray) -> np.ndarray:
        cr = np.asarray(cr, dtype=float)
        return np.stack(
            [self.north0_m - cr[..., 1] * self.resolution_m, self.east0_m + cr[..., 0] * self.resolution_m], axis=-1
        )


def render_from_ground(
    raster: np.ndarray,
    grid: GroundGrid,
    camera: CameraModel,
    pose: Pose,
    *,
    interpolation: int = cv2.INTER_NEAREST,
    border_value: float | tuple[float, ...] = 0,
    border_mode: int = cv2.BORDER_CONSTANT,
) -> np.ndarray:
    """What `camera` at `pose` sees of a north-up ground raster laid out by `grid`.

    Ground outside the raster reads `border_value`, or with another OpenCV `border_mode` (such as
    cv2.BORDER_REFLECT) the raster extended that way. A view that reaches the horizon reads
    `border_value` everywhere: its sky part has no ground, and the homography would fold
    ground from behind the camera into it.
    """
    shape = (camera.height_px, camera.width_px) + raster.shape[2:]
    if not np.isfinite(camera.footprint(pose)).all():
        return np.full(shape, border_value, raster.dtype)
    dst_to_src = grid.cell_from_ground() @ np.linalg.inv(camera.ground_to_image_homography(pose))
    return cv2.warpPerspective(
        raster,
        dst_to_src,
        (camera.width_px, camera.height_px),
        flags=interpolation | cv2.WARP_INVERSE_MAP,
        borderMode=border_mode,
        borderValue=border_value,
    )
