"""The height cue, as flight runs it: frames and poses in, a height map and its risk out.

It keeps the last `history_s` of frames (grey, at the working size) with the poses they were
seen from, and estimates each new frame's heights against the latest kept frame at least
`min_baseline_m` away (else the farthest one kept): the longer the baseline, the more parallax a
height makes, and the more of the frame gets a confident height. Then `height_risk` raises to
high risk what stands `elevated_m` above the fitted ground, and the steps and slopes no vehicle
stands on; an unknown height leaves the network's risk as it was.

Pure: the time is an input, and nothing is read or written (DESIGN.md). It imports the
foundations and perception only.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import cv2
import numpy as np

from riskland.config import HeightConfig
from riskland.geometry import CameraModel, Pose
from riskland.perception.depth_heights import StereoDepthModel, fuse_estimates, heights_from_depth
from riskland.perception.parallax import HeightEstimate, ParallaxEstimator, ParallaxParams, PinholeView
from riskland.risk.memory import UNKNOWN
from riskland.risk.surface import HeightSummary, SurfaceSample


@dataclass(frozen=True)
class HeightReading:
    """One frame through the height cue: the network's risk with what stands up raised, the
    heights, and the surface they saw (None where they knew nothing)."""

    risk: np.ndarray
    estimate: HeightEstimate
    surface: SurfaceSample | None


@dataclass(frozen=True)
class _Kept:
    t: float
    image: np.ndarray
    view: PinholeView


def pinhole_view(camera: CameraModel, pose: Pose) -> PinholeView:
    """The pinhole view of riskland's camera at a pose (NED, the ground plane z = 0)."""
    return PinholeView.from_ned(camera.K, camera.rotation_world_from_camera(pose), pose.north_m, pose.east_m, pose.down_m)


class HeightCue:
    def __init__(self, config: HeightConfig, camera: CameraModel) -> None:
        self.config = config
        self.camera = camera
        self.estimator = ParallaxEstimator(
            ParallaxParams(
                work_width_px=config.work_width_px, flow_sigma_px=config.flow_sigma_px, max_sigma_m=config.max_sigma_m,
                max_ground_offset_m=config.max_ground_offset_m, sweep_heights_m=config.sweep_heights_m, solve_stride=config.solve_stride_px,
            )
        )
        scale = min(1.0, config.work_width_px / camera.width_px)
        self._size = (max(8, round(camera.width_px * scale)), max(8, round(camera.height_px * scale)))
        self._kept: deque[_Kept] = deque()
        self._frames = 0
        self.depth_model = StereoDepthModel(config.depth_baseline_m, max_range_m=config.depth_range_m)

    def update(self, image: np.ndarray, pose: Pose, t: float) -> HeightEstimate:
        """This frame's heights (unknown while no earlier frame is kept, and on the frames between
        every `every_frames`-th); the frame is kept."""
        grey = cv2.resize(cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image, self._size, interpolation=cv2.INTER_AREA)
        view = pinhole_view(self.camera, pose).scaled(self._size[0] / image.shape[1], self._size[1] / image.shape[0])
        while self._kept and (t - self._kept[0].t > self.config.history_s or self._kept[0].t >= t):
            self._kept.popleft()
        earlier = self._earlier(view)
        self._kept.append(_Kept(t, grey, view))
        if earlier is None:
            return HeightEstimate.unknown(image.shape[:2])
        self._frames += 1
        if (self._frames - 1) % self.config.every_frames:
            return HeightEstimate.unknown(image.shape[:2])
        estimate = self.estimator.estimate(grey, view, earlier.image, earlier.view)
        if estimate.height_m.shape != image.shape[:2]:
            size = (image.shape[1], image.shape[0])
            estimate = HeightEstimate(
                cv2.resize(estimate.height_m, size, interpolation=cv2.INTER_NEAREST), cv2.resize(estimate.sigma_m, size, interpolation=cv2.INTER_NEAREST),
                estimate.baseline_m, estimate.ground_offset_m,
            )
        return estimate

    def read(self, risk: np.ndarray, image: np.ndarray, pose: Pose, t: float, high_level: int, depth_m: np.ndarray | None = None) -> HeightReading:
        """This frame's heights (from its parallax, its depth frame, or the more certain of both,
        as `source` says), the network's risk with what stands up raised to `high_level`, and the
        surface the heights saw, with what stands up marked on it."""
        source = self.config.source
        estimate = self.update(image, pose, t) if source != "depth" else HeightEstimate.unknown(image.shape[:2])
        if source != "motion" and depth_m is not None:
            estimate = fuse_estimates(estimate, heights_from_depth(depth_m, self.camera, pose, self.depth_model))
        stands = what_stands(estimate, self.config, self.camera.gsd_m(max(pose.altitude_m, 1.0)))
        if stands is None:
            return HeightReading(risk, estimate, None)
        surface = surface_sample(estimate, self.camera, pose, t, stands, self.config.surface_radius_m)
        return HeightReading(_raised(risk, stands, high_level), estimate, surface)

    def _earlier(self, view: PinholeView) -> _Kept | None:
        if not self._kept:
            return None
        baselines = [float(np.linalg.norm(k.view.centre_m - view.centre_m)) for k in self._kept]
        far_enough = [i for i, b in enumerate(baselines) if b >= self.config.min_baseline_m]
        return self._kept[far_enough[-1] if far_enough else int(np.argmax(baselines))]


_SURFACE_MIN_STRIDE_PX = 4  # at most 160 × 90 points from a 640 × 360 frame


