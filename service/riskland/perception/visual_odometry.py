"""Visual odometry over the downward camera: how far the vehicle has moved over the ground,
from the frames and the attitude and altitude the autopilot still reports without its GPS.

The ground is taken as the plane z = 0 under the vehicle, `altitude_m` above it. A corner seen
at pixel x₁ in the keyframe and x₂ now is one ground point G, so with the camera's rays r₁, r₂
written in the world (the attitude turns them),

    G = C₁ + h₁ r₁ / r₁,down = C₂ + h₂ r₂ / r₂,down  ⇒  C₂ − C₁ = off(x₁) − off(x₂),

where off(x) is the horizontal offset from the vehicle to where x's ray meets the ground. Every
tracked corner is then one closed-form measurement of the displacement; the attitude is the
autopilot's, so rotation costs nothing. A corner on a roof or a crown h up measures the
displacement wrong by h/altitude of its own image motion, and one on a person or a cart by
that thing's own motion. So the estimate is the median of the corners near where the last
velocity puts the ground (within what 10 m/s² allows since the last frame; all of them where
too few are), then the mean of the corners near that median (3 MADs, at least 2 ground
pixels), and its 1σ is their spread over √n. Where a roof holds most of the corners, that
median is the roof's; but a corner z up measures the displacement off by z·(g₁ − g₂), along a
lever each corner knows, so the corners that lie on their levers below what the median
followed are the ground seen round the roof, and the estimate is theirs: the ground is the
lowest layer in view. A step's velocity is the slope of the positions over the last 0.3 s, and
a step reached faster than a multirotor can change its velocity is not ok. Corners are found
(Shi-Tomasi) cell by cell in a keyframe, so that one high-contrast thing in view cannot take
them all, and followed by pyramidal Lucas-Kanade from the keyframe itself, started from where
the predicted motion puts them and checked by a track back; a new keyframe is taken once fewer
than half of its corners still fit the motion (as ground or as standing on it), or the
ground's run low. Tracking from the keyframe, not frame to frame, keeps the error from adding
up at the frame rate.

The ground's scale is the height above it, and a barometer's is off by a bias that drifts
slowly (PX4 SIH's read a metre low by the end of a landing): a third of 3 m, a thirtieth of
30 m. Off is linear in the height, off(x) = h·g(x), so with a bias b, C₂ − C₁ = (h₁+b)·g(x₁) −
(h₂+b)·g(x₂): while the vehicle descends (the ground expands in view, and g(x₂) − g(x₁) varies
over the corners) the inliers of each step are one least-squares measurement of b beside the
displacement, and `height_bias_m` is their median over the last seconds (the barometer's
differences, not its level, carry the descent). Hovering, b is not observable and it stands.
Each keyframe's stretch is linear in b too, so a new bias moves the whole way flown since the
start by (b' − b)·Σ(g₁ − g₂) at once, the stretches flown before it was learnt included.

Too few corners (water, a uniform roof, blur, the dark) or too wide a spread makes a step not
`ok`, with its reason; the caller decides what a flight does then. Pure: frames, times and
poses in, estimates out.
"""

from __future__ import annotations

import dataclasses
from collections import deque
from dataclasses import dataclass

import cv2
import numpy as np

from riskland.geometry import CameraModel, Pose


