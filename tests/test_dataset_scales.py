"""Per-image ground scales: the table is read, checked against the images, and used; and the
estimate from objects of known size."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from riskland.errors import RisklandError
from riskland.perception.classes import Cls
from riskland.training.data import SampleSpec, load_image_mask_folder, real_sample
from riskland.training.scales import estimate_scale, read_scales

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"
REPO = Path(__file__).resolve().parents[1]


def _folder(root: Path, stems: tuple[str, ...]) -> Path:
    """images/ + masks/ (riskland ids): a 20 px vehicle square on grass, the same in every image."""
    (root / "images").mkdir(parents=True)
    (root / "masks").mkdir()
    mask = np.full((100, 100), int(Cls.GRASS), np.uint8)
    mask[40:60, 40:60] = int(Cls.VEHICLE)
    for stem in stems:
        cv2.imwrite(str(root / "images" / f"{stem}.png"), np.dstack([mask * 20] * 3))
        cv2.imwrite(str(root / "masks" / f"{stem}.png"), mask)
    return root


def _table(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def test_each_image_gets_its_own_scale_and_it_sizes_what_training_sees(tmp_path: Path) -> None:
    root = _folder(tmp_path / "set", ("low", "high"))
    table = _table(tmp_path / "scales.csv", "stem,metres_per_pixel,method\nlow,0.01,by hand\nhigh,0.02,by hand\n")
    pairs = {p.name.split("/")[1]: p for p in load_image_mask_folder(root, "riskland", table)}
    assert (pairs["low"].metres_per_pixel, pairs["high"].metres_per_pixel) == (0.01, 0.02)
    # Cut at one ground scale, the image taken from twice as high shows the car twice as wide.
    spec = SampleSpec(input_hw=(160, 160))
    areas = {}
    for stem, pair in pairs.items():
        _, labels = real_sample(pair, spec, np.random.default_rng(0), gsd_m=0.02)
        count, _, stats, _ = cv2.connectedComponentsWithStats((labels == Cls.VEHICLE).astype(np.uint8))
        whole = [a for x, y, w, h, a in stats[1:count] if x > 0 and y > 0 and x + w < 160 and y + h < 160]
        assert whole, stem
        areas[stem] = float(np.median(whole))
    assert areas["low"] == pytest.approx(10 * 10, rel=0.25) and areas["high"] == pytest.approx(20 * 20, rel=0.25)


def test_a_table_that_does_not_match_the_images_is_an_error_naming_it(tmp_path: Path) -> None:
    root = _folder(tmp_path / "set", ("a", "b"))
    short = _table(tmp_path / "short.csv", "stem,metres_per_pixel\na,0.01\n")
    with pytest.raises(RisklandError, match=r"short\.csv: the scale table has 1 rows for 2 images; no scale for 1 image\(s\): b"):
        load_image_mask_folder(root, "riskland", short)
    long = _table(tmp_path / "long.csv", "stem,metres_per_pixel\na,0.01\nb,0.01\nc,0.01\n")
    with pytest.raises(RisklandError, match=r"long\.csv: .*1 stem\(s\) match no image: c"):
        load_image_mask_folder(root, "riskland", long)


@pytest.mark.parametrize(
    "text, message",
    [
        ("stem,scale\na,0.01\n", "needs the columns stem, metres_per_pixel"),
        ("stem,metres_per_pixel\na,zero\n", r"bad\.csv:2: expected a stem and metres_per_pixel > 0"),
        ("stem,metres_per_pixel\na,-0.01\n", r"bad\.csv:2: expected"),
        ("stem,metres_per_pixel\na,0.01\na,0.02\n", r"bad\.csv:3: 'a' is given twice"),
        ("stem,metres_per_pixel\n", "the scale table is empty"),
    ],
)
def test_a_malformed_table_is_an_error_naming_the_file_and_line(tmp_path: Path, text: str, message: str) -> None:
    with pytest.raises(RisklandError, match=message):
        read_scales(_table(tmp_path / "bad.csv", text))
    with pytest.raises(RisklandError, match=r"missing\.csv: cannot read"):
        read_scales(tmp_path / "missing.csv")


def test_the_scale_is_read_off_whole_objects_of_known_size() -> None:
    labels = np.full((400, 600), int(Cls.GRASS), np.uint8)
    labels[100:120, 100:325] = int(Cls.VEHICLE)  # 225 px long: 4.5 m at 0.02 m/px
    labels[300:310, 0:300] = int(Cls.VEHICLE)  # cut by the border: not a yardstick
    labels[200:250, 400:430] = int(Cls.PERSON)  # a vehicle outranks people
    estimate = estimate_scale(labels)
    assert estimate.metres_per_pixel == pytest.approx(4.5 / 224, rel=0.02) and estimate.method == "1 vehicle"
    assert estimate_scale(np.full((50, 50), int(Cls.GRASS), np.uint8)).metres_per_pixel is None


@pytest.mark.skipif(not (SHARED / "semantic_drone").is_dir(), reason="../shared/data/semantic_drone is not on this machine")
def test_the_committed_semantic_drone_table_covers_the_shared_frames() -> None:
    pairs = load_image_mask_folder(SHARED / "semantic_drone", "sdd", REPO / "datasets" / "semantic_drone_scales.csv")
    scales = [p.metres_per_pixel for p in pairs]
    assert len(pairs) == 35 and len(set(scales)) > 10
    assert 0.003 <= min(scales) and max(scales) <= 0.05  # the data's 5–30 m, about 0.5–4 cm/px


@pytest.mark.skipif(not (SHARED / "aeroscapes_nadir").is_dir(), reason="../shared/data/aeroscapes_nadir is not on this machine")
def test_the_committed_aeroscapes_table_gives_each_sequence_its_scale() -> None:
    pairs = load_image_mask_folder(SHARED / "aeroscapes_nadir", "aeroscapes", REPO / "datasets" / "aeroscapes_nadir_scales.csv")
    by_sequence = {}
    for p in pairs:
        by_sequence.setdefault(p.name.split("/")[1].split("_")[0], set()).add(p.metres_per_pixel)
    assert len(pairs) == 184 and all(len(v) == 1 for v in by_sequence.values())
    assert by_sequence["040001"] == {0.008} and by_sequence["001101"] == {0.02}


def test_the_train_command_refuses_an_input_size_the_network_cannot_halve(tmp_path: Path) -> None:
    from riskland.cli import main

    assert main(["train", "--out", str(tmp_path), "--steps", "1", "--input-hw", "100", "200"]) == 2


@pytest.mark.skipif(not (SHARED / "dronedeploy_sample").is_dir(), reason="../shared/data/dronedeploy_sample is not on this machine")
def test_the_dronedeploy_chips_map_onto_the_class_set() -> None:
    pairs = load_image_mask_folder(SHARED / "dronedeploy_sample", "dronedeploy", 0.1)
    labels = np.concatenate([p.labels.ravel() for p in pairs])
    shares = {int(v): c / labels.size for v, c in zip(*np.unique(labels, return_counts=True))}
    # As its provenance counts them: ground 62%, vegetation 29% (trees and grass: ignored), building 7%.
    assert shares[int(Cls.PAVED)] == pytest.approx(0.62, abs=0.02)
    assert shares[254] == pytest.approx(0.29, abs=0.02)
    assert shares[int(Cls.BUILDING)] == pytest.approx(0.07, abs=0.01)
    assert set(shares) <= {int(Cls.BUILDING), int(Cls.OBSTACLE), int(Cls.WATER), int(Cls.PAVED), int(Cls.VEHICLE), 254}
