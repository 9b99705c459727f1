"""Pseudo-labels: a trained network's confident reading of unlabelled frames, as training masks.

Each frame is read whole (the U-Net is fully convolutional) at the ground scale the network does
best at, averaging the class probabilities over its four flips, and the labels are brought back
to the frame's own pixels, so that training can still cut it at any altitude. Pixels whose
averaged probability stays below `confidence` are left IGNORE: training learns only what the
network was sure of. The masks hold riskland ids and load with
`riskland train --extra DIR:riskland:MPP`.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import torch

from riskland.perception.encodings import IGNORE
from riskland.perception.model_meta import ModelMeta
from riskland.perception.tiling import TRAINED_GSD_M
from riskland.training.tensors import to_tensors

_STRIDE = 64  # the U-Net's coarsest level: inputs are padded to a multiple of it


@dataclass(frozen=True)
class PseudoLabel:
    labels: np.ndarray  # riskland ids at the frame's pixels, IGNORE where the network was unsure

    @property
    def kept(self) -> float:
        return float((self.labels != IGNORE).mean())


def pseudo_label(
    model: torch.nn.Module, meta: ModelMeta, image_bgr: np.ndarray, metres_per_pixel: float, gsd_m: float = TRAINED_GSD_M, confidence: float = 0.9
) -> PseudoLabel:
    """The network's confident classes for each pixel of `image_bgr`, read at `gsd_m` metres per
    network pixel."""
    scale = metres_per_pixel / gsd_m
    h, w = (max(1, round(n * scale)) for n in image_bgr.shape[:2])
    image = cv2.resize(image_bgr, (w, h), interpolation=cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR)
    ph, pw = -h % _STRIDE, -w % _STRIDE
    padded = cv2.copyMakeBorder(image, 0, ph, 0, pw, cv2.BORDER_REFLECT_101)
    x, _ = to_tensors([(padded, np.zeros(padded.shape[:2], np.uint8))], meta)
    model.eval()
    with torch.inference_mode():
        probs = sum(torch.softmax(model(x.flip(dims)), 1).flip(dims) for dims in ((), (2,), (3,), (2, 3))) / 4
    best, ids = probs[0, :, :h, :w].max(0)
    labels = ids.numpy().astype(np.uint8)
    labels[best.numpy() < confidence] = IGNORE
    return PseudoLabel(cv2.resize(labels, image_bgr.shape[1::-1], interpolation=cv2.INTER_NEAREST))
