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

import dataclasses
import json
import warnings
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch

from riskland.errors import RisklandError
from riskland.perception.classes import NO_GROUND, Cls, load_risk_table, risk_lut
from riskland.perception.lite_unet import LiteUNet
from riskland.perception.unet import DEFAULT_WIDTHS, UNet
from riskland.risk.memory import MAX_LEVEL, UNKNOWN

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
Network = UNet | LiteUNet


def build_network(meta: ModelMeta) -> Network:
    """The untrained network the metadata describes."""
    if meta.encoder == "efficientnet-lite0":
        return LiteUNet(len(meta.classes))
    return UNet(len(meta.classes), meta.widths)


def save_checkpoint(path: str | Path, model: Network, meta: ModelMeta, extra: dict | None = None) -> None:
    """The model's weights with its metadata (and, for training, anything in `extra`)."""
    torch.save({"format": MODEL_FORMAT, "meta": dataclasses.asdict(meta), "state_dict": model.state_dict(), **(extra or {})}, str(path))


class Classifier(torch.nn.Module):
    """Normalisation, the network and the argmax as one graph: an RGB blob (N×3×H×W, 0..1) in,
    uint8 class ids (N×H×W) out, and with `confidence` also the winning class's softmax
    probability (N×H×W float). Exports carry this graph, so every backend is fed and read alike."""

    def __init__(self, model: torch.nn.Module, meta: ModelMeta, confidence: bool = False) -> None:
        super().__init__()
        self.model = model.eval()
        self.confidence = confidence
        self.register_buffer("mean", torch.tensor(meta.mean_rgb).view(1, 3, 1, 1))
        self.register_buffer("std", torch.tensor(meta.std_rgb).view(1, 3, 1, 1))

    def forward(self, blob: torch.Tensor) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
        logits = self.model((blob - self.mean) / self.std)
        if not self.confidence:
            return logits.argmax(1).to(torch.uint8)
        best, ids = logits.max(1)
        # The top probability is 1 / Σ exp(l − l_max): no softmax tensor is kept.
        return ids.to(torch.uint8), 1.0 / torch.exp(logits - best.unsqueeze(1)).sum(1)


def confidence_aware_risk(risk: np.ndarray, confidence: np.ndarray, min_confidence: float, unsure_level: int) -> np.ndarray:
    """`risk`, raised to at least `unsure_level` wherever `confidence` is below `min_confidence`."""
    return np.where(confidence < min_confidence, np.maximum(risk, np.uint8(unsure_level)), risk)


def read_torch_file(path: str | Path, what: str = "model file") -> object:
    """The tensors and plain data `torch.save` wrote to `path`, or a ModelError naming the file."""
    path = Path(path)
    if not path.is_file():
        raise ModelError(f"{path}: no such {what}")
    try:
        return torch.load(str(path), map_location="cpu", weights_only=True)
    except Exception as err:  # torch raises many types for a damaged file
        raise ModelError(f"{path}: not a readable {what} ({type(err).__name__}: {str(err).splitlines()[0][:200]})") from None


def load_model(path: str | Path) -> tuple[Network, ModelMeta]:
    """The trainable network and its metadata from a riskland checkpoint."""
    checkpoint = read_torch_file(path)
    if not isinstance(checkpoint, dict) or "state_dict" not in checkpoint or "meta" not in checkpoint:
        raise ModelError(f"{path}: not a riskland model (no state_dict with metadata)")
    meta = ModelMeta.from_dict(checkpoint["meta"], str(path))
    model = build_network(meta)
    try:
        model.load_state_dict(checkpoint["state_dict"])  # copies half-precision weights into float
    except RuntimeError as err:
        shape = f"widths {meta.widths}" if meta.encoder == "scratch" else f"encoder {meta.encoder}"
        raise ModelError(f"{path}: weights do not fit a U-Net of {shape} ({str(err).splitlines()[0]})") from None
    return model.eval(), meta


# A runner maps a blob to class ids and, where the graph has it, the winning class's probability.
Runner = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray | None]]


def _traced(model: Network, meta: ModelMeta, confidence: bool = False) -> torch.jit.ScriptModule:
    h, w = meta.input_hw
    with torch.inference_mode():
        return torch.jit.freeze(torch.jit.trace(Classifier(model, meta, confidence).eval(), torch.zeros(1, 3, h, w)))


def _open_torchscript(path: Path) -> tuple[Runner, ModelMeta]:
    extra = {"meta.json": ""}
    try:
        module = torch.jit.load(str(path), map_location="cpu", _extra_files=extra)
    except RuntimeError as err:
        raise ModelError(f"{path}: not a readable TorchScript model ({str(err).splitlines()[0]})") from None
    if not extra["meta.json"]:
        raise ModelError(f"{path}: TorchScript without riskland metadata (export it with `riskland export`)")
    return _torch_runner(module), ModelMeta.from_dict(json.loads(extra["meta.json"]), str(path))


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


def _torch_runner(module: torch.nn.Module) -> Runner:
    def run(blob: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        with torch.inference_mode():
            out = module(torch.from_numpy(blob))
        return (out[0].numpy(), out[1].numpy()) if isinstance(out, tuple) else (out.numpy(), None)

    return run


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
        torch.set_num_threads(threads)
        self.path = Path(path)
        if not self.path.is_file():
            raise ModelError(f"{self.path}: no such model file")
        if self.path.suffix == ".onnx":
            self._run, self.meta = _open_onnx(self.path, threads)
        elif zipfile.is_zipfile(self.path) and "constants.pkl" in "".join(zipfile.ZipFile(self.path).namelist()):
            self._run, self.meta = _open_torchscript(self.path)
        else:
            model, self.meta = load_model(self.path)
            want = min_confidence > 0
            self._run = _torch_runner(_traced(model, self.meta, want) if trace else Classifier(model, self.meta, want))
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


def export_torchscript(model: Network, meta: ModelMeta, path: str | Path, confidence: bool = False) -> None:
    """The traced and frozen classifier graph (with the confidence output if asked), carrying the
    metadata as `meta.json`."""
    torch.jit.save(_traced(model, meta, confidence), str(path), _extra_files={"meta.json": meta.to_json()})


def export_onnx(model: Network, meta: ModelMeta, path: str | Path, confidence: bool = False) -> None:
    """The classifier graph as ONNX (any batch size; with the confidence output if asked),
    carrying the metadata as `meta.json`."""
    import onnx

    h, w = meta.input_hw
    outputs = ["ids", "confidence"] if confidence else ["ids"]
    with warnings.catch_warnings():
        # The TorchScript-based exporter needs nothing beyond torch; the new one needs onnxscript.
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(
            Classifier(model, meta, confidence).eval(), (torch.zeros(1, 3, h, w),), str(path), dynamo=False, opset_version=17,
            input_names=["blob"], output_names=outputs, dynamic_axes={name: {0: "n"} for name in ["blob", *outputs]},
        )
    graph = onnx.load(str(path))
    graph.metadata_props.add(key="meta.json", value=meta.to_json())
    onnx.save(graph, str(path))
