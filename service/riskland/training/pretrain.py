"""Self-supervised pretraining of the U-Net on unlabelled real frames: masked-patch inpainting.

Square patches of each sample are blanked and the network, with a three-channel head, learns to
paint them back from the context around them. That asks for what segmentation needs (what a
roof edge, a crown or a lane continues into) from frames nobody labelled, such as the Stanford
campus frames and the NEON tiles. `riskland train --init` then starts from these weights, all
but the head.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from riskland.errors import RisklandError
from riskland.training.data import LabelledImage, SampleSpec, augment, real_sample
from riskland.perception.model_meta import DEFAULT_WIDTHS, ModelMeta
from riskland.perception.torch_model import read_torch_file
from riskland.training.tensors import to_tensors
from riskland.perception.unet import UNet

PRETRAIN_FORMAT = "riskland-pretrain/1"


@dataclass(frozen=True)
class PretrainConfig:
    steps: int = 1500
    batch: int = 12
    lr: float = 3e-3
    weight_decay: float = 1e-4
    input_hw: tuple[int, int] = (192, 320)
    widths: tuple[int, ...] = DEFAULT_WIDTHS
    patch_px: int = 32  # a car's length at 0.15 m/px: blanks whole objects, not just texture
    mask_share: float = 0.5
    seed: int = 0
    threads: int = 2


def patch_mask(batch: int, hw: tuple[int, int], patch_px: int, share: float, rng: np.random.Generator) -> torch.Tensor:
    """N×1×H×W, 1 where a patch is blanked: `share` of the grid's cells, drawn per sample."""
    gh, gw = math.ceil(hw[0] / patch_px), math.ceil(hw[1] / patch_px)
    cells = rng.random((batch, 1, gh, gw)) < share
    mask = cells.repeat(patch_px, axis=2).repeat(patch_px, axis=3)[:, :, : hw[0], : hw[1]]
    return torch.from_numpy(mask.astype(np.float32))


def inpainting_loss(model: torch.nn.Module, x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean squared error of the painted pixels where `mask` blanked them, in normalised units."""
    error = (model(x * (1.0 - mask)) - x) ** 2 * mask
    return error.sum() / (mask.sum() * x.shape[1]).clamp(min=1.0)


def pretrain(config: PretrainConfig, out_path: str | Path, images: list[LabelledImage], progress: bool = True) -> list[float]:
    """Inpainting pretraining; writes the weights to `out_path` and returns every step's loss
    (mean squared error on the blanked pixels, in normalised units)."""
    if not images:
        raise RisklandError("pretrain: no images")
    torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    meta = ModelMeta(input_hw=config.input_hw, widths=config.widths)
    spec = SampleSpec(input_hw=config.input_hw)
    model = UNet(3, config.widths)
    optimiser = torch.optim.AdamW(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    schedule = torch.optim.lr_scheduler.OneCycleLR(optimiser, config.lr, total_steps=config.steps, pct_start=0.05)
    losses = []
    model.train()
    for _ in tqdm(range(config.steps), desc="pretraining", unit="step", disable=not progress):
        crops = []
        for _ in range(config.batch):
            image, labels = real_sample(images[int(rng.integers(len(images)))], spec, rng)
            crops.append((augment(image, rng), labels))
        x, _ = to_tensors(crops, meta)
        loss = inpainting_loss(model, x, patch_mask(config.batch, config.input_hw, config.patch_px, config.mask_share, rng))
        optimiser.zero_grad(set_to_none=True)
        loss.backward()
        optimiser.step()
        schedule.step()
        losses.append(loss.item())
    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    torch.save({"format": PRETRAIN_FORMAT, "widths": list(config.widths), "losses": losses, "state_dict": model.state_dict()}, str(out))
    return losses


def load_pretrained(path: str | Path, model: UNet) -> None:
    """Copy pretrained weights, all but the head, into `model`; refuse other widths or files."""
    state = read_torch_file(path, "pretrained weights file")
    if not isinstance(state, dict) or state.get("format") != PRETRAIN_FORMAT:
        raise RisklandError(f"{path}: not a riskland pretrained weights file (written by riskland pretrain)")
    if tuple(state["widths"]) != model.widths:
        raise RisklandError(f"{path}: pretrained with widths {tuple(state['widths'])}, training asks for {model.widths}")
    body = {k: v for k, v in state["state_dict"].items() if not k.startswith("head.")}
    model.load_state_dict(body, strict=False)
