"""The record of one camera frame, as every frame source gives it: a real camera, the scene
rendered at a reported pose, and the emulator's camera alike. It lives among the foundations
so that a real camera need not import the emulator to say what it saw."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from riskland.geometry import Pose


@dataclass(frozen=True)
class CameraView:
    image: np.ndarray  # BGR uint8
    labels: np.ndarray | None  # class ids, NO_GROUND outside the scene; None from a real camera
    pose: Pose  # the vehicle's pose at the frame's capture time
    t: float  # the capture time, on the clock of whoever drives the core
    depth_m: np.ndarray | None = None  # depth along the optical axis per pixel: the emulator's truth, or a depth camera's frame
