"""Network input from training pairs: what training, pretraining and pseudo-labelling share."""

from __future__ import annotations

import numpy as np
import torch

from riskland.perception.model_meta import ModelMeta


def to_tensors(pairs: list[tuple[np.ndarray, np.ndarray]], meta: ModelMeta) -> tuple[torch.Tensor, torch.Tensor]:
    """Normalised NCHW RGB input and int64 targets from (BGR image, labels) pairs."""
    images, labels = zip(*pairs)
    x = np.stack(images).astype(np.float32)[..., ::-1] / 255.0  # BGR -> RGB
    x = (x - np.array(meta.mean_rgb, np.float32)) / np.array(meta.std_rgb, np.float32)
    return torch.from_numpy(np.ascontiguousarray(x.transpose(0, 3, 1, 2))), torch.from_numpy(np.stack(labels).astype(np.int64))
