import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from riskland.cli import main
from riskland.perception.classes import Cls
from riskland.perception.model_meta import ModelError, ModelMeta
from riskland.perception.segmenter import NetworkSegmenter, confidence_aware_risk
from riskland.perception.torch_model import Classifier, export_onnx, export_torchscript, load_model, save_checkpoint
from riskland.perception.tiling import segment_at_scale
from riskland.perception.unet import UNet

META = ModelMeta(input_hw=(64, 96), widths=(8, 16, 32, 64))


@pytest.fixture(scope="module")
def model_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    torch.manual_seed(0)
    model = UNet(len(Cls), META.widths).eval()
    for p in model.parameters():  # a random net, with a spread of classes in its argmax
        p.data.normal_(0, 0.5)
    for p in model.head.parameters():  # and of confidences: scaling the logits keeps the argmax
        p.data *= 2e-5
    path = tmp_path_factory.mktemp("model") / "m.pt"
    save_checkpoint(path, model, META)
    return path


def _images(n: int = 3) -> list[np.ndarray]:
    rng = np.random.default_rng(1)
    return [rng.integers(0, 255, (120, 200, 3), dtype=np.uint8) for _ in range(n)]


def test_the_unet_gives_logits_for_every_class_at_the_input_size() -> None:
    model = UNet(len(Cls), (8, 16, 32, 64))
    assert model(torch.zeros(2, 3, 64, 96)).shape == (2, len(Cls), 64, 96)
    assert 1e5 < sum(p.numel() for p in UNet(len(Cls)).parameters()) < 3e6  # companion-computer sized


def test_a_checkpoint_loads_back_the_same_network(model_file: Path) -> None:
    model, meta = load_model(model_file)
    assert meta == META
    eager = NetworkSegmenter(model_file, trace=False)
    traced = NetworkSegmenter(model_file, trace=True)
    for image in _images():
        ids = eager.classes(image)
        assert ids.shape == image.shape[:2] and ids.dtype == np.uint8 and ids.max() < len(Cls)
        assert (traced.classes(image) == ids).mean() > 0.999
        assert set(np.unique(eager.risk_image(image)).tolist()) <= {0, 1, 2, 3, 4}


@pytest.mark.parametrize("suffix, flag", [(".ts", "--torchscript"), (".onnx", "--onnx")])
def test_exports_agree_with_the_eager_model(model_file: Path, tmp_path: Path, suffix: str, flag: str) -> None:
    out = tmp_path / f"m{suffix}"
    assert main(["export", str(model_file), flag, str(out)]) == 0
    exported = NetworkSegmenter(out)
    assert exported.meta == META
    eager = NetworkSegmenter(model_file, trace=False)
    for image in _images():
        assert (exported.classes(image) == eager.classes(image)).mean() > 0.999
    blob = np.random.default_rng(2).random((3, 3, *META.input_hw), dtype=np.float32)
    assert (exported.ids(blob) == eager.ids(blob)).mean() > 0.999  # any batch size


def test_the_graph_gives_the_winning_class_and_its_softmax_probability(model_file: Path) -> None:
    model, meta = load_model(model_file)
    blob = torch.rand(2, 3, *meta.input_hw)
    ids, confidence = Classifier(model, meta, confidence=True)(blob)
    assert torch.equal(Classifier(model, meta)(blob), ids)  # without it, the ids alone
    with torch.inference_mode():
        probs = torch.softmax(model((blob - torch.tensor(meta.mean_rgb).view(1, 3, 1, 1)) / torch.tensor(meta.std_rgb).view(1, 3, 1, 1)), 1)
    assert torch.equal(ids.long(), probs.argmax(1))
    assert torch.allclose(confidence, probs.max(1).values, atol=1e-5)
    assert 1 / len(Cls) <= confidence.min() < 0.6 < confidence.max() <= 1.0  # some pixels unsure, some sure


@given(
    risk=arrays(np.uint8, (6, 7), elements=st.sampled_from([0, 1, 2, 3, 4, 255])),
    confidence=arrays(np.float32, (6, 7), elements=st.floats(0, 1, width=32)),
    min_confidence=st.floats(0, 1),
    level=st.integers(0, 4),
)
def test_confidence_aware_risk_only_ever_raises_and_only_where_unsure(risk, confidence, min_confidence, level) -> None:
    out = confidence_aware_risk(risk, confidence, min_confidence, level)
    assert out.dtype == np.uint8 and (out >= risk).all()
    sure = confidence >= min_confidence
    assert (out[sure] == risk[sure]).all()
    assert (out[~sure] >= level).all() and (out[~sure] == np.maximum(risk[~sure], level)).all()


