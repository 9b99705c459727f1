import copy
from pathlib import Path

import numpy as np
import pytest

from riskland.perception.classes import Cls, load_risk_table, risk_lut
from riskland.training.data import LabelledImage, SampleSpec, load_image_mask_folder, load_real_pairs, real_sample, samples
from riskland.training.evaluate import evaluate
from riskland.perception.encodings import IGNORE
from riskland.perception.model_meta import ModelMeta
from riskland.perception.torch_model import load_model
from riskland.training.tensors import to_tensors
from riskland.training.train import TrainConfig, class_weights, train
from riskland.errors import RisklandError

REAL = Path(__file__).resolve().parents[2] / "shared" / "data" / "real_pairs"
needs_real = pytest.mark.skipif(not REAL.is_dir(), reason="../shared/data/real_pairs is not beside this checkout")
TINY = TrainConfig(steps=10, batch=4, lr=3e-3, input_hw=(64, 96), widths=(8, 16, 32, 64), checkpoint_every=5)


def _held_out_loss(model, real) -> float:
    import torch
    from torch.nn import functional as F

    spec = SampleSpec(input_hw=TINY.input_hw)
    stream = samples(real, None, spec, seed=999)
    x, y = to_tensors([next(stream) for _ in range(16)], ModelMeta(input_hw=TINY.input_hw, widths=TINY.widths))
    # Batch statistics: after ten steps the running ones have not caught up, in either model.
    probe = copy.deepcopy(model).train()
    with torch.no_grad():
        return float(F.cross_entropy(probe(x), y, weight=class_weights(), ignore_index=IGNORE))


@needs_real
def test_a_few_training_steps_lower_the_loss_and_can_resume(tmp_path: Path) -> None:
    import torch

    from riskland.perception.unet import UNet

    real = load_real_pairs(REAL, exclude=("loveda",))
    torch.manual_seed(TINY.seed)
    before = _held_out_loss(UNet(len(Cls), TINY.widths), real)  # the weights training starts from
    losses = train(TINY, tmp_path, real, synthetic=False, progress=False)
    assert len(losses) == 10
    model, meta = load_model(tmp_path / "model.pt")
    assert _held_out_loss(model, real) < before
    assert meta.input_hw == (64, 96) and meta.widths == (8, 16, 32, 64)
    resumed = train(TrainConfig(**{**TINY.__dict__, "steps": 12}), tmp_path, real, synthetic=False, resume=True, progress=False)
    assert len(resumed) == 12 and resumed[:10] == losses  # went on from step 10


@needs_real
def test_real_pairs_are_mapped_into_the_class_set() -> None:
    pairs = {p.name.split("/")[0]: p for p in load_real_pairs(REAL)}
    assert set(pairs) == {"potsdam", "vaihingen", "loveda"}
    import cv2

    stored = cv2.imread(str(REAL / "vaihingen" / "img_dir" / "area1_0_0_512_512.png"))  # IR-R-G as B=G, G=R, R=IR
    natural = pairs["vaihingen"].image
    assert (natural[..., 2] == stored[..., 1]).all() and (natural[..., 1] == stored[..., 0]).all()  # red and green kept
    assert (natural[..., 0] == natural[..., 1]).all()  # no infrared left; green stands in for blue
    valid = {int(c) for c in Cls} | {IGNORE}
    for pair in pairs.values():
        assert set(np.unique(pair.labels).tolist()) <= valid
    assert (pairs["potsdam"].labels == Cls.VEHICLE).any()


@pytest.mark.parametrize("gsd", [0.04, 0.08, 0.16])
def test_a_real_sample_is_cut_at_the_ground_scale_asked_for(gsd: float) -> None:
    """Roofs 1.6 m square at 5 cm/px are (1.6 / gsd)² pixels in a sample, whatever the turn."""
    import cv2

    labels = np.zeros((1200, 1200), np.uint8)
    for y in range(20, 1180, 80):
        for x in range(20, 1180, 80):
            cv2.rectangle(labels, (x, y), (x + 31, y + 31), int(Cls.BUILDING), -1)  # 32 px = 1.6 m
    pair = LabelledImage("roofs", np.zeros((1200, 1200, 3), np.uint8), labels, 0.05)
    rng = np.random.default_rng(0)
    for _ in range(5):
        image, out = real_sample(pair, SampleSpec(input_hw=(96, 160), gsd_m=(gsd, gsd)), rng)
        assert image.shape == (96, 160, 3) and out.shape == (96, 160)
        _, _, stats, _ = cv2.connectedComponentsWithStats((out == Cls.BUILDING).astype(np.uint8))
        assert stats[1:, cv2.CC_STAT_AREA].max() == pytest.approx((1.6 / gsd) ** 2, rel=0.2)


