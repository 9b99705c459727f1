import numpy as np
import pytest

from riskland.perception.classes import Cls, load_risk_table
from riskland.perception.encodings import ENCODINGS, IGNORE, ColourEncoding, IndexEncoding

# Class counts of each dataset, as ../shared/data/PALETTES.txt lists them (Y-Net's maps: their
# PROVENANCE.txt in stanford_drone/semantic/).
SOURCE_CLASSES = {"sdd": 24, "udd5": 5, "udd6": 6, "uavid": 8, "aeroscapes": 12, "isprs": 7, "loveda": 8, "floodnet": 10, "dronedeploy": 6, "ynet": 6}
SOURCE_CLASSES["riskland"] = len(Cls)  # its own masks, as riskland segment writes them
VALID = {int(c) for c in Cls} | {IGNORE}


def test_every_listed_dataset_has_a_mapping_of_all_its_classes() -> None:
    assert set(ENCODINGS) == set(SOURCE_CLASSES)
    for key, encoding in ENCODINGS.items():
        assert len(encoding.classes) == SOURCE_CLASSES[key], key
        assert len({c[0] for c in encoding.classes}) == len(encoding.classes)  # names unique


@pytest.mark.parametrize("key", [k for k, e in ENCODINGS.items() if isinstance(e, IndexEncoding)])
def test_index_mappings_are_total_over_every_byte(key: str) -> None:
    encoding = ENCODINGS[key]
    every_id = np.arange(256, dtype=np.uint8).reshape(16, 16)
    mapped = encoding.to_internal(every_id)
    assert set(np.unique(mapped).tolist()) <= VALID
    assert (mapped.ravel()[len(encoding.classes) :] == IGNORE).all()  # undefined ids are ignored


def test_colour_mappings_are_total_over_any_colour() -> None:
    rng = np.random.default_rng(0)
    for encoding in (e for e in ENCODINGS.values() if isinstance(e, ColourEncoding)):
        colours = np.array([rgb for _, rgb, _ in encoding.classes], np.uint8)
        mask = np.concatenate([colours, rng.integers(0, 256, (50, 3), dtype=np.uint8)])[None]
        mapped = encoding.to_internal(mask)[0]
        assert mapped[: len(colours)].tolist() == [t for _, _, t in encoding.classes]
        assert set(mapped.tolist()) <= VALID


def test_mappings_keep_the_risks_that_matter() -> None:
    """People and vehicles stay critical and lawns stay safe, whatever the source."""
    risk = load_risk_table()
    for encoding in ENCODINGS.values():
        for entry in encoding.classes:
            name, target = entry[0], entry[-1]
            if target == IGNORE:
                continue
            if name.lower() in {"person", "human", "car", "vehicle", "moving-car", "static-car", "bicycle", "bike", "dog", "animal"}:
                assert risk[Cls(target)] == 4, (encoding.name, name)
            if name.lower() in {"grass", "low vegetation", "low-veg"}:
                assert risk[Cls(target)] == 0, (encoding.name, name)


def test_the_semantic_drone_shrubs_and_hedges_are_no_landing_spot() -> None:
    """Its "vegetation" draws bushes, hedges and planted beds beside its "grass"; taught as grass,
    it taught the network that a hedge is the place to land (the gates touchdowns)."""
    risk = load_risk_table()
    mapped = dict(ENCODINGS["sdd"].classes)
    assert risk[Cls(mapped["vegetation"])] >= 3
    assert risk[Cls(mapped["grass"])] == 0


@pytest.mark.parametrize("encoding", ["aeroscapes", "loveda"])
def test_a_catch_all_class_that_holds_open_ground_is_ignored_not_feared(encoding: str) -> None:
    """AeroScapes' background is mostly sidewalks and plazas, LoveDA's mostly dirt tracks and
    farmyards: as UNKNOWN (risk 3) they would teach that open ground is dangerous."""
    assert dict(ENCODINGS[encoding].classes)["background"] == IGNORE


def test_a_mask_of_the_wrong_shape_is_refused() -> None:
    with pytest.raises(ValueError, match="one class id per pixel"):
        ENCODINGS["isprs"].to_internal(np.zeros((4, 4, 3), np.uint8))
    with pytest.raises(ValueError, match="RGB colour"):
        ENCODINGS["uavid"].to_internal(np.zeros((4, 4), np.uint8))


def test_the_ynet_maps_keep_hazards_hazards_and_terrain_safe() -> None:
    """Structure and trees are high risk, terrain (lawn and bare ground) a safe class, pavement
    and road the open paving between; unlabelled is ignored, not taken for ground."""
    risk = load_risk_table()
    mapped = dict(ENCODINGS["ynet"].classes)
    assert mapped["unlabelled"] == IGNORE
    assert risk[Cls(mapped["structure"])] >= 3 and risk[Cls(mapped["tree"])] >= 3
    assert risk[Cls(mapped["terrain"])] <= 1
    assert risk[Cls(mapped["pavement"])] == risk[Cls(mapped["road"])] == 2
