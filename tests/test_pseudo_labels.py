"""Pseudo-labels: a network's confident classes of unlabelled frames, written as training masks."""

from pathlib import Path

import cv2
import numpy as np
import torch

from riskland.cli import main
from riskland.perception.classes import Cls
from riskland.training.data import load_image_mask_folder
from riskland.perception.encodings import IGNORE
from riskland.training.pseudo_labels import pseudo_label
from riskland.perception.model_meta import ModelMeta
from riskland.perception.torch_model import save_checkpoint
from riskland.perception.unet import UNet

WIDTHS = (8, 16, 32, 64)
META = ModelMeta(input_hw=(64, 96), widths=WIDTHS)


def _model(sure_of: Cls | None = None) -> UNet:
    torch.manual_seed(0)
    model = UNet(len(Cls), WIDTHS)
    if sure_of is not None:  # a head that answers one class whatever it sees
        with torch.no_grad():
            model.head.weight.zero_()
            model.head.bias.fill_(-10.0)
            model.head.bias[int(sure_of)] = 10.0
    return model.eval()


def _frame(h: int = 150, w: int = 210) -> np.ndarray:
    return np.random.default_rng(1).integers(0, 255, (h, w, 3), dtype=np.uint8)


class _Recorder(torch.nn.Module):
    """Sure of grass everywhere, and notes the size of what it was given."""

    def __init__(self) -> None:
        super().__init__()
        self.seen: list[tuple[int, ...]] = []

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        self.seen.append(tuple(x.shape))
        logits = torch.full((x.shape[0], len(Cls), *x.shape[2:]), -10.0)
        logits[:, int(Cls.GRASS)] = 10.0
        return logits


def test_frames_are_read_at_the_ground_scale_asked_for_and_labelled_at_their_own() -> None:
    recorder = _Recorder()
    label = pseudo_label(recorder, META, _frame(150, 210), metres_per_pixel=0.04, gsd_m=0.08)
    assert recorder.seen[0] == (1, 3, 128, 128)  # 75 × 105 network pixels, padded to the coarsest level
    assert len(recorder.seen) == 4  # one read per flip
    assert label.labels.shape == (150, 210) and (label.labels == Cls.GRASS).all() and label.kept == 1.0


def test_only_confident_pixels_are_kept() -> None:
    model, frame = _model(), _frame()
    loose = pseudo_label(model, META, frame, 0.08, confidence=0.01)
    strict = pseudo_label(model, META, frame, 0.08, confidence=0.99)
    assert loose.kept == 1.0 and strict.kept < 0.05  # an untrained network is sure of nothing
    sure = strict.labels != IGNORE
    assert (strict.labels[sure] == loose.labels[sure]).all()  # the threshold only drops pixels


def test_reading_over_the_flips_makes_labels_turn_with_the_frame() -> None:
    model, frame = _model(), _frame(128, 192)  # a multiple of the coarsest level: no padding
    label = pseudo_label(model, META, frame, 0.08, confidence=0.01).labels
    flipped = pseudo_label(model, META, np.ascontiguousarray(frame[::-1, ::-1]), 0.08, confidence=0.01).labels
    assert (flipped[::-1, ::-1] == label).mean() > 0.999


def test_the_command_writes_a_dataset_that_training_reads(tmp_path: Path) -> None:
    frames = tmp_path / "frames"
    frames.mkdir()
    cv2.imwrite(str(frames / "a.png"), _frame())
    save_checkpoint(tmp_path / "model.pt", _model(Cls.TREE), META)
    out = tmp_path / "pseudo"
    assert main(["pseudo-label", str(tmp_path / "model.pt"), "--images", f"{frames}:0.04", "--out", str(out)]) == 0
    (pair,) = load_image_mask_folder(out / "frames", "riskland", 0.04)
    assert pair.image.shape[:2] == (150, 210) and (pair.labels == Cls.TREE).all()
    assert main(["pseudo-label", str(tmp_path / "model.pt"), "--images", f"{frames}:0.04", "--out", str(out), "--confidence", "1.5"]) == 2
    assert main(["pseudo-label", str(tmp_path / "missing.pt"), "--images", f"{frames}:0.04", "--out", str(out)]) == 2


def test_two_folders_of_one_name_are_refused_before_anything_is_written(tmp_path: Path) -> None:
    for parent in ("a", "b"):
        (tmp_path / parent / "frames").mkdir(parents=True)
        cv2.imwrite(str(tmp_path / parent / "frames" / "x.png"), _frame())
    save_checkpoint(tmp_path / "model.pt", _model(Cls.TREE), META)
    args = ["pseudo-label", str(tmp_path / "model.pt"), "--out", str(tmp_path / "out")]
    assert main([*args, "--images", f"{tmp_path / 'a' / 'frames'}:0.04", "--images", f"{tmp_path / 'b' / 'frames'}:0.05"]) == 2
    assert not (tmp_path / "out").exists()
