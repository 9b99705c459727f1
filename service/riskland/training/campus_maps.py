"""The Stanford campus as labelled data: each reference frame of `../shared/data/stanford_drone`
with Y-Net's hand-drawn map of it, at the scale of `estimated_scales.yaml`.

The maps are coarse polygons drawn for walkability, so three guards keep their gaps from
teaching the network the wrong thing; each marks pixels IGNORE, and each can be turned off:
- `agents_px`: the people, bikes, carts and cars of the frame's first annotated instant are not
  drawn; their boxes (grown by this margin; None: not at all) are ignored, or a network would
  learn that a person on a path is pavement;
- `edge_m`: a band this wide along every polygon edge is ignored, where the hand-drawn boundary
  and the true one disagree;
- `canopy`: vegetation-coloured pixels inside pavement and road are ignored, since a canopy over
  a path is often drawn as the pavement below it, and tree crowns must not be learnt as paving.

Two choices say what training is taught from the maps' coarsest classes (`Teaching`):
- `structure`: "building"; "ignore", since one polygon draws walls, planters, courtyards and
  roofs alike, and teaching it as building raises the false alarms on other sources; or
  "high-risk", a set label (building, tree or obstacle, any) that still teaches a roof is no
  place to land without teaching that a planter is a building;
- `terrain`: "soil", or "grass-or-soil", a set label (training/label_sets.py) that lets the
  network keep a green lawn as grass, as the finer sources draw it;
- `tree`: "all", or "foliage": the maps' trees are taught only where a pixel looks like foliage
  (the canopy guard's test), since Y-Net's *tree* draws shrub beds and planters with their bare
  soil and mulch, and taught as tree, bare soil anywhere reads as tree.
Evaluation reads the maps with the defaults, so that every model is scored alike.

Several videos of one place overlap almost entirely, so a place (bookstore, deathCircle, gates,
hyang, quad) is the unit to hold out, never a video."""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import yaml

from riskland.emulation.agents import AgentTracks
from riskland.errors import RisklandError
from riskland.perception.classes import Cls
from riskland.perception.encodings import IGNORE, YNET
from riskland.training.data import LabelledImage
from riskland.training.label_sets import BUILDING_TREE_OR_OBSTACLE, GRASS_OR_SOIL

PLACES = ("bookstore", "deathCircle", "gates", "hyang", "quad")
SOURCE = "stanford"
_FRAME = re.compile(r"(?P<place>[A-Za-z]+)_video(?P<video>\d+)$")
_STRUCTURE, _TERRAIN, _TREE = 3, 4, 5  # Y-Net's ids
_EXG_MIN = 20  # excess green 2G − R − B above which a pixel looks like foliage (8-bit BGR)


@dataclass(frozen=True)
class MapGuards:
    agents_px: int | None = 6
    edge_m: float = 0.5
    canopy: bool = True


STRUCTURE_CHOICES = ("building", "ignore", "high-risk")
TERRAIN_CHOICES = ("soil", "grass-or-soil")
TREE_CHOICES = ("all", "foliage")


@dataclass(frozen=True)
class Teaching:
    structure: str = "building"
    terrain: str = "soil"
    tree: str = "all"

    def __post_init__(self) -> None:
        for name, choices in (("structure", STRUCTURE_CHOICES), ("terrain", TERRAIN_CHOICES), ("tree", TREE_CHOICES)):
            if getattr(self, name) not in choices:
                raise RisklandError(f"campus {name}: {getattr(self, name)!r} is not one of {', '.join(choices)}")

    def apply(self, image: np.ndarray, ids: np.ndarray, labels: np.ndarray) -> np.ndarray:
        """`labels` (riskland ids of the Y-Net map `ids` of `image`) as this teaching reads them."""
        out = labels.copy()
        if self.tree == "foliage":
            out[(ids == _TREE) & ~_foliage(image)] = IGNORE
        if self.structure == "ignore":
            out[ids == _STRUCTURE] = IGNORE
        elif self.structure == "high-risk":
            out[(ids == _STRUCTURE) & (labels != IGNORE)] = BUILDING_TREE_OR_OBSTACLE
        if self.terrain == "grass-or-soil":
            out[(ids == _TERRAIN) & (labels != IGNORE)] = GRASS_OR_SOIL
        return out