def test_an_images_and_masks_folder_loads_with_its_encoding(tmp_path: Path) -> None:
    import cv2

    (tmp_path / "images").mkdir()
    (tmp_path / "masks").mkdir()
    cv2.imwrite(str(tmp_path / "images" / "a.jpg"), np.zeros((8, 8, 3), np.uint8))
    cv2.imwrite(str(tmp_path / "masks" / "a.png"), np.full((8, 8), 3, np.uint8))  # SDD grass
    [pair] = load_image_mask_folder(tmp_path, "sdd", 0.02)
    assert (pair.labels == Cls.GRASS).all()
    with pytest.raises(RisklandError, match="unknown encoding"):
        load_image_mask_folder(tmp_path, "mystery", 0.02)
    cv2.imwrite(str(tmp_path / "images" / "b.jpg"), np.zeros((8, 8, 3), np.uint8))
    with pytest.raises(RisklandError, match="no mask named b"):
        load_image_mask_folder(tmp_path, "sdd", 0.02)


def test_datasets_load_in_their_own_layouts(tmp_path: Path) -> None:
    import cv2

    flood = tmp_path / "FloodNet" / "train"
    (flood / "org-img").mkdir(parents=True)
    (flood / "label-img").mkdir()
    cv2.imwrite(str(flood / "org-img" / "6651.jpg"), np.zeros((8, 8, 3), np.uint8))
    cv2.imwrite(str(flood / "label-img" / "6651_lab.png"), np.full((8, 8), 7, np.uint8))  # FloodNet vehicle
    [pair] = load_image_mask_folder(tmp_path / "FloodNet", "floodnet", 0.015)
    assert (pair.labels == Cls.VEHICLE).all()
    uavid = tmp_path / "uavid" / "seq1"
    (uavid / "Images").mkdir(parents=True)
    (uavid / "Labels").mkdir()
    cv2.imwrite(str(uavid / "Images" / "000000.png"), np.zeros((8, 8, 3), np.uint8))
    mask = np.zeros((8, 8, 3), np.uint8)
    mask[:] = (0, 64, 64)  # BGR of UAVid's human (64, 64, 0)
    cv2.imwrite(str(uavid / "Labels" / "000000.png"), mask)
    [pair] = load_image_mask_folder(tmp_path / "uavid", "uavid", 0.05)
    assert (pair.labels == Cls.PERSON).all()
    with pytest.raises(RisklandError, match="expected images/ \\+ masks/ or JPEGImages/ \\+ SegmentationClass/"):
        load_image_mask_folder(tmp_path / "uavid", "aeroscapes", 0.05)


class _Echo:
    """A segmenter that reads the class ids written into the image: a perfect one, unless told
    an answer, or a risk floor (as a network unsure of everything gives)."""

    meta = ModelMeta(input_hw=(64, 96))
    lut = risk_lut(load_risk_table())

    def __init__(self, answer=None, risk_floor: int = 0) -> None:
        self.answer, self.risk_floor = answer, risk_floor

    def classes_and_risk(self, image):
        ids = image[..., 0].copy() if self.answer is None else np.full(image.shape[:2], self.answer, np.uint8)
        return ids, np.maximum(self.lut[ids], self.risk_floor)


