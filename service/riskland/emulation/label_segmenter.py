"""The oracle segmenter: it reads the scene's exact labels instead of looking at the image.

It is the stand-in until a trained network ships, and stays as the upper bound that a network
is compared with.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from riskland.camera_view import CameraView
from riskland.perception.classes import load_risk_table, risk_lut


class LabelSegmenter:
    name = "labels (oracle)"

    def __init__(self, risk_table: str | Path | None = None) -> None:
        self.lut = risk_lut(load_risk_table(risk_table))

    def risk(self, view: CameraView) -> np.ndarray:
        """Risk levels 0..4 per pixel; UNKNOWN where the view shows no ground."""
        return cv2.LUT(view.labels, self.lut)