def place_of(image: LabelledImage) -> str:
    """The place a campus frame shows (its name is stanford/<place>_video<N>)."""
    match = _FRAME.match(image.name.split("/", 1)[1])
    assert match is not None, image.name
    return match["place"]


def trained_on_entry(places: tuple[str, ...]) -> str:
    """How a model's `trained_on` names the campus places it learnt from."""
    return f"{SOURCE}:{','.join(places)}"


def places_trained_on(trained_on: str) -> set[str]:
    """The campus places a model's `trained_on` says it learnt from."""
    for entry in trained_on.split(" + "):
        if entry == SOURCE:
            return set(PLACES)
        if entry.startswith(SOURCE + ":"):
            return set(entry.split(":", 1)[1].split(","))
    return set()


def _scales(root: Path) -> dict[str, float]:
    path = root / "estimated_scales.yaml"
    try:
        table = yaml.safe_load(path.read_text(encoding="utf-8"))
        return {f"{place}_{video}": float(v["scale"]) for place, videos in table.items() for video, v in videos.items()}
    except (OSError, yaml.YAMLError, AttributeError, KeyError, TypeError, ValueError) as err:
        raise RisklandError(f"{path}: cannot read the scales ({err})") from None


def _foliage(image: np.ndarray) -> np.ndarray:
    """Where an 8-bit BGR image looks like foliage: excess green above _EXG_MIN."""
    b, g, r = (image[..., i].astype(np.int16) for i in range(3))
    return 2 * g - r - b > _EXG_MIN


def guard(image: np.ndarray, labels: np.ndarray, agents: np.ndarray, metres_per_pixel: float, guards: MapGuards) -> np.ndarray:
    """The labels with what the map cannot vouch for set to IGNORE (see the module's docstring)."""
    out = labels.copy()
    if guards.edge_m > 0:
        radius = max(1, int(round(guards.edge_m / metres_per_pixel / 2)))
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
        edges = cv2.dilate(labels, kernel) != cv2.erode(labels, kernel)
        out[edges] = IGNORE
    if guards.canopy:
        out[_foliage(image) & np.isin(labels, [int(Cls.SIDEWALK), int(Cls.PAVED)])] = IGNORE
    h, w = labels.shape
    for x0, y0, x1, y1 in agents if guards.agents_px is not None else ():
        m = guards.agents_px
        out[max(int(y0) - m, 0) : min(int(y1) + m + 1, h), max(int(x0) - m, 0) : min(int(x1) + m + 1, w)] = IGNORE
    return out


def load_campus_maps(
    root: str | Path, places: tuple[str, ...] = PLACES, guards: MapGuards = MapGuards(), teaching: Teaching = Teaching()
) -> list[LabelledImage]:
    """Every frame of `places` that has a map, its labels in riskland's ids with the guards and
    the teaching applied, named stanford/<place>_video<N>."""
    root = Path(root)
    unknown = sorted(set(places) - set(PLACES))
    if unknown:
        raise RisklandError(f"unknown Stanford place {unknown[0]!r} (known: {', '.join(PLACES)})")
    maps = sorted((root / "semantic").glob("*.png"))
    if not maps:
        raise RisklandError(f"{root}: no maps in semantic/ (expected the Stanford Drone Dataset folder of ../shared/data)")
    scales = _scales(root)
    out = []
    for map_path in maps:
        match = _FRAME.match(map_path.stem)
        if match is None or match["place"] not in places:
            continue
        image = cv2.imread(str(root / "frames" / f"{map_path.stem}.jpg"), cv2.IMREAD_COLOR)
        ids = cv2.imread(str(map_path), cv2.IMREAD_UNCHANGED)
        if image is None or ids is None or ids.ndim != 2 or ids.shape != image.shape[:2]:
            raise RisklandError(f"{map_path}: needs frames/{map_path.stem}.jpg of the same size, and a single-channel map")
        key = f"{match['place']}_video{match['video']}"
        if key not in scales:
            raise RisklandError(f"{root / 'estimated_scales.yaml'}: no scale for {key}")
        annotations = root / "annotations" / f"{map_path.stem}.txt"
        boxes = AgentTracks.read_sdd(annotations).at(0.0).boxes if annotations.is_file() else np.zeros((0, 4))
        labels = teaching.apply(image, ids, guard(image, YNET.to_internal(ids), boxes, scales[key], guards))
        out.append(LabelledImage(f"{SOURCE}/{map_path.stem}", image, labels, scales[key]))
    return out
