"""The picture of one decision, as in the paper's Fig. 6.

The camera view with the risk tinted over it, p* in blue (next-best spots as small blue
rings), p̄ in green, the point below the vehicle in red and the τ circle in yellow, above a
status strip with the time, state, altitude and distance to the target. Where the height cue
runs, what it reads as standing up is outlined in magenta, and the strip says how much of the
frame has a height.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from riskland.control.lander import LanderDecision
from riskland.geometry import CameraModel, Pose
from riskland.risk.memory import MAX_LEVEL
from riskland.risk.stabilizer import tau_px

# BGR per risk level 0..4: green, yellow-green, yellow, orange, red.
RISK_BGR = np.array([(60, 180, 60), (40, 210, 170), (0, 220, 255), (0, 140, 255), (30, 30, 230)], np.uint8)
BLUE, GREEN, RED, YELLOW, WHITE, MAGENTA = (255, 80, 0), (0, 220, 0), (0, 0, 255), (0, 255, 255), (255, 255, 255), (255, 0, 255)
STRIP_PX = 40


def tint_risk(image: np.ndarray, risk: np.ndarray, alpha: float = 0.4) -> np.ndarray:
    """Blend the risk colours over the image; pixels with no ground (UNKNOWN) stay as they are."""
    lut = np.zeros((256, 1, 3), np.uint8)
    lut[: MAX_LEVEL + 1, 0] = RISK_BGR
    colours = cv2.LUT(cv2.merge([risk, risk, risk]), lut.reshape(256, 1, 3))
    blended = cv2.addWeighted(image, 1.0 - alpha, colours, alpha, 0.0)
    return np.where((risk <= MAX_LEVEL)[..., None], blended, image)


def _point(p: tuple[float, float] | np.ndarray | None) -> tuple[int, int] | None:
    if p is None or not np.isfinite(p).all():
        return None
    return int(round(p[0])), int(round(p[1]))


def draw_decision(
    image: np.ndarray,
    risk: np.ndarray | None,
    decision: LanderDecision,
    camera: CameraModel,
    pose: Pose,
    target_m: float | None = None,
    tau_m: float = 1.0,
    elapsed_s: float | None = None,
    heights_m: np.ndarray | None = None,
    elevated_m: float = 1.0,
) -> np.ndarray:
    """The annotated frame, `STRIP_PX` taller than the camera image; its clock reads
    `elapsed_s` when given (time since the trigger), the decision's own time otherwise."""
    frame = tint_risk(image, risk) if risk is not None else image.copy()
    if heights_m is not None:
        with np.errstate(invalid="ignore"):
            standing = (heights_m >= elevated_m).astype(np.uint8)
        contours, _ = cv2.findContours(standing, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        cv2.drawContours(frame, contours, -1, MAGENTA, max(1, camera.width_px // 320), cv2.LINE_AA)
    nadir = _point(camera.ground_to_image(pose, pose.ground_xy))
    scale = max(1, camera.width_px // 320)
    assessment = decision.frame
    if nadir is not None:
        radius = tau_px(camera, tau_m, max(pose.altitude_m, 0.1))
        if radius < 4 * camera.width_px:
            cv2.circle(frame, nadir, int(round(radius)), YELLOW, scale, cv2.LINE_AA)
        cv2.drawMarker(frame, nadir, RED, cv2.MARKER_CROSS, 14 * scale, 2 * scale)
    if assessment is not None and assessment.spot is not None:
        for alt in assessment.alternatives:
            p = _point((alt.u_px, alt.v_px))
            if p:
                cv2.circle(frame, p, 5 * scale, BLUE, scale, cv2.LINE_AA)
        p = _point((assessment.spot.u_px, assessment.spot.v_px))
        if p:
            cv2.circle(frame, p, 6 * scale, BLUE, -1, cv2.LINE_AA)
        q = _point(assessment.mean_px)
        if q:
            cv2.circle(frame, q, 6 * scale, GREEN, 2 * scale, cv2.LINE_AA)
    strip = np.zeros((STRIP_PX, frame.shape[1], 3), np.uint8)
    text = f"t {decision.t if elapsed_s is None else elapsed_s:5.1f} s   {decision.state.value:<9}   alt {pose.altitude_m:5.1f} m"
    if target_m is not None and math.isfinite(target_m):
        text += f"   to target {target_m:5.1f} m"
    if assessment is not None:
        text += f"   consistent {assessment.consistency}"
    if heights_m is not None:
        text += f"   height known {np.isfinite(heights_m).mean():4.0%}"
    cv2.putText(strip, text, (8, 26), cv2.FONT_HERSHEY_SIMPLEX, 0.5, WHITE, 1, cv2.LINE_AA)
    return np.vstack([frame, strip])


def annotate(
    image: np.ndarray, risk: np.ndarray | None, decision: LanderDecision, camera: CameraModel, pose: Pose, tau_m: float,
    elapsed_s: float | None = None, heights_m: np.ndarray | None = None, elevated_m: float = 1.0,
) -> np.ndarray:
    """`draw_decision` with the distance from the pose to the decision's target."""
    target = decision.target_ne
    distance = math.dist(target, pose.ground_xy) if target is not None else None
    return draw_decision(image, risk, decision, camera, pose, distance, tau_m, elapsed_s, heights_m, elevated_m)
