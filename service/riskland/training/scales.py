"""Ground scales per image, for datasets shot from altitudes that change from frame to frame (the
Semantic Drone Dataset: 5 to 30 m up). A scale table is a CSV of `stem,metres_per_pixel` (and
optionally `method`), one row per image.

`estimate_scale` reads a frame's scale off labelled objects of known size, as the data's
provenance suggests; `python -m riskland.training.estimate_scales` writes a dataset's table with it.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from riskland.errors import RisklandError
from riskland.perception.classes import Cls

# The apparent length (the long side of its mask's least rotated box) of an object wholly in view.
# A car is about 4.5 m long and a bicycle 1.75 m. People are the loosest yardstick: seen from 5–30 m
# with a wide lens they lean outwards away from the image centre, walk, sit or lie. 1.3 m is their
# median apparent length in the one frame that also shows whole cars (sdd_194, cars at 4.5 m).
KNOWN_LENGTH_M = {Cls.VEHICLE: 4.5, Cls.BIKE: 1.75, Cls.PERSON: 1.3}
_MIN_LENGTH_PX = {Cls.VEHICLE: 100, Cls.BIKE: 40, Cls.PERSON: 20}  # shorter ones are mostly parts
HEADER = ("stem", "metres_per_pixel")  # the columns every scale table has


@dataclass(frozen=True)
class ScaleEstimate:
    metres_per_pixel: float | None  # None: no object of known size wholly in view
    method: str  # e.g. "3 vehicle"


def _lengths_px(labels: np.ndarray, cls: Cls) -> list[float]:
    """Apparent lengths of the objects of `cls` that lie wholly inside the image."""
    count, components, stats, _ = cv2.connectedComponentsWithStats((labels == cls).astype(np.uint8))
    h, w = labels.shape
    lengths = []
    for i in range(1, count):
        x, y, bw, bh, _ = stats[i]
        if x == 0 or y == 0 or x + bw >= w or y + bh >= h:
            continue
        points = np.column_stack(np.nonzero(components[y : y + bh, x : x + bw] == i)).astype(np.float32)
        length = max(cv2.minAreaRect(points)[1])
        if length >= _MIN_LENGTH_PX[cls]:
            lengths.append(float(length))
    return lengths


def estimate_scale(labels: np.ndarray) -> ScaleEstimate:
    """Metres per pixel from the median apparent length of whole vehicles, else bikes, else
    people (riskland class ids in `labels`), in that order of trust."""
    for cls in (Cls.VEHICLE, Cls.BIKE, Cls.PERSON):
        lengths = _lengths_px(labels, cls)
        if lengths:
            return ScaleEstimate(KNOWN_LENGTH_M[cls] / float(np.median(lengths)), f"{len(lengths)} {cls.name.lower()}")
    return ScaleEstimate(None, "none")


def read_scales(path: str | Path) -> dict[str, float]:
    """The table at `path`: stem → metres per pixel. Any malformed row is an error naming the file."""
    path = Path(path)
    try:
        with path.open(newline="") as f:
            reader = csv.DictReader(f)
            if reader.fieldnames is None or not set(HEADER) <= set(reader.fieldnames):
                raise RisklandError(f"{path}: a scale table needs the columns {', '.join(HEADER)}, got {reader.fieldnames}")
            scales: dict[str, float] = {}
            for line, row in enumerate(reader, start=2):
                stem = (row["stem"] or "").strip()
                try:
                    value = float(row["metres_per_pixel"])
                except (TypeError, ValueError):
                    value = math.nan
                if not stem or not math.isfinite(value) or value <= 0:
                    raise RisklandError(f"{path}:{line}: expected a stem and metres_per_pixel > 0, got {row['stem']!r}, {row['metres_per_pixel']!r}")
                if stem in scales:
                    raise RisklandError(f"{path}:{line}: {stem!r} is given twice")
                scales[stem] = value
    except OSError as err:
        raise RisklandError(f"{path}: cannot read the scale table ({err.strerror})") from None
    if not scales:
        raise RisklandError(f"{path}: the scale table is empty")
    return scales


def check_covers(path: str | Path, scales: dict[str, float], stems: list[str]) -> None:
    """The table must give exactly the images loaded: a missing stem would be trained at a wrong
    scale, and an extra one means the table is for other images."""
    missing, extra = sorted(set(stems) - set(scales)), sorted(set(scales) - set(stems))
    if missing or extra:
        parts = ([f"no scale for {len(missing)} image(s): {', '.join(missing[:5])}"] if missing else []) + (
            [f"{len(extra)} stem(s) match no image: {', '.join(extra[:5])}"] if extra else []
        )
        raise RisklandError(f"{path}: the scale table has {len(scales)} rows for {len(stems)} images; " + "; ".join(parts))
