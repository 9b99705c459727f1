"""Heights for a scene that has only labels: one rule for the synthetic block and the Stanford maps.

Each connected building region gets one flat roof height; each connected tree region a crown
that rises from its edge to a height of its own over `crown_edge_m` (a dome, flat on top where
a canopy is wide); parked vehicles and obstacles a fixed height; the rest is ground, at 0. The
draws come from a seeded stream of their own, so the same labels and seed give the same world.
Agents (people, moving cars) stay on the ground: they are drawn over the rendered frame.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from riskland.perception.classes import Cls


@dataclass(frozen=True)
class HeightRule:
    roof_m: tuple[float, float] = (4.0, 15.0)  # a building's roof, uniform in this range
    crown_m: tuple[float, float] = (5.0, 12.0)  # a tree region's top
    crown_edge_m: float = 2.0  # how far in from its edge a crown reaches its top
    vehicle_m: float = 1.5
    obstacle_m: float = 1.0


def heights_from_labels(labels: np.ndarray, metres_per_pixel: float, seed: int | list[int] = 0, rule: HeightRule = HeightRule()) -> np.ndarray:
    """Float32 metres above the ground for every pixel of a class-id image."""
    rng = np.random.default_rng(seed)
    heights = np.zeros(labels.shape, np.float32)
    heights[labels == Cls.VEHICLE] = rule.vehicle_m
    heights[labels == Cls.OBSTACLE] = rule.obstacle_m

    roofs, roof_ids = cv2.connectedComponents((labels == Cls.BUILDING).astype(np.uint8), connectivity=4)
    roof_lut = np.concatenate([[0.0], rng.uniform(*rule.roof_m, roofs - 1)]).astype(np.float32)
    heights = np.where(roof_ids > 0, roof_lut[roof_ids], heights)

    trees = (labels == Cls.TREE).astype(np.uint8)
    crowns, crown_ids = cv2.connectedComponents(trees, connectivity=8)
    top_lut = np.concatenate([[0.0], rng.uniform(*rule.crown_m, crowns - 1)]).astype(np.float32)
    inward = cv2.distanceTransform(trees, cv2.DIST_L2, 5) * metres_per_pixel / rule.crown_edge_m
    dome = np.sqrt(1.0 - (1.0 - np.minimum(inward, 1.0)) ** 2)
    return np.where(crown_ids > 0, top_lut[crown_ids] * dome, heights).astype(np.float32)


def write_scene_with_heights(manifest: Path, out_dir: Path, seed: int = 0, rule: HeightRule = HeightRule()) -> Path:
    """A copy of a labelled scene's manifest that also carries heights from its labels: the
    heights PNG and the manifest are written to `out_dir` (the data stays where it is: the copy
    points at it), and the new manifest's path is returned."""
    from riskland.config import read_toml
    from riskland.emulation.scene import HEIGHT_UNIT_M, SceneError, heights_to_png, load_scene

    scene = load_scene(manifest)
    if scene.labels is None:
        raise SceneError(f"{manifest}: no labels to derive heights from")
    data = read_toml(manifest, "scene manifest", SceneError)
    base = manifest.resolve().parent
    out_dir.mkdir(parents=True, exist_ok=True)
    heights_path = out_dir / f"{scene.name}-heights.png"
    cv2.imwrite(str(heights_path), heights_to_png(heights_from_labels(scene.labels, scene.metres_per_pixel, seed, rule)))
    lines = [f"# {manifest.name} with heights from its labels (riskland scene-heights; {HEIGHT_UNIT_M * 100:.0f} cm units)"]
    for key, value in data.items():
        if key in ("background", "labels", "agents", "srt"):
            value = str((base / value).resolve())
        lines.append(f"{key} = {json.dumps(value)}")
    lines.append(f"heights = {json.dumps(str(heights_path.resolve()))}")
    out = out_dir / f"{scene.name}.toml"
    out.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return out
