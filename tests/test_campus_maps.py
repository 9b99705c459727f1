"""The Stanford campus maps as training and evaluation data: frames, maps and scales read as
the shared folder lays them out, the guards that ignore what a coarse hand-drawn map cannot
vouch for, which places a model learnt from, and the campus scores a landing depends on."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from riskland.errors import RisklandError
from riskland.perception.classes import Cls, load_risk_table, risk_lut
from riskland.perception.encodings import IGNORE
from riskland.training.campus_maps import STRUCTURE_CHOICES, TERRAIN_CHOICES, TREE_CHOICES, MapGuards, Teaching, guard, load_campus_maps, place_of, places_trained_on, trained_on_entry
from riskland.training.evaluate import campus_scores, count, evaluate, scores
from riskland.training.label_sets import GRASS_OR_SOIL

SDD = Path(__file__).resolve().parents[2] / "shared" / "data" / "stanford_drone"
NO_GUARDS = MapGuards(agents_px=None, edge_m=0.0, canopy=False)


def _campus(root: Path, names: tuple[str, ...] = ("hyang_video3", "quad_video1"), agents: str = "") -> Path:
    """A tiny Stanford folder: grey frames, maps with a terrain half and a tree half."""
    for sub in ("frames", "semantic", "annotations"):
        (root / sub).mkdir(parents=True, exist_ok=True)
    ids = np.full((40, 60), 4, np.uint8)
    ids[:, 30:] = 5
    for name in names:
        cv2.imwrite(str(root / "frames" / f"{name}.jpg"), np.full((40, 60, 3), 128, np.uint8))
        cv2.imwrite(str(root / "semantic" / f"{name}.png"), ids)
        if agents:
            (root / "annotations" / f"{name}.txt").write_text(agents)
    scales = "".join(f"{n.split('_')[0]}:\n   {n.split('_')[1]}:\n      scale: 0.04\n      certainty: 1.0\n" for n in names)
    (root / "estimated_scales.yaml").write_text(scales)
    return root


def test_each_frame_loads_with_its_map_in_rikslands_ids_its_place_and_its_scale(tmp_path: Path) -> None:
    frames = load_campus_maps(_campus(tmp_path), guards=NO_GUARDS)
    assert [f.name for f in frames] == ["stanford/hyang_video3", "stanford/quad_video1"]
    assert [place_of(f) for f in frames] == ["hyang", "quad"]
    assert {f.source for f in frames} == {"stanford"} and all(f.metres_per_pixel == 0.04 for f in frames)
    assert frames[0].labels[0, 0] == Cls.SOIL and frames[0].labels[0, 59] == Cls.TREE


def test_training_can_read_the_terrain_as_grass_or_soil_and_evaluation_reads_it_as_soil(tmp_path: Path) -> None:
    root = _campus(tmp_path)
    (taught,) = load_campus_maps(root, places=("hyang",), guards=NO_GUARDS, teaching=Teaching(terrain="grass-or-soil"))
    (scored,) = load_campus_maps(root, places=("hyang",), guards=NO_GUARDS)
    assert (taught.labels[:, :30] == GRASS_OR_SOIL).all() and (scored.labels[:, :30] == Cls.SOIL).all()
    assert np.array_equal(taught.labels[:, 30:], scored.labels[:, 30:])  # the trees as before


def test_training_can_teach_the_trees_only_where_they_look_like_foliage(tmp_path: Path) -> None:
    root = _campus(tmp_path, ("hyang_video3",))
    frame = cv2.imread(str(root / "frames" / "hyang_video3.jpg"))
    frame[:20] = (40, 160, 40)  # the top half green (BGR): crowns; the grey below is a bed's bare soil
    cv2.imwrite(str(root / "frames" / "hyang_video3.jpg"), frame)
    (taught,) = load_campus_maps(root, guards=NO_GUARDS, teaching=Teaching(tree="foliage"))
    (scored,) = load_campus_maps(root, guards=NO_GUARDS)
    assert (taught.labels[:16, 30:] == Cls.TREE).all() and (taught.labels[24:, 30:] == IGNORE).all()  # JPEG blurs the rows between
    assert (scored.labels[:, 30:] == Cls.TREE).all()  # evaluation reads every tree
    assert np.array_equal(taught.labels[:, :30], scored.labels[:, :30])  # the terrain as before


def test_a_held_out_place_is_left_out_whole(tmp_path: Path) -> None:
    frames = load_campus_maps(_campus(tmp_path, ("hyang_video3", "hyang_video4", "quad_video1")), places=("quad",))
    assert [f.name for f in frames] == ["stanford/quad_video1"]


def test_the_guards_ignore_the_agents_the_edges_and_foliage_drawn_as_paving() -> None:
    labels = np.full((40, 60), int(Cls.SOIL), np.uint8)
    labels[:, 30:] = Cls.SIDEWALK
    image = np.full((40, 60, 3), 128, np.uint8)
    image[30:, 50:] = (40, 160, 40)  # a crown over the path (BGR)
    image[30:, 5:10] = (40, 160, 40)  # grass on the lawn: foliage there is no fault of the map
    agents = np.array([[40.0, 5.0, 44.0, 9.0]])
    out = guard(image, labels, agents, 0.04, MapGuards(agents_px=1, edge_m=0.16, canopy=True))
    assert (out[4:11, 39:46] == IGNORE).all()  # the person on the path, and a margin
    assert (out[20, 28:32] == IGNORE).all() and out[20, 20] == Cls.SOIL and out[20, 36] == Cls.SIDEWALK  # the edge band
    assert (out[31:, 51:] == IGNORE).all()  # the crown drawn as pavement
    assert (out[31:, 5:10] == Cls.SOIL).all()
    assert np.array_equal(guard(image, labels, agents, 0.04, NO_GUARDS), labels)


def test_the_first_annotated_agents_are_ignored(tmp_path: Path) -> None:
    agents = '0 10 10 14 18 0 0 0 0 "Pedestrian"\n0 10 10 14 18 9 0 0 0 "Pedestrian"\n'
    (frame,) = load_campus_maps(_campus(tmp_path, ("hyang_video3",), agents), guards=MapGuards(agents_px=0, edge_m=0.0, canopy=False))
    assert (frame.labels[10:19, 10:15] == IGNORE).all() and (frame.labels[25:, :10] == Cls.SOIL).all()


def test_bad_campus_folders_and_places_are_named_errors(tmp_path: Path) -> None:
    with pytest.raises(RisklandError, match="no maps in semantic/"):
        load_campus_maps(tmp_path)
    with pytest.raises(RisklandError, match="unknown Stanford place 'hyangg'"):
        load_campus_maps(_campus(tmp_path), places=("hyangg",))
    (tmp_path / "estimated_scales.yaml").write_text("hyang:\n   video9:\n      scale: 0.04\n")
    with pytest.raises(RisklandError, match="no scale for hyang_video3"):
        load_campus_maps(tmp_path)


def test_a_model_says_which_places_it_learnt_from() -> None:
    assert places_trained_on("synthetic + potsdam + " + trained_on_entry(("gates", "quad"))) == {"gates", "quad"}
    assert places_trained_on("synthetic + potsdam") == set()
    assert places_trained_on("synthetic + stanford") == {"bookstore", "deathCircle", "gates", "hyang", "quad"}


class _ReadsEverythingAs:
    """A segmenter that reads every pixel as one class: the campus scores' extremes."""

    def __init__(self, cls: Cls) -> None:
        self.cls = cls
        self.lut = risk_lut(load_risk_table())
        self.meta = type("Meta", (), {"input_hw": (40, 60)})()  # one window: the whole frame

    def classes_and_risk(self, image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ids = np.full(image.shape[:2], int(self.cls), np.uint8)
        return ids, cv2.LUT(ids, self.lut)


def test_the_campus_scores_catch_hazards_read_as_lawn_and_lawn_read_as_hazard(tmp_path: Path) -> None:
    frames = load_campus_maps(_campus(tmp_path), guards=NO_GUARDS)
    lut = risk_lut(load_risk_table())
    lawn = campus_scores(evaluate(_ReadsEverythingAs(Cls.GRASS), frames, lut, gsd_m=0.04))
    assert lawn.terrain_read_safe == 1.0 and lawn.terrain_flagged_high == 0.0
    assert lawn.hazard_read_safe == 1.0 and lawn.high_risk_iou == 0.0  # every tree read as lawn: the dangerous error
    assert lawn.hazard_not_high == 1.0
    assert lawn.paving_flagged_high is None  # these maps have no paving
    roofs = campus_scores(evaluate(_ReadsEverythingAs(Cls.BUILDING), frames, lut, gsd_m=0.04))
    assert roofs.hazard_read_safe == 0.0 and roofs.terrain_flagged_high == 1.0
    assert roofs.hazard_not_high == 0.0
    assert roofs.high_risk_iou == pytest.approx(0.5, abs=0.01)  # half the ground is tree
    paving = campus_scores(evaluate(_ReadsEverythingAs(Cls.PAVED), frames, lut, gsd_m=0.04))
    # Trees read as paving: not the dangerous error, yet what a lander with no safe spot takes.
    assert paving.hazard_read_safe == 0.0 and paving.hazard_not_high == 1.0


class _ReadsLeftAsLawn(_ReadsEverythingAs):
    """Lawn on the left third of every frame, roof elsewhere: frames score differently."""

    def classes_and_risk(self, image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ids = np.full(image.shape[:2], int(Cls.BUILDING), np.uint8)
        ids[:, : image.shape[1] // 3] = Cls.GRASS
        return ids, cv2.LUT(ids, self.lut)


def test_counts_of_two_places_add_up_to_the_pooled_scores(tmp_path: Path) -> None:
    root = _campus(tmp_path)
    cv2.imwrite(str(root / "semantic" / "quad_video1.png"), np.full((40, 60), 1, np.uint8))  # all pavement
    frames = load_campus_maps(root, guards=NO_GUARDS)
    seg, lut = _ReadsLeftAsLawn(Cls.GRASS), risk_lut(load_risk_table())
    pooled = scores(count(seg, frames[:1], gsd_m=0.04) + count(seg, frames[1:], gsd_m=0.04), lut)
    assert pooled == evaluate(seg, frames, lut, gsd_m=0.04)
    assert pooled != evaluate(seg, frames[:1], lut, gsd_m=0.04)


@pytest.mark.skipif(not SDD.is_dir(), reason="../shared/data/stanford_drone is not beside this checkout")
def test_the_shared_campus_has_forty_maps_over_five_places() -> None:
    frames = load_campus_maps(SDD)
    assert len(frames) == 40 and {place_of(f) for f in frames} == {"bookstore", "deathCircle", "gates", "hyang", "quad"}
    for frame in frames:
        assert frame.labels.shape == frame.image.shape[:2] and 0.02 < frame.metres_per_pixel < 0.06
        assert 0.01 < float(np.mean(frame.labels == IGNORE)) < 0.3  # the guards take a little, not the map


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--hold-out-place", "hyang"], "--hold-out-place: give --stanford DIR too"),
        (["--stanford", "x", "--hold-out-place", "hyangg"], "--hold-out-place: unknown place 'hyangg'"),
        (["--finetune", "a.pt", "--init", "b.pt"], "--finetune: starts from a whole trained model"),
        (["--campus-share", "0.2"], "--campus-share: give --stanford DIR too"),
    ],
)
def test_train_refuses_bad_campus_options_before_it_trains(tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], message: str) -> None:
    from riskland.cli import main

    assert main(["train", "--out", str(tmp_path / "run"), "--steps", "1", *extra]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_the_train_commands_campus_choices_are_the_teachings() -> None:
    """The command lists them itself, so that its parser need not import OpenCV."""
    from riskland.cli import build_parser

    (commands,) = build_parser()._subparsers._group_actions  # type: ignore[union-attr]
    choices = {a.dest: tuple(a.choices or ()) for a in commands.choices["train"]._actions}
    assert choices["campus_structure"] == STRUCTURE_CHOICES and choices["campus_terrain"] == TERRAIN_CHOICES
    assert choices["campus_tree"] == TREE_CHOICES
