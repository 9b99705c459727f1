"""Training the U-Net: seeded, checkpointed, resumable, with a progress bar.

The real training runs outside CI (its exact command is in models/MODEL_CARD.md); CI runs a few
steps of it as a smoke test that must lower the loss.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from riskland.perception.classes import Cls
from riskland.training.data import LabelledImage, SampleSpec, SyntheticViews, cut_objects, samples
from riskland.errors import RisklandError
from riskland.perception.model_meta import DEFAULT_WIDTHS, ModelMeta
from riskland.perception.torch_model import build_network, load_model, save_checkpoint
from riskland.perception.unet import UNet
from riskland.training.imagenet import load_imagenet_encoder
from riskland.training.losses import set_aware_cross_entropy
from riskland.training.pretrain import load_pretrained
from riskland.training.tensors import to_tensors

# Rare and critical classes weigh more: missing a person costs more than missing a lawn.
_CLASS_WEIGHT = {Cls.VEHICLE: 3.0, Cls.PERSON: 4.0, Cls.BIKE: 4.0, Cls.OBSTACLE: 2.0}


def class_weights() -> torch.Tensor:
    weights = torch.ones(len(Cls))
    for cls, w in _CLASS_WEIGHT.items():
        weights[int(cls)] = w
    return weights


@dataclass(frozen=True)
class TrainConfig:
    steps: int = 3000
    batch: int = 12
    lr: float = 3e-3
    weight_decay: float = 1e-4
    input_hw: tuple[int, int] = (192, 320)
    widths: tuple[int, ...] = DEFAULT_WIDTHS
    real_share: float = 0.5
    paste_share: float = 0.5  # samples given real objects cut from the real pairs
    woods: float = 0.3  # of the synthetic scenes' lawn lots (SyntheticViews)
    street_trees: float = 0.5
    seed: int = 0
    threads: int = 2
    checkpoint_every: int = 200
    init: str = ""  # weights from `riskland pretrain` to start from (all but the head)
    finetune: str = ""  # a trained riskland model to start from, whole: same network, new data
    encoder: str = "scratch"  # or "efficientnet-lite0", started from ImageNet (`training/imagenet.py`)
    extra_share: float = 0.0  # of the real samples, drawn from the `extra` images
    balance: str = "source"  # how real images are drawn: each source alike, or each image alike
    source_shares: tuple[tuple[str, float], ...] = ()  # (source, share of the real samples) fixed; the rest alike


def train(
    config: TrainConfig,
    out_dir: str | Path,
    real: list[LabelledImage],
    synthetic: bool = True,
    resume: bool = False,
    progress: bool = True,
    trained_on: str = "",
    extra: list[LabelledImage] | None = None,
) -> list[float]:
    """Train and write `out_dir/checkpoint.pt` (resumable) and `out_dir/model.pt` (weights and
    metadata only). Returns the loss of every step run. `extra` images (pseudo-labelled, say)
    make `config.extra_share` of the real samples, and give no objects to paste."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    random.seed(config.seed)
    meta = ModelMeta(input_hw=config.input_hw, widths=config.widths, trained_on=trained_on, encoder=config.encoder)
    model = build_network(meta)
    if config.finetune and not (resume and (out / "checkpoint.pt").is_file()):
        start, start_meta = load_model(config.finetune)
        # The input size may change: the network is fully convolutional, so its weights fit any size.
        if (start_meta.widths, start_meta.encoder) != (meta.widths, meta.encoder):
            raise RisklandError(
                f"--finetune: {config.finetune} is a {start_meta.encoder} network of widths {start_meta.widths}, "
                f"training asks for {meta.encoder}, {meta.widths}"
            )
        model.load_state_dict(start.state_dict())
    elif config.init:
        if not isinstance(model, UNet):
            raise RisklandError(f"--init: `riskland pretrain` weights are for the scratch U-Net, not the {config.encoder} encoder")
        load_pretrained(config.init, model)
    elif config.encoder == "efficientnet-lite0" and not (resume and (out / "checkpoint.pt").is_file()):
        load_imagenet_encoder(model)  # type: ignore[arg-type]
    optimiser = torch.optim.AdamW(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    warmup = max(1, config.steps // 20)
    schedule = torch.optim.lr_scheduler.LambdaLR(
        optimiser, lambda k: min(1.0, (k + 1) / warmup) * 0.5 * (1.0 + math.cos(math.pi * min(k, config.steps) / config.steps))
    )
    start, losses = 0, []
    checkpoint_path = out / "checkpoint.pt"
    if resume and checkpoint_path.is_file():
        state = torch.load(str(checkpoint_path), map_location="cpu", weights_only=False)
        model.load_state_dict(state["state_dict"])
        optimiser.load_state_dict(state["optimiser"])
        schedule.load_state_dict(state["schedule"])
        start, losses = state["step"], state["losses"]
        torch.set_rng_state(state["torch_rng"])
    weights = class_weights()
    spec = SampleSpec(input_hw=config.input_hw)
    # The data stream is re-seeded from the step, so a resumed run sees fresh samples.
    synthetic_views = SyntheticViews(spec, seed=config.seed, woods=config.woods, street_trees=config.street_trees) if synthetic else None
    stream = samples(real, synthetic_views, spec, config.seed * 100003 + start, config.real_share, cut_objects(real), config.paste_share,
        extra, config.extra_share, config.balance, dict(config.source_shares))
    model.train()
    bar = tqdm(range(start, config.steps), desc="training", unit="step", initial=start, total=config.steps, disable=not progress)
    for step in bar:
        x, y = to_tensors([next(stream) for _ in range(config.batch)], meta)
        loss = set_aware_cross_entropy(model(x), y, weights)
        optimiser.zero_grad(set_to_none=True)
        loss.backward()
        optimiser.step()
        schedule.step()
        losses.append(loss.item())
        bar.set_postfix(loss=f"{np.mean(losses[-20:]):.3f}")
        if (step + 1) % config.checkpoint_every == 0 or step + 1 == config.steps:
            save_checkpoint(checkpoint_path, model, meta, {
                "optimiser": optimiser.state_dict(), "schedule": schedule.state_dict(), "step": step + 1,
                "losses": losses, "torch_rng": torch.get_rng_state(), "train_config": repr(config),
            })
    model.eval()
    save_checkpoint(out / "model.pt", model, replace(meta))
    return losses
