"""The network segmenter: weights in, class and risk images out.

A model file is either a riskland checkpoint (`torch.save` of the state_dict with its metadata:
class set, input size, normalisation, widths) or TorchScript with the same metadata as an extra
file. Loading checks the metadata against this riskland's class set, so a model trained for
another class set is refused rather than silently misread. Inference resizes the frame to the
network's input, runs under `torch.inference_mode` with a set number of threads, takes the
argmax at the network's resolution and resizes the class ids back with nearest neighbour: no
Python work per pixel.
"""

from __future__ import annotations

import dataclasses
import json
import zipfile
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch

from riskland.errors import RisklandError
from riskland.perception.classes import NO_GROUND, Cls, load_risk_table, risk_lut
from riskland.perception.unet import UNet
from riskland.risk.memory import UNKNOWN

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
    widths: tuple[int, ...] = (16, 32, 64, 128)
    format: str = MODEL_FORMAT
    trained_on: str = ""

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
        if meta.classes != CLASS_NAMES:
            raise ModelError(
                f"{source}: trained for classes {list(meta.classes)}, but riskland's class set is {list(CLASS_NAMES)}"
            )
        return meta


def save_checkpoint(path: str | Path, model: UNet, meta: ModelMeta, extra: dict | None = None) -> None:
    """The model's weights with its metadata (and, for training, anything in `extra`)."""
    torch.save({"format": MODEL_FORMAT, "meta": dataclasses.asdict(meta), "state_dict": model.state_dict(), **(extra or {})}, str(path))


def _read(path: Path) -> tuple[torch.nn.Module, ModelMeta]:
    if not path.is_file():
        raise ModelError(f"{path}: no such model file")
    if zipfile.is_zipfile(path) and "constants.pkl" in "".join(zipfile.ZipFile(path).namelist()):
        extra = {"meta.json": ""}
        try:
            module = torch.jit.load(str(path), map_location="cpu", _extra_files=extra)
        except RuntimeError as err:
            raise ModelError(f"{path}: not a readable TorchScript model ({str(err).splitlines()[0]})") from None
        if not extra["meta.json"]:
            raise ModelError(f"{path}: TorchScript without riskland metadata (export it with `riskland export`)")
        return module, ModelMeta.from_dict(json.loads(extra["meta.json"]), str(path))
    try:
        checkpoint = torch.load(str(path), map_location="cpu", weights_only=True)
    except Exception as err:  # torch raises many types for a damaged file
        raise ModelError(f"{path}: not a readable model file ({type(err).__name__}: {str(err).splitlines()[0][:200]})") from None
    if not isinstance(checkpoint, dict) or "state_dict" not in checkpoint or "meta" not in checkpoint:
        raise ModelError(f"{path}: not a riskland model (no state_dict with metadata)")
    meta = ModelMeta.from_dict(checkpoint["meta"], str(path))
    model = UNet(len(meta.classes), meta.widths)
    try:
        model.load_state_dict(checkpoint["state_dict"])
    except RuntimeError as err:
        raise ModelError(f"{path}: weights do not fit a U-Net of widths {meta.widths} ({str(err).splitlines()[0]})") from None
    return model.eval(), meta


def load_model(path: str | Path) -> tuple[torch.nn.Module, ModelMeta]:
    """A model and its metadata from a checkpoint or TorchScript file."""
    return _read(Path(path))


class NetworkSegmenter:
    """Classes and risk for camera frames, from a trained model."""

    def __init__(self, path: str | Path, risk_table: str | Path | None = None, threads: int = 2, trace: bool = True) -> None:
        torch.set_num_threads(threads)
        self.path = Path(path)
        model, self.meta = load_model(self.path)
        self.name = f"unet ({self.path.name})"
        h, w = self.meta.input_hw
        if trace and not isinstance(model, torch.jit.ScriptModule):
            with torch.inference_mode():
                model = torch.jit.freeze(torch.jit.trace(model, torch.zeros(1, 3, h, w)))
        self.model = model
        self.lut = risk_lut(load_risk_table(risk_table))
        self._mean = torch.tensor(self.meta.mean_rgb).view(1, 3, 1, 1)
        self._std = torch.tensor(self.meta.std_rgb).view(1, 3, 1, 1)

    def _tensor(self, image_bgr: np.ndarray) -> torch.Tensor:
        h, w = self.meta.input_hw
        # One call resizes, scales to 0..1, swaps BGR to RGB and lays out NCHW (0.7 ms at 640×360).
        blob = cv2.dnn.blobFromImage(image_bgr, 1.0 / 255.0, (w, h), swapRB=True)
        return torch.from_numpy(blob).sub_(self._mean).div_(self._std)

    def classes(self, image_bgr: np.ndarray) -> np.ndarray:
        """Class ids (uint8) at the frame's size."""
        if image_bgr.ndim != 3 or image_bgr.shape[2] != 3 or image_bgr.dtype != np.uint8:
            raise ValueError(f"expected a BGR uint8 image, got {image_bgr.dtype} {image_bgr.shape}")
        with torch.inference_mode():
            logits = self.model(self._tensor(image_bgr))
        # max(0) gives the indices too, ten times faster than argmax(0) across a CHW tensor.
        ids = logits[0].max(0).indices.to(torch.uint8).numpy()
        return cv2.resize(ids, image_bgr.shape[1::-1], interpolation=cv2.INTER_NEAREST)

    def risk_image(self, image_bgr: np.ndarray) -> np.ndarray:
        return cv2.LUT(self.classes(image_bgr), self.lut)

    def risk(self, view) -> np.ndarray:
        """The emulation loop's segmenter interface: risk of a scene view, from its pixels only.
        Where the view shows no ground (outside the scene) it stays UNKNOWN."""
        risk = self.risk_image(view.image)
        risk[view.labels == NO_GROUND] = UNKNOWN
        return risk


def export_torchscript(model: UNet, meta: ModelMeta, path: str | Path) -> None:
    """Traced and frozen TorchScript, carrying the metadata as `meta.json`."""
    h, w = meta.input_hw
    with torch.inference_mode():
        traced = torch.jit.freeze(torch.jit.trace(model.eval(), torch.zeros(1, 3, h, w)))
    torch.jit.save(traced, str(path), _extra_files={"meta.json": meta.to_json()})