def test_scores_are_perfect_for_a_perfect_segmenter_and_flag_the_alarmist() -> None:
    labels = np.full((200, 300), int(Cls.GRASS), np.uint8)
    labels[50:100, 50:120] = Cls.VEHICLE
    labels[150:, :] = Cls.BUILDING
    labels[0:10, :] = IGNORE
    pair = LabelledImage("truth", np.repeat(labels[..., None], 3, axis=2), labels, 0.08)
    lut = risk_lut(load_risk_table())
    perfect = evaluate(_Echo(), [pair], lut)
    assert perfect.high_risk_iou == 1.0 and perfect.vehicle_recall == 1.0 and perfect.safe_flagged_high == 0.0
    assert perfect.miou == 1.0 and set(perfect.class_iou) == {"grass", "vehicle", "building"}
    assert perfect.agent_recall == 1.0 and perfect.grass_flagged_high == 0.0
    alarmist = evaluate(_Echo(int(Cls.BUILDING)), [pair], lut)
    assert alarmist.safe_flagged_high == 1.0 and alarmist.vehicle_recall == 0.0
    # The car is called a roof: the wrong class, but still avoided. Every lawn is lost.
    assert alarmist.agent_recall == 1.0 and alarmist.grass_flagged_high == 1.0
    assert alarmist.class_flagged_high == {"grass": 1.0, "vehicle": 1.0, "building": 1.0}
    assert alarmist.safe_flagged_as == {"building": 1.0} and perfect.safe_flagged_as == {}
    assert perfect.class_flagged_high == {"grass": 0.0, "vehicle": 1.0, "building": 1.0}
    assert 0.2 < alarmist.high_risk_iou < 0.4  # the high-risk share of the ground: not zero, which is why safe ground is scored too
    # Right classes, but risk raised everywhere: the risk scores follow the risk image, not the classes.
    unsure = evaluate(_Echo(risk_floor=3), [pair], lut)
    assert unsure.miou == 1.0 and unsure.vehicle_recall == 1.0
    assert unsure.safe_flagged_high == 1.0 and unsure.grass_flagged_high == 1.0 and unsure.high_risk_iou == alarmist.high_risk_iou
    assert unsure.safe_flagged_as == {"grass": 1.0}  # flagged, though called by its right name


