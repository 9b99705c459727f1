"""What a riskland model file says about itself: the class set, the input, the normalisation and
the network's shape, checked against this riskland's classes on load. No torch: the daemon
reads an ONNX model's metadata without it."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from riskland.errors import RisklandError
from riskland.perception.classes import Cls

DEFAULT_WIDTHS = (16, 32, 64, 128, 128)  # the U-Net's channels per level
MODEL_FORMAT = "riskland-unet/1"
CLASS_NAMES = tuple(c.name.lower() for c in Cls)


class ModelError(RisklandError):
    """A model file is missing, corrupt, or made for something else; the message names it."""


@dataclass(frozen=True)
class ModelMeta:
    classes: tuple[str, ...] = CLASS_NAMES
    input_hw: tuple[int, int] = (192, 320)
    mean_rgb: tuple[float, float, float] = (0.485, 0.456, 0.406)
    std_rgb: tuple[float, float, float] = (0.229, 0.224, 0.225)
    widths: tuple[int, ...] = DEFAULT_WIDTHS
    format: str = MODEL_FORMAT
    trained_on: str = ""
    encoder: str = "scratch"  # or "efficientnet-lite0" (LiteUNet; `widths` then unused)

    def to_json(self) -> str:
        return json.dumps(dataclasses.asdict(self))

    @classmethod
    def from_dict(cls, data: dict, source: str) -> "ModelMeta":
        try:
            meta = cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in data.items()})
        except TypeError as err:
            raise ModelError(f"{source}: metadata is not riskland's ({err})") from None
        if meta.format != MODEL_FORMAT:
            raise ModelError(f"{source}: model format {meta.format!r}, this riskland reads {MODEL_FORMAT!r}")
        if meta.encoder not in ENCODERS:
            raise ModelError(f"{source}: encoder {meta.encoder!r}, this riskland knows {', '.join(ENCODERS)}")
        if meta.classes != CLASS_NAMES:
            raise ModelError(
                f"{source}: trained for classes {list(meta.classes)}, but riskland's class set is {list(CLASS_NAMES)}"
            )
        return meta


ENCODERS = ("scratch", "efficientnet-lite0")


# A runner maps a blob to class ids and, where the graph has it, the winning class's probability.
Runner = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray | None]]
