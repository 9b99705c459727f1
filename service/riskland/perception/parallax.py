"""Height above the ground from two frames of one moving camera: plane plus parallax.

The ground plane z = g (world frame, z up) maps each pixel x of the current frame to where the
earlier frame saw the same ground point, through the homography

    H_g = K₁ R₁ᵀ ((C₂ − C₁) e_zᵀ + (g − C₂,z) I) R₂ K₂⁻¹

(camera i has intrinsics Kᵢ, rotation Rᵢ taking camera vectors into the world, centre Cᵢ). A
point h above the plane shows at the homogeneous pixel A + h·B of the earlier frame, with
A = H_g x and B = K₁ R₁ᵀ R₂ K₂⁻¹ x: the plane's prediction plus a parallax along the epipolar
line, linear in h. The earlier frame is warped through H_g onto the current one, so that what
lies on the plane stands still; a dense flow (OpenCV's DIS) then measures the residual motion r,
which is parallax and noise alone, and small. The earlier pixel is m = H_g (x + r), and h solves
m (A_z + h B_z) = A_xy + h B_xy in the least-squares sense: with v = m B_z − B_xy and
w = A_xy − m A_z, h = v·w / v·v. |v| / |A_z + h B_z| is the parallax in pixels per metre of
height: the flow's noise over it is the height's standard deviation, and where it is too large
(a short baseline; the centre of a pure descent, which has none) the height is unknown (NaN).
Flow that leaves the epipolar line, or that its backward twin does not undo, is unknown too.

The ground under the camera is rarely the plane the poses assume (a barometer's datum, a slope),
so a plane in the image is fitted to the lowest large surface the estimate sees, and the
heights are given above it, the fit bounded by `max_ground_offset_m`.

Pure: two images, two poses, the parameters; no clock and no I/O. Perception (DESIGN.md): it
imports the foundations only.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

_NED_TO_ENU = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


@dataclass(frozen=True)
class PinholeView:
    """Where a frame was taken from: intrinsics at the frame's size, the rotation taking
    camera vectors (x right, y down, z along the optical axis) into a world frame whose z is up,
    and the camera's centre in that frame (metres, z above the ground plane z = 0)."""

    K: np.ndarray
    R_world_from_camera: np.ndarray
    centre_m: np.ndarray

    @classmethod
    def from_ned(cls, K: np.ndarray, R_ned_from_camera: np.ndarray, north_m: float, east_m: float, down_m: float) -> "PinholeView":
        """The same view from riskland's NED conventions (DESIGN.md)."""
        return cls(np.asarray(K, float), _NED_TO_ENU @ R_ned_from_camera, np.array([east_m, north_m, -down_m], float))

    def scaled(self, sx: float, sy: float) -> "PinholeView":
        """The view of the same frame resized by (sx, sy), pixel centres kept aligned."""
        S = np.array([[sx, 0.0, 0.5 * sx - 0.5], [0.0, sy, 0.5 * sy - 0.5], [0.0, 0.0, 1.0]])
        return PinholeView(S @ self.K, self.R_world_from_camera, self.centre_m)


BELOW_CAMERA_SHARE = 0.2
"""A height is of a point at least this share of the lower camera's altitude below it (and 1 m),
or unknown. Near the cameras' own height the parallax per metre grows without bound, and so a
flow's error over a baseline of millimetres (a hovering vehicle's) reads as a point a metre or two
under the camera with σ_h ≈ 0.4 m: 0.3% of a frame at 19.7 m under a camera at 20.8 m. Nothing the
vehicle flies over stands that close under it; at 0.2 of the altitude, σ_h = (0.2 z)²·σ_flow/(f b)
keeps such errors out of every baseline over z²/20000 m (2 cm at 20 m)."""


@dataclass(frozen=True)
class ParallaxParams:
    work_width_px: int = 320  # frames are resized to this width first (the flow's cost)
    flow_sigma_px: float = 0.35  # the flow's noise, at the working size
    max_sigma_m: float = 0.5  # heights less certain than this are unknown
    max_epipolar_px: float = 1.5  # flow further than this off the epipolar line is unknown
    max_roundtrip_px: float = 1.0  # forward then backward flow must come back within this
    # "roundtrip" runs the flow backwards too; "photometric" (half the cost) only asks that the
    # pixel the flow points at looks like this one, within max_photometric grey levels.
    consistency: str = "roundtrip"
    max_photometric: float = 12.0
    flow_preset: int = cv2.DISOPTICAL_FLOW_PRESET_FAST
    # The planes the earlier frame is warped through before the flow: one at the ground for the
    # few pixels of parallax a lander's own motion gives; more where the parallax is large
    # (crowns 10-15 m up seen 13 m apart move 50-100 px at 640 px wide).
    sweep_heights_m: tuple[float, ...] = (0.0,)
    # A crown whose true match lies outside the earlier frame still finds a consistent wrong
    # match near the ground there. Pixels that a point this high would take out of the earlier
    # frame are left unknown (None: no guard). On Brighton's pairs 8 m halves crowns read flat.
    visible_height_m: float | None = None
    fit_ground: bool = True
    solve_stride: int = 1  # the heights are solved on every this many pixels of the flow, each for its block
    max_ground_offset_m: float = 3.0  # the fitted ground stays within this of the poses' plane
    ground_band_m: float = 0.75  # how far from the fitted plane a pixel still counts as its ground


