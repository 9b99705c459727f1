"""The ESPNetv2 Cityscapes teacher: its weights load exactly, it gives probabilities at the
image's size, a bad file is named, and its classes map into riskland's."""

from pathlib import Path

import numpy as np
import pytest
import torch
from riskland.perception.classes import Cls
from riskland.perception.model_meta import ModelError
from riskland.perception.encodings import IGNORE
from riskland.training.teacher import (
    CITYSCAPES_CLASSES,
    CITYSCAPES_TO_RISKLAND,
    WIDTHS,
    ESPNetv2Seg,
    load_teacher,
    teacher_probs,
    to_riskland,
)

WEIGHTS = Path(__file__).resolve().parents[2] / "shared" / "pretrained" / "espnetv2"
SMALL = WEIGHTS / "espnetv2_s_0.5_city_1024x512.pth"
needs_weights = pytest.mark.skipif(not SMALL.is_file(), reason="../shared/pretrained/espnetv2 is not beside this checkout")


@needs_weights
def test_the_half_width_weights_load_strictly_with_the_documented_size() -> None:
    model = load_teacher(SMALL)  # load_teacher loads with strict=True
    assert model.widths == WIDTHS[0.5]
    assert sum(p.numel() for p in model.parameters()) == 80342
    assert sum(p.numel() for p in model.base_net.parameters()) == 62354
    assert not model.training


@needs_weights
def test_probabilities_come_back_at_the_image_size_and_sum_to_one() -> None:
    model = load_teacher(SMALL)
    image = np.random.default_rng(0).integers(0, 256, (70, 100, 3), np.uint8)  # not a multiple of 16
    probs = teacher_probs(model, image, threads=1)
    assert probs.shape == (20, 70, 100)
    assert probs.dtype == np.float32
    assert np.allclose(probs.sum(0), 1.0, atol=1e-4)
    assert (probs >= 0).all()
    resized = teacher_probs(model, image, width=64, threads=1)
    assert resized.shape == (20, 70, 100)
    labels = to_riskland(probs, min_confidence=0.9)
    assert labels.shape == (70, 100) and labels.dtype == np.uint8


def test_the_network_refuses_sizes_off_its_stride() -> None:
    model = ESPNetv2Seg((16, 32, 64, 128)).eval()
    with torch.no_grad():
        assert model(torch.zeros(1, 3, 32, 48)).shape == (1, 20, 32, 48)
        with pytest.raises(ValueError, match="multiple of 16"):
            model(torch.zeros(1, 3, 30, 48))


def test_a_missing_or_wrong_file_is_named(tmp_path: Path) -> None:
    missing = tmp_path / "none.pth"
    with pytest.raises(ModelError, match="none.pth"):
        load_teacher(missing)
    corrupt = tmp_path / "corrupt.pth"
    corrupt.write_bytes(b"not a torch file")
    with pytest.raises(ModelError, match="corrupt.pth"):
        load_teacher(corrupt)
    other = tmp_path / "other.pth"
    torch.save({"conv.weight": torch.zeros(4, 3, 3, 3)}, other)
    with pytest.raises(ModelError, match="other.pth.*not an ESPNetv2"):
        load_teacher(other)
    truncated = tmp_path / "truncated.pth"
    state = ESPNetv2Seg((16, 32, 64, 128)).state_dict()
    del state["bu_dec_l2.stages.0.weight"]
    torch.save(state, truncated)
    with pytest.raises(ModelError, match="truncated.pth.*do not fit"):
        load_teacher(truncated)


def test_every_cityscapes_output_maps_into_riskland_or_ignore() -> None:
    assert len(CITYSCAPES_CLASSES) == 20
    assert sorted(CITYSCAPES_TO_RISKLAND) == list(range(20))
    known = {int(c) for c in Cls} | {IGNORE}
    assert set(CITYSCAPES_TO_RISKLAND.values()) <= known
    by_name = dict(zip(CITYSCAPES_CLASSES, (CITYSCAPES_TO_RISKLAND[i] for i in range(20))))
    assert by_name["road"] == Cls.PAVED and by_name["vegetation"] == Cls.TREE and by_name["terrain"] == Cls.GRASS
    assert by_name["sky"] == IGNORE and by_name["background"] == IGNORE
    assert by_name["rider"] == Cls.PERSON and by_name["bicycle"] == Cls.BIKE and by_name["bus"] == Cls.VEHICLE


@needs_weights
def test_evaluate_scores_the_teacher_as_it_scores_a_riskland_model(tmp_path: Path) -> None:
    import json

    from riskland.cli import main

    out = tmp_path / "teacher.json"
    assert main(["evaluate", str(SMALL), "--teacher", "--synthetic", "2", "--threads", "1", "--json", str(out)]) == 0
    scores = json.loads(out.read_text())["synthetic"]
    assert scores["pixels"] == 2 * 320 * 640 and 0.0 <= scores["high_risk_iou"] <= 1.0  # a 1:2 window of each 640×360 view
    assert set(scores["class_iou"]) <= {c.name.lower() for c in Cls}
    assert main(["evaluate", str(SMALL), "--teacher", "--min-confidence", "0.5", "--synthetic", "1"]) == 2
