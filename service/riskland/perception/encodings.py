"""Mappings from the common aerial segmentation datasets into riskland's class set: what training
reads its masks through, and what a scene's `labels_encoding` maps its labels with at load.

Encodings are those of `../shared/data/PALETTES.txt`. A source class that mixes two of riskland's
classes that differ in risk maps to IGNORE, so training neither teaches that trees are safe nor
that lawns are dangerous: UDD's, AeroScapes' and DroneDeploy's "vegetation" (trees and grass
alike) is such a class. One that mixes two safe classes takes the riskier of them, since risk may
be overstated but never understated: DroneDeploy's "ground" (roads, drives, bare earth) is paved.
The Semantic Drone Dataset's "vegetation" is its shrubs, hedges and planted beds (its lawns are
"grass"), so it is tree, as Y-Net's maps draw shrub beds: a bush is no landing surface.
Every mapping is total: an id or colour the dataset does not define maps to IGNORE too.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from riskland.perception.classes import Cls

IGNORE = 254
"""Label value that training skips: ambiguous, unlabelled or no-data pixels."""

_C = Cls


@dataclass(frozen=True)
class IndexEncoding:
    """A dataset whose masks hold class ids."""

    name: str
    classes: tuple[tuple[str, int], ...]  # (source name, riskland id or IGNORE), by source id

    def lut(self) -> np.ndarray:
        table = np.full(256, IGNORE, np.uint8)
        for source_id, (_, target) in enumerate(self.classes):
            table[source_id] = target
        return table

    def to_internal(self, mask: np.ndarray) -> np.ndarray:
        if mask.ndim != 2:
            raise ValueError(f"{self.name} masks hold one class id per pixel, got shape {mask.shape}")
        return self.lut()[mask.astype(np.uint8) if mask.dtype != np.uint8 else mask]


@dataclass(frozen=True)
class ColourEncoding:
    """A dataset whose masks are RGB colours."""

    name: str
    classes: tuple[tuple[str, tuple[int, int, int], int], ...]  # (source name, RGB, riskland id)

    def to_internal(self, mask_rgb: np.ndarray) -> np.ndarray:
        if mask_rgb.ndim != 3 or mask_rgb.shape[2] != 3:
            raise ValueError(f"{self.name} masks are RGB colour images, got shape {mask_rgb.shape}")
        packed = (mask_rgb[..., 0].astype(np.uint32) << 16) | (mask_rgb[..., 1].astype(np.uint32) << 8) | mask_rgb[..., 2]
        out = np.full(mask_rgb.shape[:2], IGNORE, np.uint8)
        for _, (r, g, b), target in self.classes:
            out[packed == ((r << 16) | (g << 8) | b)] = target
        return out


SEMANTIC_DRONE = IndexEncoding(
    "Semantic Drone Dataset",
    (
        ("unlabeled", IGNORE), ("paved-area", _C.SIDEWALK), ("dirt", _C.SOIL), ("grass", _C.GRASS),
        ("gravel", _C.SOIL), ("water", _C.WATER), ("rocks", _C.OBSTACLE), ("pool", _C.WATER),
        ("vegetation", _C.TREE), ("roof", _C.BUILDING), ("wall", _C.BUILDING), ("window", _C.BUILDING),
        ("door", _C.BUILDING), ("fence", _C.OBSTACLE), ("fence-pole", _C.OBSTACLE), ("person", _C.PERSON),
        ("dog", _C.PERSON), ("car", _C.VEHICLE), ("bicycle", _C.BIKE), ("tree", _C.TREE),
        ("bald-tree", _C.TREE), ("ar-marker", _C.OBSTACLE), ("obstacle", _C.OBSTACLE), ("conflicting", IGNORE),
    ),
)
UDD5 = IndexEncoding(
    "UDD5",
    (("Vegetation", IGNORE), ("Building", _C.BUILDING), ("Road", _C.PAVED), ("Vehicle", _C.VEHICLE), ("Other", _C.UNKNOWN)),
)
UDD6 = IndexEncoding(
    "UDD6",
    (("Other", _C.UNKNOWN), ("Facade", _C.BUILDING), ("Road", _C.PAVED), ("Vegetation", IGNORE), ("Vehicle", _C.VEHICLE), ("Roof", _C.BUILDING)),
)
ISPRS = IndexEncoding(
    "ISPRS Potsdam/Vaihingen",
    (
        ("boundary", IGNORE), ("impervious surfaces", _C.PAVED), ("building", _C.BUILDING), ("low vegetation", _C.GRASS),
        ("tree", _C.TREE), ("car", _C.VEHICLE), ("clutter", _C.OBSTACLE),
    ),
)
# LoveDA's "background" is whatever is not one of its six classes; in the shared rural tiles it
# is mostly dirt tracks, embankments and farmyards, with some field. As UNKNOWN (risk 3) it
# taught networks to flag open ground, as AeroScapes' did, so it is ignored too.
LOVEDA = IndexEncoding(
    "LoveDA",
    (
        ("no-data", IGNORE), ("background", IGNORE), ("building", _C.BUILDING), ("road", _C.PAVED),
        ("water", _C.WATER), ("barren", _C.SOIL), ("forest", _C.TREE), ("agriculture", _C.GRASS),
    ),
)
# AeroScapes has no class for open ground but road: its "background" is mostly sidewalks and
# plazas in the shared nadir frames, with some clutter. Mapped to UNKNOWN (risk 3), it taught
# networks to flag paving, so it is ignored: it mixes risks.
AEROSCAPES = IndexEncoding(
    "AeroScapes",
    (
        ("background", IGNORE), ("person", _C.PERSON), ("bike", _C.BIKE), ("car", _C.VEHICLE),
        ("drone", _C.OBSTACLE), ("boat", _C.VEHICLE), ("animal", _C.PERSON), ("obstacle", _C.OBSTACLE),
        ("construction", _C.BUILDING), ("vegetation", IGNORE), ("road", _C.PAVED), ("sky", IGNORE),
    ),
)
FLOODNET = IndexEncoding(
    "FloodNet",
    (
        ("background", _C.UNKNOWN), ("building-flooded", _C.BUILDING), ("building-non-flooded", _C.BUILDING),
        ("road-flooded", _C.WATER), ("road-non-flooded", _C.PAVED), ("water", _C.WATER), ("tree", _C.TREE),
        ("vehicle", _C.VEHICLE), ("pool", _C.WATER), ("grass", _C.GRASS),
    ),
)
DRONEDEPLOY = IndexEncoding(
    "DroneDeploy",
    (
        ("building", _C.BUILDING), ("clutter", _C.OBSTACLE), ("vegetation", IGNORE), ("water", _C.WATER),
        ("ground", _C.PAVED), ("car", _C.VEHICLE),
    ),
)
UAVID = ColourEncoding(
    "UAVid",
    (
        ("clutter", (0, 0, 0), _C.UNKNOWN), ("building", (128, 0, 0), _C.BUILDING), ("road", (128, 64, 128), _C.PAVED),
        ("tree", (0, 128, 0), _C.TREE), ("low-veg", (128, 128, 0), _C.GRASS), ("moving-car", (64, 0, 128), _C.VEHICLE),
        ("static-car", (192, 0, 192), _C.VEHICLE), ("human", (64, 64, 0), _C.PERSON),
    ),
)

# Y-Net's hand-drawn maps of the Stanford Drone Dataset's reference frames (Mangalam et al., ICCV
# 2021; ../shared/data/stanford_drone/semantic/PROVENANCE.txt). Terrain is lawn and bare ground
# alike, so it takes the riskier of the two, as DroneDeploy's ground does. The maps draw no
# people, bikes or cars, and a canopy over a path is often drawn as the pavement below it: what
# the maps leave out is the trainer's to guard against, not the encoding's.
YNET = IndexEncoding(
    "Y-Net SDD semantic maps",
    (("unlabelled", IGNORE), ("pavement", _C.SIDEWALK), ("road", _C.PAVED), ("structure", _C.BUILDING), ("terrain", _C.SOIL), ("tree", _C.TREE)),
)

# riskland's own ids, as `riskland segment --out` and `riskland pseudo-label` write them.
RISKLAND = IndexEncoding("riskland", tuple((c.name.lower(), int(c)) for c in _C))

ENCODINGS: dict[str, IndexEncoding | ColourEncoding] = {
    "sdd": SEMANTIC_DRONE,
    "udd5": UDD5,
    "udd6": UDD6,
    "uavid": UAVID,
    "aeroscapes": AEROSCAPES,
    "isprs": ISPRS,
    "loveda": LOVEDA,
    "floodnet": FLOODNET,
    "dronedeploy": DRONEDEPLOY,
    "ynet": YNET,
    "riskland": RISKLAND,
}