def surface_sample(estimate: HeightEstimate, camera: CameraModel, pose: Pose, t: float, stands: np.ndarray, radius_m: float) -> SurfaceSample:
    """The known heights as ground points of the surface (height above the datum: the estimate's
    fitted ground plus the height over it), placed where each pixel's ray meets that surface: a
    roof seen off to the side stands nearer the point below the camera than the ground its pixel
    would show. Each point is marked where `stands` (what the fusion raised) holds. Pixels are
    taken about `radius_m`/2 apart on the ground, so that a disc of that radius holds several
    wherever the frame was seen."""
    height = estimate.height_m
    known = np.isfinite(height)
    gsd = camera.gsd_m(max(pose.altitude_m, 1e-3))
    stride = max(_SURFACE_MIN_STRIDE_PX, round(0.5 * radius_m / gsd))
    rows, cols = np.nonzero(known[::stride, ::stride])
    rows, cols = rows * stride, cols * stride
    surface = height[rows, cols] + np.float32(estimate.ground_offset_m)
    # Each pixel's ray in NED, per metre along the optical axis.
    rays = np.stack([(cols - camera.cx) / camera.fx, (rows - camera.cy) / camera.fy, np.ones(len(rows))], axis=1) @ camera.rotation_world_from_camera(pose).T
    with np.errstate(divide="ignore", invalid="ignore"):
        along = (pose.altitude_m - surface) / rays[:, 2]  # where the ray meets the surface
    points = np.stack([pose.north_m + along * rays[:, 0], pose.east_m + along * rays[:, 1], surface], axis=1)
    keep = np.isfinite(points).all(axis=1) & (along > 0)
    summary = HeightSummary(
        known_share=float(known.mean()), standing_share=float(stands[known].mean()) if known.any() else 0.0,
        baseline_m=float(estimate.baseline_m), ground_offset_m=float(estimate.ground_offset_m),
    )
    # Points stand `stride` pixels apart at the altitude's scale: as far apart on the ground below.
    return SurfaceSample(t, points[keep].astype(np.float32), stands[rows, cols][keep], stride * gsd, summary)


_RULE_WIDTH_PX = 320  # the step and width rules run at this width, with kernels of at most _MAX_KERNEL_PX
_MAX_KERNEL_PX = 15


def _kernel_px(metres: float, gsd_m: float) -> int:
    return int(min(max(round(metres / max(gsd_m, 1e-6)), 1), _MAX_KERNEL_PX))


def height_risk(risk: np.ndarray, estimate: HeightEstimate, config: HeightConfig, high_level: int, gsd_m: float) -> np.ndarray:
    """The network's risk with what stands up, and the steps, raised to at least `high_level`.
    Unknown heights and pixels with no ground (UNKNOWN) are left as they were."""
    stands = what_stands(estimate, config, gsd_m)
    return risk if stands is None else _raised(risk, stands, high_level)


def _raised(risk: np.ndarray, stands: np.ndarray, high_level: int) -> np.ndarray:
    raise_to = stands & (risk != UNKNOWN) & (risk < high_level)
    if not raise_to.any():
        return risk
    out = risk.copy()
    out[raise_to] = high_level
    return out


def what_stands(estimate: HeightEstimate, config: HeightConfig, gsd_m: float) -> np.ndarray | None:
    """Per pixel, whether it stands `elevated_m` above the fitted ground or is a step no vehicle
    stands on, and is part of something `min_width_m` wide; None where no height is known."""
    full = estimate.height_m
    if not np.isfinite(full).any():
        return None
    # At a fixed working size and with bounded kernels: low down a metre is hundreds of pixels.
    scale = min(1.0, _RULE_WIDTH_PX / full.shape[1])
    height = cv2.resize(full, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST) if scale < 1.0 else full
    sigma = cv2.resize(estimate.sigma_m, (height.shape[1], height.shape[0]), interpolation=cv2.INTER_NEAREST) if scale < 1.0 else estimate.sigma_m
    gsd_m /= scale
    known = np.isfinite(height)
    # Smoothed over what is known alone (a normalised convolution): lone pixels of noise, a
    # stereo pair's or the flow's, make no step, and unknown neighbours pull nothing to zero.
    weight = cv2.GaussianBlur(known.astype(np.float32), (5, 5), 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        height = np.where(known, cv2.GaussianBlur(np.where(known, height, 0.0).astype(np.float32), (5, 5), 0) / weight, np.nan).astype(np.float32)
    k = _kernel_px(config.step_window_m, gsd_m) | 1
    kernel = np.ones((k, k), np.uint8)
    top = cv2.dilate(np.where(known, height, -np.inf).astype(np.float32), kernel)
    bottom = cv2.erode(np.where(known, height, np.inf).astype(np.float32), kernel)
    # A step must stand out of the noise too: a stereo pair's σ grows as the square of the depth.
    noise = cv2.dilate(np.where(known, sigma, 0.0).astype(np.float32), kernel)
    with np.errstate(invalid="ignore", over="ignore"):
        stands = (known & ((height >= config.elevated_m) | (top - bottom > config.step_m + config.step_noise_sigmas * noise))).astype(np.uint8)
    if config.min_width_m > 0:
        # The memory keeps the maximum of every frame, so a speck of wrong flow, a few per cent
        # of a frame, would pile up into a map with no ground left: what stands must be wide.
        w = _kernel_px(config.min_width_m, gsd_m)
        stands = cv2.morphologyEx(stands, cv2.MORPH_OPEN, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (w, w)))
    if scale < 1.0:
        stands = cv2.resize(stands, (full.shape[1], full.shape[0]), interpolation=cv2.INTER_NEAREST)
    return stands.astype(bool)