@dataclass(frozen=True)
class HeightEstimate:
    """Per pixel of the current frame (its full size): height above the ground in metres (NaN
    where unknown) and its standard deviation (inf where unknown)."""

    height_m: np.ndarray
    sigma_m: np.ndarray
    baseline_m: float
    ground_offset_m: float  # the fitted ground's mean height over the poses' plane

    @property
    def known(self) -> np.ndarray:
        return np.isfinite(self.height_m)

    @property
    def known_share(self) -> float:
        return float(self.known.mean())

    def elevated(self, threshold_m: float) -> np.ndarray:
        with np.errstate(invalid="ignore"):
            return self.height_m >= threshold_m

    @classmethod
    def unknown(cls, shape: tuple[int, int], baseline_m: float = 0.0) -> "HeightEstimate":
        return cls(np.full(shape, np.nan, np.float32), np.full(shape, np.inf, np.float32), baseline_m, 0.0)


def plane_and_parallax(now: PinholeView, then: PinholeView, ground_m: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(H_g, H_∞): H_g takes pixels of `now` to where `then` sees the same point of the plane
    z = ground_m, and a point h above it shows at H_g x + h·H_∞ x. Both share one sign, chosen
    so that points in front of `then` have a positive homogeneous z."""
    C2, C1 = now.centre_m, then.centre_m
    inner = np.outer(C2 - C1, [0.0, 0.0, 1.0]) + (ground_m - C2[2]) * np.eye(3)
    to_then, from_now = then.K @ then.R_world_from_camera.T, now.R_world_from_camera @ np.linalg.inv(now.K)
    Hg, Hinf = to_then @ inner @ from_now, to_then @ from_now
    centre = np.array([now.K[0, 2], now.K[1, 2], 1.0])
    sign = 1.0 if (Hg @ centre)[2] > 0 else -1.0
    return sign * Hg, sign * Hinf


def _grey(image: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image


def _apply(H: np.ndarray, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Homogeneous H·(x, y, 1), component-wise, in float32 like the pixel grids."""
    H = H.astype(np.float32)
    return (H[0, 0] * x + H[0, 1] * y + H[0, 2], H[1, 0] * x + H[1, 1] * y + H[1, 2], H[2, 0] * x + H[2, 1] * y + H[2, 2])


def _in_frame(x: np.ndarray, y: np.ndarray, z: np.ndarray, w: int, h: int) -> np.ndarray:
    """Whether homogeneous pixels (x, y, z) fall in front of a camera and inside its w×h frame."""
    with np.errstate(divide="ignore", invalid="ignore"):
        u, v = x / z, y / z
        return (z > 0) & (u >= 0) & (u <= w - 1) & (v >= 0) & (v <= h - 1)


class ParallaxEstimator:
    """Holds the flow (its buffers are reused from frame to frame); `estimate` is pure."""

    def __init__(self, params: ParallaxParams = ParallaxParams()) -> None:
        self.params = params
        self._flow = cv2.DISOpticalFlow_create(params.flow_preset)
        self._grids: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}

    def _grid(self, h: int, w: int) -> tuple[np.ndarray, np.ndarray]:
        if (h, w) not in self._grids:
            self._grids[(h, w)] = tuple(np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32)))  # type: ignore[assignment]
        return self._grids[(h, w)]

    def estimate(self, image_now: np.ndarray, now: PinholeView, image_then: np.ndarray, then: PinholeView) -> HeightEstimate:
        p = self.params
        full_h, full_w = image_now.shape[:2]
        baseline = float(np.linalg.norm(now.centre_m - then.centre_m))
        scale = min(1.0, p.work_width_px / full_w)
        w, h = max(8, round(full_w * scale)), max(8, round(full_h * scale))
        a = cv2.resize(_grey(image_now), (w, h), interpolation=cv2.INTER_AREA)
        b = cv2.resize(_grey(image_then), (w, h), interpolation=cv2.INTER_AREA)
        now_s = now.scaled(w / full_w, h / full_h)
        then_s = then.scaled(w / image_then.shape[1], h / image_then.shape[0])

        # The flow runs on every pixel; the heights are solved on every `solve_stride`-th of
        # each row and column (the flow is smooth at that scale), each standing for its block.
        k = p.solve_stride
        x, y = (g[::k, ::k] for g in self._grid(h, w))
        H0, Hinf = plane_and_parallax(now_s, then_s)
        Ax, Ay, Az = _apply(H0, x, y)
        Bx, By, Bz = _apply(Hinf, x, y)
        height = np.full(x.shape, np.nan, np.float32)
        sigma = np.full(x.shape, np.inf, np.float32)
        best = np.full(x.shape, np.inf, np.float32)
        lower_m = min(now.centre_m[2], then.centre_m[2])
        ceiling_m = lower_m - max(1.0, BELOW_CAMERA_SHARE * lower_m)
        visible = np.ones(x.shape, bool)
        if p.visible_height_m is not None:
            visible = _in_frame(*_apply(plane_and_parallax(now_s, then_s, p.visible_height_m)[0], x, y), w, h)
        for level_m in p.sweep_heights_m:
            # Warped through the plane at this level, what stands near it moves little: the
            # flow stays small and accurate, and the pixel keeps the level that undoes it best.
            Hs = H0 if level_m == 0.0 else plane_and_parallax(now_s, then_s, level_m)[0]
            warped = cv2.warpPerspective(b, Hs, (w, h), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_REPLICATE)
            forward = self._flow.calc(a, warped, None)[::k, ::k]
            xf, yf = x + forward[..., 0], y + forward[..., 1]
            if p.consistency == "roundtrip":
                back = cv2.remap(self._flow.calc(warped, a, None), xf, yf, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=(1e6, 1e6))
                roundtrip = np.hypot(forward[..., 0] + back[..., 0], forward[..., 1] + back[..., 1])
            else:  # scaled so that max_photometric grey levels weigh as max_roundtrip_px
                seen = cv2.remap(warped, xf, yf, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
                roundtrip = cv2.absdiff(a[::k, ::k], seen).astype(np.float32) * np.float32(p.max_roundtrip_px / p.max_photometric)
            mx, my, mz = _apply(Hs, xf, yf)
            in_then = _in_frame(mx, my, mz, w, h)
            with np.errstate(divide="ignore", invalid="ignore"):
                mx, my = mx / mz, my / mz
                vx, vy = mx * Bz - Bx, my * Bz - By
                wx, wy = Ax - mx * Az, Ay - my * Az
                vv = vx * vx + vy * vy
                level_h = (vx * wx + vy * wy) / vv
                denom = np.abs(Az + level_h * Bz)
                px_per_m = np.sqrt(vv) / denom
                off_line = np.abs(vx * wy - vy * wx) / np.sqrt(vv) / denom
                level_sigma = p.flow_sigma_px / px_per_m
                good = in_then & (level_sigma <= p.max_sigma_m) & (off_line <= p.max_epipolar_px) & (roundtrip <= p.max_roundtrip_px) & (level_h <= ceiling_m)
            take = good & visible & (roundtrip < best)
            np.copyto(height, level_h, where=take, casting="unsafe")
            np.copyto(sigma, level_sigma, where=take, casting="unsafe")
            np.copyto(best, roundtrip, where=take, casting="unsafe")

        offset = 0.0
        if p.fit_ground:
            height, offset = _above_fitted_ground(height, x, y, p)
        if height.shape != (full_h, full_w):
            height = cv2.resize(height, (full_w, full_h), interpolation=cv2.INTER_NEAREST)
            sigma = cv2.resize(sigma, (full_w, full_h), interpolation=cv2.INTER_NEAREST)
        return HeightEstimate(height, sigma, baseline, offset)


def _above_fitted_ground(height: np.ndarray, x: np.ndarray, y: np.ndarray, p: ParallaxParams) -> tuple[np.ndarray, float]:
    """Heights above a plane fitted in the image to the lowest large surface: it starts at the
    known heights' lower quartile, then refits to the pixels within `ground_band_m` of it."""
    known = np.isfinite(height)
    if known.sum() < 50:
        return height, 0.0
    step = max(1, int(np.sqrt(known.sum() / 4000)))
    hs, xs, ys = height[::step, ::step], x[::step, ::step], y[::step, ::step]
    k = np.isfinite(hs)
    hs, xs, ys = hs[k].astype(float), xs[k].astype(float), ys[k].astype(float)
    quartile = len(hs) // 4
    coef = np.array([0.0, 0.0, float(np.partition(hs, quartile)[quartile])])
    design = np.stack([xs, ys, np.ones_like(xs)], axis=1)
    for _ in range(4):
        inliers = np.abs(design @ coef - hs) < p.ground_band_m
        if inliers.sum() < 30:
            break
        d = design[inliers]
        coef = np.linalg.solve(d.T @ d + 1e-9 * np.eye(3), d.T @ hs[inliers])
    plane = (coef[0] * x + coef[1] * y + coef[2]).astype(np.float32)
    mean = float(plane.mean())
    if abs(mean) > p.max_ground_offset_m:  # not the ground the poses allow: keep their plane
        return height, 0.0
    return height - plane, mean