@dataclass(frozen=True)
class OdometryParams:
    max_corners: int = 150
    corner_quality: float = 0.01  # Shi-Tomasi, relative to the strongest corner of its cell
    # Corners are looked for cell by cell: one high-contrast thing in view (a cart 2 m below)
    # otherwise takes every corner, and the median follows it (a 14.8 m runaway over quad_video2).
    corner_grid: tuple[int, int] = (3, 4)  # rows, columns
    min_corner_distance_px: int = 10
    window_px: int = 15
    pyramid_levels: int = 2
    max_roundtrip_px: float = 0.5  # a track that does not come back within this is dropped
    min_inliers: int = 15  # fewer corners that agree: the step is not ok
    max_sigma_m: float = 0.05  # 1σ of one step's displacement above this: not ok
    rekey_fraction: float = 0.5  # a new keyframe once fewer of its corners than this hold
    coast_tau_s: float = 0.5  # through frames it cannot read, the last velocity fades over this
    # No multirotor changes its velocity faster than this (30° of tilt is 5.7 m/s²): a step that
    # says so has followed something that moves, not the ground, and is not ok.
    max_accel_m_s2: float = 10.0
    velocity_margin_m_s: float = 0.5  # ... beyond the steps' own noise
    # The height bias: the median of the steps' measurements over the last `bias_window_s`,
    # once there are `bias_min_count` of them (one frame over a roof, or a misfit, must not
    # set it: the flat-ground model has one height for everything in view); a measurement
    # needs this change of scale since the keyframe, and its corners within this of the
    # flat-ground fit (ground pixels: a moving car, a wind-shaken crown stray further).
    bias_window_s: float = 3.0
    bias_min_count: int = 8
    bias_min_scale_change: float = 0.02
    bias_max_residual_px: float = 1.0
    bias_max_spread_m: float = 1.0  # the corners' own biases spread wider (relief, noise): no measurement
    # Measured only this low, where a metre of bias is a tenth of the scale and more, and the
    # view is mostly the ground round the chosen spot; higher up a roof can fill the view,
    # and its height passes for a bias (over the 2.5D campus scenes, 5 m learnt at 20 m).
    bias_below_m: float = 12.0
    bias_max_m: float = 3.0  # no barometer is off by more; beyond it the view is not the ground
    # The ground is the lowest layer in view. Where a roof holds most of the corners the median
    # follows it, and measures the displacement h/(h − z) too long (1.5× over quad_video0's roofs
    # from 20 m: 4.3 m off by the touchdown). Corners that the plane-plus-parallax model puts
    # at least this far below what the median followed, `min_inliers` of them agreeing, are the
    # ground under it, if within this share of the altitude (deeper, it is something that moves).
    layer_min_depth_m: float = 1.0
    layer_max_depth_share: float = 0.8
    track_noise_px: float = 0.3  # a tracked corner's 1σ, for when a depth is told from none
    # A step's velocity is the slope of the ok positions over this long: the difference of two
    # frames 1/15 s apart turns 5 cm of jitter (PX4 SIH's at 35 m) into 0.75 m/s, and the
    # lander's derivative term flies on it. The velocity gate judges the raw difference against it.
    velocity_window_s: float = 0.3


@dataclass(frozen=True)
class OdometryStep:
    """One frame's estimate. The position is in the local NED frame the odometry was started in."""

    t: float
    north_m: float
    east_m: float
    velocity_ne_m_s: tuple[float, float]
    sigma_m: float  # 1σ of the displacement from the keyframe (inf when not ok)
    tracked: int  # corners followed from the keyframe
    inliers: int  # of them, the ones that agree on the displacement
    ok: bool
    reason: str = ""  # why not ok
    height_bias_m: float = 0.0  # what the reported altitude was taken to lack, learnt so far

    @property
    def position_ne(self) -> np.ndarray:
        return np.array([self.north_m, self.east_m])


@dataclass
class _Keyframe:
    gray: np.ndarray
    corners: np.ndarray  # (n, 2) pixels
    unit_offset: np.ndarray  # (n, 2) g(x₁): the corners' ground points from the vehicle, per metre of height
    altitude_m: float  # the reported altitude h₁ when it was taken
    position: np.ndarray  # the vehicle's (north, east) when it was taken

    def ground_offset(self, bias_m: float) -> np.ndarray:
        return (self.altitude_m + bias_m) * self.unit_offset