@pytest.mark.parametrize("suffix, flag", [(".ts", "--torchscript"), (".onnx", "--onnx")])
def test_exports_carry_the_confidence_that_raises_risk(model_file: Path, tmp_path: Path, suffix: str, flag: str) -> None:
    out = tmp_path / f"m{suffix}"
    assert main(["export", str(model_file), flag, str(out), "--with-confidence"]) == 0
    plain = NetworkSegmenter(out)
    exported = NetworkSegmenter(out, min_confidence=0.6, unsure_level=4)
    eager = NetworkSegmenter(model_file, trace=False, min_confidence=0.6, unsure_level=4)
    for image in _images():
        ids, risk = exported.classes_and_risk(image)
        assert (ids == plain.classes(image)).all()
        assert (risk >= plain.risk_image(image)).all() and (risk == 4).mean() > (plain.risk_image(image) == 4).mean()
        assert (risk == eager.risk_image(image)).mean() > 0.999


@pytest.mark.parametrize("suffix, flag", [(".ts", "--torchscript"), (".onnx", "--onnx")])
def test_confidence_from_a_model_exported_without_it_is_a_clear_error(model_file: Path, tmp_path: Path, suffix: str, flag: str) -> None:
    out = tmp_path / f"plain{suffix}"
    assert main(["export", str(model_file), flag, str(out)]) == 0
    assert NetworkSegmenter(out).classes(_images(1)[0]).shape == (120, 200)
    with pytest.raises(ModelError, match=f"plain{suffix}: this export gives no confidence.*--with-confidence"):
        NetworkSegmenter(out, min_confidence=0.5)


def test_export_needs_a_target(model_file: Path) -> None:
    assert main(["export", str(model_file)]) == 2


def test_a_model_for_another_class_set_is_refused(tmp_path: Path) -> None:
    meta = dataclasses.replace(META, classes=("ground", "sky"))
    save_checkpoint(tmp_path / "other.pt", UNet(2, META.widths), meta)
    with pytest.raises(ModelError, match="trained for classes"):
        load_model(tmp_path / "other.pt")
    net = UNet(len(Cls), META.widths).eval()
    export_torchscript(net, meta, tmp_path / "other.ts")
    export_onnx(net, meta, tmp_path / "other.onnx")
    for exported in ("other.ts", "other.onnx"):
        with pytest.raises(ModelError, match="trained for classes"):
            NetworkSegmenter(tmp_path / exported)


def test_a_corrupt_onnx_file_is_a_clear_error(tmp_path: Path) -> None:
    (tmp_path / "bad.onnx").write_bytes(b"\x00garbage" * 100)
    with pytest.raises(ModelError, match="bad.onnx: not a readable ONNX model"):
        NetworkSegmenter(tmp_path / "bad.onnx")


@pytest.mark.parametrize(
    "content, message",
    [(b"\x00garbage" * 100, "not a readable model file"), (None, "no such model file"), ({"weights": 1}, "not a riskland model")],
)
def test_missing_corrupt_or_foreign_files_are_clear_errors(tmp_path: Path, content, message: str) -> None:
    path = tmp_path / "bad.pt"
    if isinstance(content, bytes):
        path.write_bytes(content)
    elif isinstance(content, dict):
        torch.save(content, str(path))
    with pytest.raises(ModelError, match=message) as err:
        load_model(path)
    assert "bad.pt" in str(err.value)


def test_weights_that_do_not_fit_the_metadata_are_refused(tmp_path: Path) -> None:
    save_checkpoint(tmp_path / "m.pt", UNet(len(Cls), META.widths), dataclasses.replace(META, widths=(16, 32, 64, 128)))
    with pytest.raises(ModelError, match="do not fit"):
        load_model(tmp_path / "m.pt")


def test_scale_aware_tiling_covers_the_whole_image(model_file: Path) -> None:
    segmenter = NetworkSegmenter(model_file)
    image = _images(1)[0]
    ids = segment_at_scale(segmenter, image, metres_per_pixel=0.04, gsd_m=0.02)  # 2x up: several tiles
    assert ids.shape == image.shape[:2]
    assert len(np.unique(ids)) > 1


class _EdgeMarker:
    """Calls the outer 8 px of every input it sees class 1, the rest class 0: so tile seams
    show wherever a tile's edge is kept."""

    meta = META

    def classes(self, image: np.ndarray) -> np.ndarray:
        ids = np.ones(image.shape[:2], np.uint8)
        ids[8:-8, 8:-8] = 0
        return ids


def test_tiles_are_stitched_from_their_centres_without_seams() -> None:
    ih, iw = META.input_hw
    image = np.zeros((ih * 3 + 37, iw * 2 + 51, 3), np.uint8)  # not a whole number of tiles
    ids = segment_at_scale(_EdgeMarker(), image, metres_per_pixel=0.08, gsd_m=0.08)
    assert ids.shape == image.shape[:2]
    inner = ids[8:-8, 8:-8]
    assert not inner.any()  # no tile edge inside the image
    assert ids[:8].all() and ids[:, -8:].all()  # the image's own edges are still segmented