def test_whole_objects_are_cut_and_pasted_onto_open_ground_with_their_labels() -> None:
    import cv2

    from riskland.training.data import cut_objects, paste_objects

    source_labels = np.full((60, 60), Cls.PAVED, np.uint8)
    source_labels[20:30, 20:26] = Cls.VEHICLE  # a whole car
    source_labels[0:5, 0:5] = Cls.VEHICLE  # cut by the image's edge: not whole
    source = np.full((60, 60, 3), 50, np.uint8)
    source[20:30, 20:26] = 200
    cutouts = cut_objects([LabelledImage("src", source, source_labels, 0.1)])
    assert len(cutouts) == 1 and cutouts[0].mask.shape == (10, 6) and cutouts[0].cls == Cls.VEHICLE

    labels = np.full((100, 100), Cls.BUILDING, np.uint8)
    labels[:, :40] = Cls.GRASS  # the only open ground
    image = np.zeros((100, 100, 3), np.uint8)
    paste_objects(image, labels, cutouts, 0.1, np.random.default_rng(0), 5)
    vehicle = labels == Cls.VEHICLE
    assert vehicle.sum() >= 60  # at least one car's worth
    assert not vehicle[:, 40 + 8 :].any()  # centred on the lawn: at most a car's overhang onto the roof
    near = cv2.dilate(vehicle.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    assert not image[~near].any()  # pixels change only where an object went


@needs_real
def test_the_train_command_passes_its_levers_to_the_run(tmp_path: Path) -> None:
    import torch

    from riskland.cli import main

    args = ["train", "--out", str(tmp_path), "--real-pairs", str(REAL), "--no-synthetic", "--steps", "2", "--batch", "2"]
    args += ["--widths", "8", "16", "32", "64", "--paste-share", "0.25", "--woods", "0.1", "--street-trees", "0.9"]
    assert main(args) == 0
    recorded = torch.load(str(tmp_path / "checkpoint.pt"), map_location="cpu", weights_only=False)["train_config"]
    assert "paste_share=0.25" in recorded and "woods=0.1" in recorded and "street_trees=0.9" in recorded
    assert main([*args[:-6], "--woods", "1.5"]) == 2  # out of range: refused


def test_extra_images_make_their_share_of_the_real_samples_however_many_they_are() -> None:
    few = [LabelledImage("pairs/a", np.zeros((200, 200, 3), np.uint8), np.full((200, 200), Cls.GRASS, np.uint8), 0.05)]
    many = [LabelledImage(f"pseudo/{i}", np.zeros((200, 200, 3), np.uint8), np.full((200, 200), Cls.TREE, np.uint8), 0.05) for i in range(40)]
    stream = samples(few, None, SampleSpec(input_hw=(32, 48)), seed=3, extra=many, extra_share=0.3)
    drawn = [next(stream)[1][0, 0] == Cls.TREE for _ in range(400)]
    assert 0.24 < np.mean(drawn) < 0.36
    only = samples([], None, SampleSpec(input_hw=(32, 48)), seed=3, extra=many, extra_share=0.3)
    assert all(next(only)[1][0, 0] == Cls.TREE for _ in range(20))  # with no pairs, all from the extra


def test_a_mask_of_the_wrong_kind_names_its_file(tmp_path: Path) -> None:
    import cv2

    (tmp_path / "images").mkdir()
    (tmp_path / "masks").mkdir()
    cv2.imwrite(str(tmp_path / "images" / "a.png"), np.zeros((8, 8, 3), np.uint8))
    cv2.imwrite(str(tmp_path / "masks" / "a.png"), np.full((8, 8, 3), (0, 1, 2), np.uint8))  # colour, not ids
    with pytest.raises(RisklandError, match=r"a\.png.*one class id per pixel"):
        load_image_mask_folder(tmp_path, "isprs", 0.05)


def test_each_source_is_drawn_alike_however_many_images_it_has() -> None:
    one = [LabelledImage("crop/a", np.zeros((200, 200, 3), np.uint8), np.full((200, 200), Cls.GRASS, np.uint8), 0.05)]
    chips = [LabelledImage(f"chips/{i}", np.zeros((200, 200, 3), np.uint8), np.full((200, 200), Cls.TREE, np.uint8), 0.05) for i in range(40)]
    spec = SampleSpec(input_hw=(32, 48))
    by_source = samples(one + chips, None, spec, seed=5)
    assert 0.42 < np.mean([next(by_source)[1][0, 0] == Cls.GRASS for _ in range(400)]) < 0.58
    by_image = samples(one + chips, None, spec, seed=5, balance="image")
    assert np.mean([next(by_image)[1][0, 0] == Cls.GRASS for _ in range(400)]) < 0.07  # 1 in 41
    with pytest.raises(RisklandError, match="balance"):
        next(samples(one, None, spec, seed=5, balance="pool"))


def test_a_fixed_source_share_draws_that_source_so_often_and_the_others_alike() -> None:
    def source(name: str, cls: int) -> list[LabelledImage]:
        return [LabelledImage(f"{name}/{i}", np.zeros((200, 200, 3), np.uint8), np.full((200, 200), cls, np.uint8), 0.05) for i in range(3)]

    real = source("campus", Cls.GRASS) + source("city", Cls.TREE) + source("farm", Cls.SOIL)
    spec = SampleSpec(input_hw=(32, 48))
    drawn = samples(real, None, spec, seed=9, source_shares={"campus": 0.1})
    corners = np.array([next(drawn)[1][0, 0] for _ in range(600)])
    assert 0.06 < np.mean(corners == Cls.GRASS) < 0.14
    assert 0.38 < np.mean(corners == Cls.TREE) < 0.52 and 0.38 < np.mean(corners == Cls.SOIL) < 0.52
    with pytest.raises(RisklandError, match="no moon images"):
        next(samples(real, None, spec, seed=9, source_shares={"moon": 0.2}))
    with pytest.raises(RisklandError, match="add up to 1.2"):
        next(samples(real, None, spec, seed=9, source_shares={"campus": 0.6, "city": 0.6}))
    with pytest.raises(RisklandError, match="balance"):
        next(samples(real, None, spec, seed=9, source_shares={"campus": 0.1}, balance="image"))


@needs_real
def test_a_fine_tune_may_change_the_input_size_but_not_the_network(tmp_path: Path) -> None:
    """The U-Net is fully convolutional: the weights learnt at one input size fit another."""
    import torch

    real = load_real_pairs(REAL, exclude=("loveda",))
    train(TrainConfig(**{**TINY.__dict__, "steps": 2}), tmp_path / "start", real, synthetic=False, progress=False)
    start, _ = load_model(tmp_path / "start" / "model.pt")
    bigger = TrainConfig(**{**TINY.__dict__, "steps": 1, "lr": 0.0, "input_hw": (96, 128), "finetune": str(tmp_path / "start" / "model.pt")})
    train(bigger, tmp_path / "bigger", real, synthetic=False, progress=False)
    tuned, meta = load_model(tmp_path / "bigger" / "model.pt")
    assert meta.input_hw == (96, 128)
    weights = {k: v for k, v in start.state_dict().items() if k.endswith("weight")}
    assert weights and all(torch.equal(v, tuned.state_dict()[k]) for k, v in weights.items())  # lr 0: the start's weights
    wider = TrainConfig(**{**TINY.__dict__, "steps": 1, "widths": (16, 32, 64, 128), "finetune": str(tmp_path / "start" / "model.pt")})
    with pytest.raises(RisklandError, match="widths"):
        train(wider, tmp_path / "wider", real, synthetic=False, progress=False)
