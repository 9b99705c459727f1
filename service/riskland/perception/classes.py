"""The internal class set for urban landing, and the class → risk table.

Label images hold these ids. `NO_GROUND` (255) marks pixels that show no ground at all, such as
the part of a camera view outside a scene; it maps to the memory's UNKNOWN, not to a risk level.
"""

from __future__ import annotations

from enum import IntEnum
from importlib import resources
from pathlib import Path

import numpy as np

from riskland.config import parse_toml, read_toml
from riskland.errors import ConfigError
from riskland.risk.memory import MAX_LEVEL, UNKNOWN

NO_GROUND = 255


class Cls(IntEnum):
    UNKNOWN = 0
    PAVED = 1  # roads, parking
    SIDEWALK = 2  # sidewalks, plazas
    GRASS = 3  # lawns, low vegetation
    SOIL = 4  # bare soil, gravel
    TREE = 5
    BUILDING = 6  # buildings, roofs
    WATER = 7
    VEHICLE = 8
    PERSON = 9
    BIKE = 10
    OBSTACLE = 11  # poles, clutter


def load_risk_table(path: str | Path | None = None) -> dict[Cls, int]:
    """Risk level per class from TOML (`name = level`); None gives the shipped default.

    Every class must be given: a table that forgets one would quietly call it safe."""
    if path is None:
        source = "built-in risk_table.toml"
        data = parse_toml(resources.files("riskland.perception").joinpath("risk_table.toml").read_text(encoding="utf-8"), source)
    else:
        source = str(path)
        data = read_toml(path, "risk table")
    names = {c.name.lower(): c for c in Cls}
    table: dict[Cls, int] = {}
    for key, level in data.items():
        if key not in names:
            raise ConfigError(f"{source}: {key}: unknown class (known: {', '.join(names)})")
        if not isinstance(level, int) or isinstance(level, bool) or not 0 <= level <= MAX_LEVEL:
            raise ConfigError(f"{source}: {key}: risk level must be an integer 0..{MAX_LEVEL}, got {level!r}")
        table[names[key]] = level
    missing = [name for name, c in names.items() if c not in table]
    if missing:
        raise ConfigError(f"{source}: {missing[0]}: no risk level given (every class needs one)")
    return table


def risk_lut(table: dict[Cls, int]) -> np.ndarray:
    """A 256-entry lookup from class id to risk level; NO_GROUND and unused ids give UNKNOWN."""
    lut = np.full(256, UNKNOWN, np.uint8)
    for cls, level in table.items():
        lut[int(cls)] = level
    return lut


def class_name(class_id: int) -> str:
    """A label id as the risk table names it; `no ground` for NO_GROUND (outside the scene)."""
    if class_id == NO_GROUND:
        return "no ground"
    try:
        return Cls(class_id).name.lower()
    except ValueError:
        return f"id {class_id}"