class VisualOdometry:
    def __init__(self, camera: CameraModel, params: OdometryParams = OdometryParams()) -> None:
        self.camera, self.params = camera, params
        # The barometer's bias outlives a restart of the track: it is the altitude's, not the track's.
        self.height_bias_m = 0.0
        self._bias_seen: deque[tuple[float, float]] = deque()  # (t, measured bias)
        self.reset(0.0, 0.0)

    def reset(self, north_m: float, east_m: float) -> None:
        """Start over at a known position (the autopilot's last good one); the next frame keys."""
        self._key: _Keyframe | None = None
        self._last: OdometryStep | None = None
        self._origin = np.array([north_m, east_m], float)
        self._last_ok: OdometryStep | None = None  # the newest ok step with a velocity, since the start
        self._recent: deque[tuple[float, np.ndarray]] = deque()  # the ok steps' (t, position) within the velocity window
        # d(position)/d(bias): the finished keyframes' stretches' sum, and the current one's.
        self._lever, self._stretch_lever = np.zeros(2), np.zeros(2)

    @property
    def last(self) -> OdometryStep | None:
        return self._last

    def update(self, image: np.ndarray, t: float, pose: Pose) -> OdometryStep:
        """The frame `image` (BGR or grey, the camera's size) seen at `t` from `pose`, of which
        only the attitude and the altitude are used."""
        gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        level = Pose(0.0, 0.0, pose.down_m, pose.roll_rad, pose.pitch_rad, pose.yaw_rad)
        last = self._last
        if self._key is None or last is None:
            position = self._origin if last is None else last.position_ne
            return self._keyed(gray, level, self._step(t, position, 0.0, 0, 0, True, "keyframe"))
        key, bias = self._key, self.height_bias_m
        height = max(level.altitude_m + bias, 0.1)
        predicted = last.position_ne + np.array(last.velocity_ne_m_s) * (t - last.t)
        seen_from = Pose(*(predicted - key.position), -height, level.roll_rad, level.pitch_rad, level.yaw_rad)
        guess = self.camera.ground_to_image(seen_from, key.ground_offset(bias))
        tracked, found = self._track(key.gray, gray, key.corners, guess)
        if tracked.shape[0] < self.params.min_inliers:
            return self._keyed(gray, level, self._coast(t, int(found.sum()), 0, f"{int(found.sum())} corners tracked"))
        g1, g2 = key.unit_offset[found], ground_offsets(self.camera, _at_height(level, 1.0), tracked)
        displacement = key.ground_offset(bias)[found] - height * g2
        inside = np.isfinite(displacement).all(axis=1)
        # The ground moves as the vehicle can: the corners near where the last velocity puts
        # them are the ground's, and what walks or drives through the view is not, however
        # much of it there is (a person filling half the view 2 m up took the median along).
        dt = t - last.t
        reach = 0.5 * self.params.max_accel_m_s2 * dt * dt + self.params.velocity_margin_m_s * dt
        gsd = self.camera.gsd_m(height)
        estimate, sigma, near = _robust_mean(displacement[inside], gsd, predicted - key.position, reach, self.params.min_inliers)
        estimate, sigma, near, consistent, lowered = _lowest_layer(displacement[inside], (g1 - g2)[inside], estimate, sigma, near, gsd, height, self.params)
        inliers = int(near.sum())
        reason = ""
        if inliers < self.params.min_inliers:
            reason = f"{inliers} corners agree"
        elif sigma > self.params.max_sigma_m:
            reason = f"σ {sigma:.2f} m"
        if reason:
            return self._keyed(gray, level, self._coast(t, int(found.sum()), inliers, reason))
        step = self._step(t, key.position + estimate, sigma, int(found.sum()), inliers, True, "")
        # Leaving a roof for the ground under it changes the velocity by the roof's share of the
        # altitude at once, as the gate must not allow for what walks through the view.
        if not lowered and (jump := self._jump(step, self.params.track_noise_px * gsd)):
            # The key stays: once what moves has left the view, its ground is found again.
            self._last = self._coast(t, step.tracked, inliers, jump)
            return self._last
        g1, g2 = g1[inside][near], g2[inside][near]
        self._stretch_lever = np.mean(g1 - g2, axis=0)
        self._learn_bias(g1, g2, key.altitude_m, level.altitude_m, height, t)
        if moved := self.height_bias_m - bias:
            # A new bias re-scales the whole way flown since the start: each keyframe's stretch
            # moves by (b' − b)·(g₁ − g₂), over its last inliers (displacement is linear in b).
            # A correction of the position, not a velocity.
            key.position = key.position + moved * self._lever
            corrected = step.position_ne + moved * (self._lever + self._stretch_lever)
            step = dataclasses.replace(step, north_m=float(corrected[0]), east_m=float(corrected[1]))
            self._recent.clear()  # the positions before it are on the old scale
        self._last_ok = step
        self._recent.append((t, step.position_ne))
        # Corners on a roof still fit the plane-plus-parallax model: they are followed, not lost,
        # and a key over ground that is mostly roofs would otherwise be taken at every frame.
        # But the ground's own corners must not run out before the key is renewed.
        if consistent < self.params.rekey_fraction * key.corners.shape[0] or inliers < 2 * self.params.min_inliers:
            return self._keyed(gray, level, step)
        self._last = step
        return step

    # -- parts --------------------------------------------------------------------------------
    def _step(self, t: float, position: np.ndarray, sigma: float, tracked: int, inliers: int, ok: bool, reason: str) -> OdometryStep:
        last = self._last
        if last is not None and not last.ok and self._last_ok is not None:
            last = self._last_ok  # a coast's position is a guess: the velocity is from measured ones
        velocity = (0.0, 0.0)
        recent = self._recent
        while recent and recent[0][0] < t - self.params.velocity_window_s:
            recent.popleft()
        if ok and len(recent) >= 2:
            times = np.array([r[0] for r in recent] + [t])
            positions = np.array([r[1] for r in recent] + [position])
            v = np.polyfit(times - t, positions, 1)[0]
            velocity = (float(v[0]), float(v[1]))
        elif last is not None and t > last.t:
            v = (position - last.position_ne) / (t - last.t)
            velocity = (float(v[0]), float(v[1]))
        return OdometryStep(t, float(position[0]), float(position[1]), velocity, float(sigma), tracked, inliers, ok, reason, self.height_bias_m)

    def _jump(self, step: OdometryStep, floor_m: float) -> str:
        """Why `step` cannot be the vehicle's, or "": the velocity it was reached at from the
        last ok step differs from that step's by more than `max_accel_m_s2` allows in the time
        between, noise aside."""
        ok = self._last_ok
        if ok is None or step.t <= ok.t:
            return ""  # no velocity known yet since the start
        p = self.params
        change = float(np.linalg.norm((step.position_ne - ok.position_ne) / (step.t - ok.t) - np.array(ok.velocity_ne_m_s)))
        # No step is known better than a share of a pixel, however many corners agree: what
        # they share (the attitude, the frame's time) errs for all of them at once.
        noise = 3.0 * (step.sigma_m + ok.sigma_m + 2.0 * floor_m) / (step.t - ok.t)
        if change <= p.max_accel_m_s2 * (step.t - ok.t) + p.velocity_margin_m_s + noise:
            return ""
        return f"a velocity change of {change:.1f} m/s in {step.t - ok.t:.2f} s"

    def _learn_bias(self, g1: np.ndarray, g2: np.ndarray, h1: float, h2: float, height: float, t: float) -> None:
        """One least-squares measurement of the height bias from a step's inliers,
        d + b·(g₂ − g₁) = h₁·g₁ − h₂·g₂ for the unknowns d (2) and b, and the bias from the
        recent ones; `height` is the step's h₂ with the bias as it stands."""
        p = self.params
        seen = self._bias_seen
        while seen and seen[0][0] < t - p.bias_window_s:
            seen.popleft()
        n = g1.shape[0]
        if height > p.bias_below_m:
            return
        if n < 4 or abs(h1 - h2) < p.bias_min_scale_change * height:
            return  # no expansion in view: the bias cannot be told from the motion
        a = np.zeros((2 * n, 3))
        a[0::2, 0], a[1::2, 1] = 1.0, 1.0
        a[0::2, 2], a[1::2, 2] = g2[:, 0] - g1[:, 0], g2[:, 1] - g1[:, 1]
        y = (h1 * g1 - h2 * g2).reshape(-1)
        x, _, rank, _ = np.linalg.lstsq(a, y, rcond=None)
        if rank < 3:
            return
        residual = (y - a @ x).reshape(-1, 2)
        spread = float(np.sum(residual ** 2)) / max(2 * n - 3, 1)
        if spread > (p.bias_max_residual_px * self.camera.gsd_m(height)) ** 2:
            return  # the corners do not fit one flat ground moving under one camera
        # Each corner's own bias, the one that would zero its residual: a roof or a crown in
        # view pulls the fit, but spreads these by its height, and the ground's are the median.
        u = g2 - g1
        each = x[2] + np.sum(residual * u, axis=1) / np.maximum(np.sum(u * u, axis=1), 1e-12)
        median = float(np.median(each))
        if 1.4826 * float(np.median(np.abs(each - median))) > p.bias_max_spread_m:
            return  # not one flat ground in view, or too little expansion to tell
        seen.append((t, min(max(median, -p.bias_max_m), p.bias_max_m)))
        if len(seen) >= p.bias_min_count:
            self.height_bias_m = float(np.median([b for _, b in seen]))

    def _coast(self, t: float, tracked: int, inliers: int, reason: str) -> OdometryStep:
        """A frame it cannot read: on from the last estimate at a velocity that fades over
        `coast_tau_s`. Over a spot the vehicle holds, a stale velocity carried on would walk the
        believed position off it, and the controller the vehicle after it."""
        last = self._last
        assert last is not None
        tau, dt = self.params.coast_tau_s, max(t - last.t, 0.0)
        fade = float(np.exp(-dt / tau))
        v = np.array(last.velocity_ne_m_s)
        position = last.position_ne + v * tau * (1.0 - fade)
        return OdometryStep(t, float(position[0]), float(position[1]), (float(v[0] * fade), float(v[1] * fade)), np.inf, tracked, inliers, False, reason,
                            self.height_bias_m)

    def _keyed(self, gray: np.ndarray, level: Pose, step: OdometryStep) -> OdometryStep:
        """Take this frame as the keyframe, at the step's position; returns the step."""
        p = self.params
        corners = _corners(gray, p)
        unit = ground_offsets(self.camera, _at_height(level, 1.0), corners)
        keep = np.isfinite(unit).all(axis=1)
        self._lever, self._stretch_lever = self._lever + self._stretch_lever, np.zeros(2)
        self._key = _Keyframe(gray, corners[keep], unit[keep], level.altitude_m, step.position_ne)
        self._last = step
        return step

    def _track(self, key: np.ndarray, gray: np.ndarray, corners: np.ndarray, guess: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The corners found again in `gray`, and which of the keyframe's they are."""
        p = self.params
        if corners.shape[0] == 0:
            return np.zeros((0, 2), np.float32), np.zeros(0, bool)
        start = np.where(np.isfinite(guess), guess, corners).astype(np.float32)
        lk = {"winSize": (p.window_px, p.window_px), "maxLevel": p.pyramid_levels,
              "criteria": (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 20, 0.03)}
        forward, status, _ = cv2.calcOpticalFlowPyrLK(key, gray, corners, start.copy(), flags=cv2.OPTFLOW_USE_INITIAL_FLOW, **lk)
        back, status_back, _ = cv2.calcOpticalFlowPyrLK(gray, key, forward, corners.copy(), flags=cv2.OPTFLOW_USE_INITIAL_FLOW, **lk)
        h, w = gray.shape
        inside = (forward[:, 0] >= 0) & (forward[:, 0] <= w - 1) & (forward[:, 1] >= 0) & (forward[:, 1] <= h - 1)
        found = status.ravel().astype(bool) & status_back.ravel().astype(bool) & inside
        found &= np.linalg.norm(back - corners, axis=1) <= p.max_roundtrip_px
        return forward[found], found


def _corners(gray: np.ndarray, p: OdometryParams) -> np.ndarray:
    """Shi-Tomasi corners, (n, 2) pixels, found cell by cell of `p.corner_grid`, each cell's
    quality relative to its own strongest."""
    rows, cols = p.corner_grid
    h, w = gray.shape
    per_cell = max(p.max_corners // (rows * cols), 1)
    found = []
    for r in range(rows):
        for c in range(cols):
            y0, x0 = r * h // rows, c * w // cols
            cell = cv2.goodFeaturesToTrack(gray[y0:(r + 1) * h // rows, x0:(c + 1) * w // cols], per_cell, p.corner_quality, p.min_corner_distance_px)
            if cell is not None:
                found.append(cell.reshape(-1, 2) + np.array([x0, y0], np.float32))
    return np.concatenate(found) if found else np.zeros((0, 2), np.float32)


def ground_offsets(camera: CameraModel, pose: Pose, px: np.ndarray) -> np.ndarray:
    """off(x): where each pixel's ray meets the ground, from the point straight below the
    vehicle, (north, east) in metres; NaN at or above the horizon. Only the attitude and the
    altitude of `pose` count. A ground point seen at x₁ and then at x₂ moved the vehicle by
    off₁(x₁) − off₂(x₂)."""
    return camera.image_to_ground(Pose(0.0, 0.0, pose.down_m, pose.roll_rad, pose.pitch_rad, pose.yaw_rad), np.asarray(px, float))


def _at_height(level: Pose, height_m: float) -> Pose:
    return Pose(0.0, 0.0, -height_m, level.roll_rad, level.pitch_rad, level.yaw_rad)


def _lowest_layer(samples: np.ndarray, lever: np.ndarray, estimate: np.ndarray, sigma: float, near: np.ndarray, gsd_m: float, height_m: float,
                  p: OdometryParams) -> tuple[np.ndarray, float, np.ndarray, int, bool]:
    """The displacement measured by the lowest layer of corners in view, its 1σ and which
    corners they are, how many corners fit it as ground or as standing above it, and whether
    that layer lies below the one `estimate` followed.

    A corner z above the ground measures m = d + z·(g₁ − g₂) (`lever`): along its lever, and
    nowhere else, whatever its height. So from the `estimate` the median gave, each corner's
    depth below what the median followed is D = −(m − estimate)·lever/|lever|², in that layer's
    scale (the flat model takes it for the ground at h), which is D·h/(h + D) of ours; where at
    least `min_inliers` of them lie deeper than their noise and `layer_min_depth_m`, on their
    levers, and agree, they are the ground seen round a roof, and the estimate is theirs
    (twice: a roof, a lower roof, the ground)."""
    reach2 = np.sum(lever * lever, axis=1)
    far = reach2 > 0.0
    reach2 = np.where(far, reach2, 1.0)
    lowered = False
    noise = p.track_noise_px * gsd_m / np.sqrt(reach2)

    def on_levers(estimate: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each corner's depth below `estimate`'s layer, and whether it lies on its lever."""
        offset = samples - estimate
        depth = -np.sum(offset * lever, axis=1) / reach2
        return depth, far & (np.linalg.norm(offset + depth[:, None] * lever, axis=1) <= 2.0 * gsd_m)

    for _ in range(2):
        depth, fits = on_levers(estimate)
        # `depth` is in the scale of the layer followed, which the flat model takes for the
        # ground at `height_m`: a ground corner under a roof z up lies z·h/(h − z) below it there.
        drop = np.where(depth > 0.0, depth * height_m / (height_m + np.maximum(depth, 0.0)), 0.0)
        below = fits & (depth > 3.0 * noise) & (drop > p.layer_min_depth_m) & (drop < p.layer_max_depth_share * height_m)
        if below.sum() < p.min_inliers:
            break
        lower, lower_sigma, chosen = _robust_mean(samples[below], gsd_m)
        if chosen.sum() < p.min_inliers or lower_sigma > p.max_sigma_m:
            break
        estimate, sigma, lowered = lower, lower_sigma, True
        near = np.zeros_like(near)
        near[np.flatnonzero(below)[chosen]] = True
    return estimate, sigma, near, int((near | on_levers(estimate)[1]).sum()), lowered


def _robust_mean(samples: np.ndarray, gsd_m: float, expected: np.ndarray | None = None, reach_m: float = 0.0, enough: int = 1) -> tuple[np.ndarray, float, np.ndarray]:
    """The mean of the samples near their median, its 1σ (spread over √n), and which they are.
    With an `expected` value, median and spread are of the samples within `reach_m` of it
    where there are `enough` of them (else of all), so that a crowd elsewhere neither moves the
    median nor widens what counts as near it."""
    if samples.shape[0] == 0:
        return np.zeros(2), np.inf, np.zeros(0, bool)
    pool = samples
    if expected is not None:
        close = np.linalg.norm(samples - expected, axis=1) <= max(reach_m, 2.0 * gsd_m)
        if close.sum() >= enough:
            pool = samples[close]
    median = np.median(pool, axis=0)
    mad = 1.4826 * float(np.median(np.linalg.norm(pool - median, axis=1)))
    chosen = np.linalg.norm(samples - median, axis=1) <= max(3.0 * mad, 2.0 * gsd_m)
    near = samples[chosen]
    if near.shape[0] < 2:
        return median, np.inf, chosen
    spread = float(np.sqrt(np.mean(np.sum((near - near.mean(axis=0)) ** 2, axis=1)) / 2))
    return near.mean(axis=0), spread / np.sqrt(near.shape[0]), chosen
