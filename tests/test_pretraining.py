"""Self-supervised pretraining: masked-patch inpainting, and starting training from it."""

from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from riskland.cli import main
from riskland.errors import RisklandError
from riskland.perception.classes import Cls
from riskland.training.data import SampleSpec, load_unlabelled, real_sample
from riskland.training.pretrain import PretrainConfig, inpainting_loss, load_pretrained, patch_mask, pretrain
from riskland.perception.model_meta import ModelMeta
from riskland.training.tensors import to_tensors
from riskland.perception.unet import UNet

TINY = PretrainConfig(steps=40, batch=4, lr=3e-3, input_hw=(64, 96), widths=(8, 16, 32), patch_px=16)


def _blocks(path: Path, seed: int) -> None:
    """A ground of lots and roofs: edges and fills that context predicts."""
    rng = np.random.default_rng(seed)
    image = np.full((400, 400, 3), 90, np.uint8)
    for _ in range(60):
        x, y = (int(v) for v in rng.integers(0, 360, 2))
        w, h = (int(v) for v in rng.integers(15, 60, 2))
        cv2.rectangle(image, (x, y), (x + w, y + h), tuple(int(c) for c in rng.integers(0, 255, 3)), -1)
    cv2.imwrite(str(path), image)


@settings(max_examples=25, deadline=None)
@given(st.integers(1, 4), st.integers(8, 40), st.integers(8, 40), st.integers(4, 16), st.floats(0.0, 1.0), st.integers(0, 2**31))
def test_the_mask_blanks_whole_patches_at_about_the_share_asked(batch: int, h: int, w: int, patch: int, share: float, seed: int) -> None:
    mask = patch_mask(batch, (h, w), patch, share, np.random.default_rng(seed)).numpy()
    assert mask.shape == (batch, 1, h, w) and set(np.unique(mask)) <= {0.0, 1.0}
    for y in range(0, h, patch):
        for x in range(0, w, patch):
            cell = mask[:, :, y : y + patch, x : x + patch]
            assert (cell == cell[:, :, :1, :1]).all()  # a patch is blanked whole or not at all
    if share in (0.0, 1.0):
        assert (mask == share).all()


def test_a_big_mask_share_blanks_about_that_share() -> None:
    mask = patch_mask(64, (192, 320), 32, 0.5, np.random.default_rng(0)).numpy()
    assert 0.45 < mask.mean() < 0.55


def test_pretraining_learns_to_paint_the_blanks_and_training_starts_from_it(tmp_path: Path) -> None:
    for i in range(3):
        _blocks(tmp_path / f"{i}.png", i)
    images = load_unlabelled(tmp_path, 0.05)
    assert len(images) == 3
    spec = SampleSpec(input_hw=TINY.input_hw)
    rng = np.random.default_rng(999)
    x, _ = to_tensors([real_sample(images[i % 3], spec, rng) for i in range(16)], ModelMeta(input_hw=TINY.input_hw, widths=TINY.widths))
    mask = patch_mask(16, TINY.input_hw, TINY.patch_px, TINY.mask_share, rng)
    torch.manual_seed(TINY.seed)
    before = UNet(3, TINY.widths)  # the weights pretraining starts from
    losses = pretrain(TINY, tmp_path / "pre.pt", images, progress=False)
    assert len(losses) == TINY.steps
    after = UNet(3, TINY.widths)
    after.load_state_dict(torch.load(str(tmp_path / "pre.pt"), weights_only=True)["state_dict"])
    with torch.no_grad():  # batch statistics, as in training: running ones lag after a few steps
        assert float(inpainting_loss(after.train(), x, mask)) < 0.9 * float(inpainting_loss(before.train(), x, mask))

    model = UNet(len(Cls), TINY.widths)
    head = model.head.weight.detach().clone()
    load_pretrained(tmp_path / "pre.pt", model)
    stored = torch.load(str(tmp_path / "pre.pt"), weights_only=True)["state_dict"]
    assert torch.equal(model.stem[0][0].weight, stored["stem.0.0.weight"])
    assert torch.equal(model.up[0][1][1].running_mean, stored["up.0.1.1.running_mean"])
    assert torch.equal(model.head.weight, head)  # the head has other classes: left as it was

    with pytest.raises(RisklandError, match="widths"):
        load_pretrained(tmp_path / "pre.pt", UNet(len(Cls), (8, 16, 32, 64)))
    (tmp_path / "junk.pt").write_bytes(b"not a torch file")
    with pytest.raises(RisklandError, match="not a readable pretrained weights file"):
        load_pretrained(tmp_path / "junk.pt", model)
    torch.save({"state_dict": {}}, str(tmp_path / "other.pt"))
    with pytest.raises(RisklandError, match="not a riskland pretrained"):
        load_pretrained(tmp_path / "other.pt", model)
    with pytest.raises(RisklandError, match="no such"):
        load_pretrained(tmp_path / "missing.pt", model)


def test_the_commands_pretrain_and_then_train_from_it(tmp_path: Path) -> None:
    frames = tmp_path / "frames"
    frames.mkdir()
    _blocks(frames / "a.png", 0)
    pre = tmp_path / "pre.pt"
    assert main(["pretrain", "--out", str(pre), "--images", f"{frames}:0.05", "--steps", "2", "--widths", "8", "16", "32", "64"]) == 0
    assert main(["pretrain", "--out", str(pre), "--images", str(frames)]) == 2  # no scale given
    assert main(["pretrain", "--out", str(pre), "--images", f"{tmp_path / 'none'}:0.05"]) == 2
    run = tmp_path / "run"
    args = ["train", "--out", str(run), "--steps", "1", "--batch", "2", "--widths", "8", "16", "32", "64", "--init", str(pre)]
    assert main(args) == 0
    assert f"init='{pre}'" in torch.load(str(run / "checkpoint.pt"), map_location="cpu", weights_only=False)["train_config"]
