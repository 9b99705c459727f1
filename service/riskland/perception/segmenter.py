"""The network segmenter: weights in, class and risk images out.

A model file is either a riskland checkpoint (`torch.save` of the state_dict with its metadata:
class set, input size, normalisation, widths) or TorchScript with the same metadata as an extra
file, or ONNX with it in the model's metadata. Loading checks the metadata against this
riskland's class set, so a model trained for another class set is refused rather than silently
misread. Inference resizes the frame to the network's input, runs the classifier graph
(normalisation, network, argmax) with a set number of threads, and resizes the class ids back
with nearest neighbour: no Python work per pixel.

A segmenter given `min_confidence` makes its risk confidence-aware: where the winning class's
probability is below it, the pixel's risk is raised to `unsure_level` (never lowered), so the
network's doubt keeps the vehicle away rather than reading as the likeliest class. The
probability is an optional second output of the graph: it cost 2.3 ms a frame (7.5 → 9.8 ms),
so only exports asked for it carry it.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import cv2
import numpy as np

from riskland.errors import RisklandError
from riskland.perception.classes import NO_GROUND, load_risk_table, risk_lut
from riskland.perception.model_meta import ModelError, ModelMeta, Runner
from riskland.risk.memory import MAX_LEVEL, UNKNOWN


def confidence_aware_risk(risk: np.ndarray, confidence: np.ndarray, min_confidence: float, unsure_level: int) -> np.ndarray:
    """`risk`, raised to at least `unsure_level` wherever `confidence` is below `min_confidence`."""
    return np.where(confidence < min_confidence, np.maximum(risk, np.uint8(unsure_level)), risk)


def _open_onnx(path: Path, threads: int) -> tuple[Runner, ModelMeta]:
    import onnxruntime

    options = onnxruntime.SessionOptions()
    options.intra_op_num_threads = threads
    options.inter_op_num_threads = 1
    # Idle workers that spin steal the cores from the landing core's OpenCV work right after each
    # frame (a 2-thread blur measured 5.1 ms beside spinning workers, 3.1 ms without).
    options.add_session_config_entry("session.intra_op.allow_spinning", "0")
    try:
        session = onnxruntime.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
    except Exception as err:  # onnxruntime raises its own exception types for a bad file
        raise ModelError(f"{path}: not a readable ONNX model ({str(err).splitlines()[0][:200]})") from None
    meta_json = session.get_modelmeta().custom_metadata_map.get("meta.json")
    if not meta_json:
        raise ModelError(f"{path}: ONNX without riskland metadata (export it with `riskland export`)")
    name = session.get_inputs()[0].name

    def run(blob: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        ids, *confidence = session.run(None, {name: blob})
        return ids, confidence[0] if confidence else None

    return run, ModelMeta.from_dict(json.loads(meta_json), str(path))


def _open_torch(path: Path, threads: int, trace: bool, confidence: bool) -> tuple[Runner, ModelMeta]:
    """TorchScript (`.ts`) or a riskland checkpoint (`.pt`, traced unless `trace` is off)."""
    import torch

    from riskland.perception.torch_model import Classifier, load_model, open_torchscript, torch_runner, traced

    torch.set_num_threads(threads)
    if zipfile.is_zipfile(path) and "constants.pkl" in "".join(zipfile.ZipFile(path).namelist()):
        return open_torchscript(path)
    model, meta = load_model(path)
    return torch_runner(traced(model, meta, confidence) if trace else Classifier(model, meta, confidence)), meta


def _to_frame(labels: np.ndarray, image_bgr: np.ndarray) -> np.ndarray:
    """Network-sized labels (ids or risk levels) at the frame's size, without blending values."""
    return cv2.resize(labels, image_bgr.shape[1::-1], interpolation=cv2.INTER_NEAREST)


class NetworkSegmenter:
    """Classes and risk for camera frames, from a riskland checkpoint (`.pt`, traced here unless
    `trace` is off), TorchScript (`.ts`) or ONNX (`.onnx`, run by onnxruntime: the fastest).
    A `min_confidence` above 0 makes the risk confidence-aware (see the module's note)."""

    def __init__(
        self, path: str | Path, risk_table: str | Path | None = None, threads: int = 2, trace: bool = True,
        min_confidence: float = 0.0, unsure_level: int = 3,
    ) -> None:
        if not 0 <= min_confidence <= 1:
            raise RisklandError(f"min_confidence: must be 0..1, got {min_confidence}")
        if not 0 <= unsure_level <= MAX_LEVEL:
            raise RisklandError(f"unsure_level: must be 0..{MAX_LEVEL}, got {unsure_level}")
        self.path = Path(path)
        if not self.path.is_file():
            raise ModelError(f"{self.path}: no such model file")
        if self.path.suffix == ".onnx":
            self._run, self.meta = _open_onnx(self.path, threads)
        else:
            self._run, self.meta = _open_torch(self.path, threads, trace, min_confidence > 0)
        self.name = f"unet ({self.path.name})"
        self.lut = risk_lut(load_risk_table(risk_table))
        self.min_confidence, self.unsure_level = min_confidence, unsure_level
        if min_confidence > 0 and self._run(np.zeros((1, 3, *self.meta.input_hw), np.float32))[1] is None:
            raise ModelError(
                f"{self.path}: this export gives no confidence, so min_confidence {min_confidence} cannot be applied; "
                "export the checkpoint again with `riskland export --with-confidence`"
            )

    def ids(self, blob: np.ndarray) -> np.ndarray:
        """Class ids (N×h×w uint8) of a float32 RGB blob at the network's input size."""
        return self._run(blob)[0]

    def _read(self, image_bgr: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        if image_bgr.ndim != 3 or image_bgr.shape[2] != 3 or image_bgr.dtype != np.uint8:
            raise ValueError(f"expected a BGR uint8 image, got {image_bgr.dtype} {image_bgr.shape}")
        h, w = self.meta.input_hw
        # One call resizes, scales to 0..1, swaps BGR to RGB and lays out NCHW (0.7 ms at 640×360).
        ids, confidence = self._run(cv2.dnn.blobFromImage(image_bgr, 1.0 / 255.0, (w, h), swapRB=True))
        return ids[0], None if confidence is None else confidence[0]

    def classes(self, image_bgr: np.ndarray) -> np.ndarray:
        """Class ids (uint8) at the frame's size."""
        return _to_frame(self._read(image_bgr)[0], image_bgr)

    def _risk(self, ids: np.ndarray, confidence: np.ndarray | None) -> np.ndarray:
        risk = cv2.LUT(ids, self.lut)
        if self.min_confidence > 0:
            risk = confidence_aware_risk(risk, confidence, self.min_confidence, self.unsure_level)
        return risk

    def classes_and_risk(self, image_bgr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Class ids and risk levels (both uint8) at the frame's size."""
        ids, confidence = self._read(image_bgr)
        return _to_frame(ids, image_bgr), _to_frame(self._risk(ids, confidence), image_bgr)

    def risk_image(self, image_bgr: np.ndarray) -> np.ndarray:
        """Risk levels (uint8) at the frame's size."""
        return _to_frame(self._risk(*self._read(image_bgr)), image_bgr)

    def risk(self, view) -> np.ndarray:
        """The emulation loop's segmenter interface: risk of a scene view, from its pixels only.
        Where the view shows no ground (outside the scene) it stays UNKNOWN; a real camera's
        frame has no such pixels."""
        risk = self.risk_image(view.image)
        if view.labels is not None:
            risk[view.labels == NO_GROUND] = UNKNOWN
        return risk
