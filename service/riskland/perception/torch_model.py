"""The network in torch: building it from its metadata, checkpoints, the classifier graph
(normalisation, network, argmax) and its TorchScript and ONNX exports. Training and `riskland
export` need it; the daemon, which runs the ONNX export, does not import torch at all."""

from __future__ import annotations

import dataclasses
import json
import warnings
from pathlib import Path

import numpy as np
import torch

from riskland.perception.lite_unet import LiteUNet
from riskland.perception.model_meta import MODEL_FORMAT, ModelError, ModelMeta, Runner
from riskland.perception.unet import UNet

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


def traced(model: Network, meta: ModelMeta, confidence: bool = False) -> torch.jit.ScriptModule:
    h, w = meta.input_hw
    with torch.inference_mode():
        return torch.jit.freeze(torch.jit.trace(Classifier(model, meta, confidence).eval(), torch.zeros(1, 3, h, w)))


def open_torchscript(path: Path) -> tuple[Runner, ModelMeta]:
    extra = {"meta.json": ""}
    try:
        module = torch.jit.load(str(path), map_location="cpu", _extra_files=extra)
    except RuntimeError as err:
        raise ModelError(f"{path}: not a readable TorchScript model ({str(err).splitlines()[0]})") from None
    if not extra["meta.json"]:
        raise ModelError(f"{path}: TorchScript without riskland metadata (export it with `riskland export`)")
    return torch_runner(module), ModelMeta.from_dict(json.loads(extra["meta.json"]), str(path))


def torch_runner(module: torch.nn.Module) -> Runner:
    def run(blob: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        with torch.inference_mode():
            out = module(torch.from_numpy(blob))
        return (out[0].numpy(), out[1].numpy()) if isinstance(out, tuple) else (out.numpy(), None)

    return run


def export_torchscript(model: Network, meta: ModelMeta, path: str | Path, confidence: bool = False) -> None:
    """The traced and frozen classifier graph (with the confidence output if asked), carrying the
    metadata as `meta.json`."""
    torch.jit.save(traced(model, meta, confidence), str(path), _extra_files={"meta.json": meta.to_json()})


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