def test_segment_cli_writes_mask_risk_and_overlay(model_file: Path, tmp_path: Path, capsys) -> None:
    import cv2

    cv2.imwrite(str(tmp_path / "in.png"), _images(1)[0])
    args = ["segment", str(tmp_path / "in.png"), "--model", str(model_file), "--metres-per-pixel", "0.05"]
    args += ["--out", str(tmp_path / "mask.png"), "--risk", str(tmp_path / "risk.png"), "--overlay", str(tmp_path / "ov.png")]
    assert main(args) == 0
    mask = cv2.imread(str(tmp_path / "mask.png"), cv2.IMREAD_UNCHANGED)
    risk = cv2.imread(str(tmp_path / "risk.png"), cv2.IMREAD_UNCHANGED)
    assert mask.shape == risk.shape == (120, 200) and risk.max() <= 4
    assert cv2.imread(str(tmp_path / "ov.png")).shape == (120, 200, 3)
    assert main(["segment", "--list-classes"]) == 0
    assert "9  person" in capsys.readouterr().out
    assert main(["segment", str(tmp_path / "nowhere.png"), "--model", str(model_file)]) == 2


def test_the_demo_flies_a_trained_network_over_a_scene_without_labels(model_file: Path, tmp_path: Path) -> None:
    import json

    import cv2

    scene_dir = tmp_path / "field"
    scene_dir.mkdir()
    cv2.imwrite(str(scene_dir / "ground.png"), np.full((600, 600, 3), (60, 140, 70), np.uint8))
    (scene_dir / "scene.toml").write_text('background = "ground.png"\nmetres_per_pixel = 0.1\n')
    out = tmp_path / "demo"
    (tmp_path / "quick.toml").write_text("[lander]\nsearch_timeout_s = 2.0\n")  # an untrained net rarely agrees with itself
    args = ["demo", "--scene", str(scene_dir), "--model", str(model_file), "--start", "0", "0", "12", "--out", str(out), "--quiet"]
    args += ["--config", str(tmp_path / "quick.toml")]
    assert main(args) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["success"] is None and summary["segmenter"].startswith("unet")
    assert summary["frames"] > 0
    assert main(["demo", "--scene", str(scene_dir), "--oracle", "--out", str(out), "--quiet"]) == 2  # no labels to read


def test_evaluate_scores_a_model_on_unseen_synthetic_views(model_file: Path, tmp_path: Path) -> None:
    import json

    assert main(["evaluate", str(model_file), "--synthetic", "1", "--json", str(tmp_path / "s.json")]) == 0
    scores = json.loads((tmp_path / "s.json").read_text())["synthetic"]
    assert 0.0 <= scores["high_risk_iou"] <= 1.0 and 0.0 <= scores["safe_flagged_high"] <= 1.0
    assert scores["pixels"] > 0 and "paved" in scores["class_iou"]
    assert main(["evaluate", str(model_file), "--synthetic", "0"]) == 2  # nothing to score
    unsure = ["evaluate", str(model_file), "--synthetic", "1", "--min-confidence", "0.6", "--unsure-level", "4", "--json", str(tmp_path / "u.json")]
    assert main(unsure) == 0
    raised = json.loads((tmp_path / "u.json").read_text())["synthetic"]
    assert raised["class_iou"] == scores["class_iou"] and raised["safe_flagged_high"] > scores["safe_flagged_high"]
    assert main([*unsure[:5], "1.5"]) == 2 and main([*unsure[:7], "5"]) == 2


def test_evaluate_scores_a_labelled_dataset_and_a_model_agrees_with_its_own_masks(model_file: Path, tmp_path: Path) -> None:
    import json

    import cv2

    data = tmp_path / "flights"
    (data / "images").mkdir(parents=True)
    (data / "masks").mkdir()
    h, w = META.input_hw
    image = _images(1)[0][:h, :w].copy()  # one window of the network's size at 0.08 m/px: read as a whole
    cv2.imwrite(str(data / "images" / "a.png"), image)
    cv2.imwrite(str(data / "masks" / "a.png"), NetworkSegmenter(model_file).classes(image))  # as riskland segment --out writes
    args = ["evaluate", str(model_file), "--dataset", f"{data}:riskland:0.08", "--synthetic", "0", "--json", str(tmp_path / "s.json")]
    assert main(args) == 0
    scores = json.loads((tmp_path / "s.json").read_text())["flights"]
    assert scores["miou"] == 1.0 and scores["pixels"] == image.shape[0] * image.shape[1]
    assert main([*args[:3], f"{data}:riskland", "--synthetic", "0"]) == 2  # no scale
