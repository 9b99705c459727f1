"""Scores of a segmenter on labelled images: what landing depends on, not only mIoU.

High-risk IoU compares pixels at risk ≥ γ_r, prediction (the segmenter's own risk image, so
confidence-aware risk counts) against truth (the risk table's level of the true class). Because calling
everything dangerous scores well on it, the share of safe ground (classes the table rates at most 2,
and below γ_r) flagged high is reported beside it, and the share of grass, the landing spot itself.
Agent recall is the share of person, vehicle and bike pixels given a high risk, whatever class
they are called: a car read as a person is still avoided.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from riskland.errors import RisklandError
from riskland.perception.classes import Cls
from riskland.training.data import LabelledImage, SampleSpec, SyntheticViews
from riskland.perception.encodings import IGNORE

_EVAL_GSD_M = 0.08  # about 15 m up with the default camera and a 320-wide input
_SAFE_READ_MAX = 1  # risk at which ground reads as a landing spot (grass 0, soil 1)


@dataclass(frozen=True)
class Scores:
    class_iou: dict[str, float]
    miou: float
    high_risk_iou: float
    vehicle_recall: float | None
    safe_flagged_high: float
    pixels: int
    agent_recall: float | None = None
    grass_flagged_high: float | None = None
    # Where the false alarms are: each true class's share flagged high, and what the network
    # called the safe ground it flagged (shares of those pixels, by predicted class).
    class_flagged_high: dict[str, float] = field(default_factory=dict)
    safe_flagged_as: dict[str, float] = field(default_factory=dict)
    # Each true class's share read safe (risk at most 1, where a lander would set down), and its
    # labelled pixels, so that shares over several classes can be pooled.
    class_read_safe: dict[str, float] = field(default_factory=dict)
    class_pixels: dict[str, int] = field(default_factory=dict)


@dataclass(frozen=True)
class CampusScores:
    """What the Stanford campus maps can say (they draw no agents): the issue's five figures."""

    high_risk_iou: float  # structure and tree against terrain and paving
    terrain_read_safe: float | None  # risk ≤ 1
    terrain_flagged_high: float | None
    paving_flagged_high: float | None  # pavement and road
    hazard_read_safe: float | None  # structure and tree read safe: the dangerous error
    # Structure and tree read below high risk (as paving or safer): what a lander that finds no
    # safe spot and settles for the best in view can still set down on.
    hazard_not_high: float | None


def _pooled(shares: dict[str, float], pixels: dict[str, int], classes: tuple[str, ...]) -> float | None:
    total = sum(pixels.get(c, 0) for c in classes)
    return sum(shares.get(c, 0.0) * pixels.get(c, 0) for c in classes) / total if total else None


def campus_scores(scores: Scores) -> CampusScores:
    """The campus figures of scores taken over Y-Net-mapped frames."""
    flagged, safe, pixels = scores.class_flagged_high, scores.class_read_safe, scores.class_pixels
    terrain, paving, hazards = ("soil",), ("sidewalk", "paved"), ("building", "tree")
    hazard_high = _pooled(flagged, pixels, hazards)
    return CampusScores(
        high_risk_iou=scores.high_risk_iou,
        terrain_read_safe=_pooled(safe, pixels, terrain),
        terrain_flagged_high=_pooled(flagged, pixels, terrain),
        paving_flagged_high=_pooled(flagged, pixels, paving),
        hazard_read_safe=_pooled(safe, pixels, hazards),
        hazard_not_high=None if hazard_high is None else 1.0 - hazard_high,
    )


def _windows(pair: LabelledImage, input_hw: tuple[int, int], gsd_m: float) -> list[tuple[slice, slice]]:
    """Tiles of the camera's aspect whose ground scale, once resized to the input, is `gsd_m`
    (or the image's own, when it is coarser)."""
    h, w = pair.labels.shape
    ww = min(w, int(round(input_hw[1] * max(gsd_m, pair.metres_per_pixel) / pair.metres_per_pixel)))
    wh = min(h, int(round(ww * input_hw[0] / input_hw[1])))
    tiles = []
    for y in range(0, max(h - wh, 0) + 1, max(wh // 2, 1)):
        for x in range(0, max(w - ww, 0) + 1, max(ww // 2, 1)):
            tiles.append((slice(y, y + wh), slice(x, x + ww)))
    return tiles


def safe_classes(risk_lut: np.ndarray, high_level: int = 3) -> np.ndarray:
    """Which class ids count as safe ground: rated at most 2 (paved, sidewalk, grass, soil) and
    below γ_r."""
    return risk_lut[: len(Cls)].astype(int) <= min(2, high_level - 1)


@dataclass(frozen=True)
class Counts:
    """The pixel counts that Scores are made of; counts over two sets of images add up to the
    counts over both."""

    confusion: np.ndarray  # true class × predicted class
    flagged: np.ndarray  # true class × (predicted risk below γ_r, at or above)
    flagged_as: np.ndarray  # true class × predicted class, of the pixels flagged high
    read_safe: np.ndarray  # true class, predicted risk at most 1
    high_level: int  # γ_r: the risk from which a pixel counts as flagged high

    def __add__(self, other: Counts) -> Counts:
        if other.high_level != self.high_level:
            raise RisklandError(f"counts flagged at risk {self.high_level} and {other.high_level} do not add up")
        return Counts(self.confusion + other.confusion, self.flagged + other.flagged, self.flagged_as + other.flagged_as,
            self.read_safe + other.read_safe, self.high_level)


def count(segmenter, pairs: list[LabelledImage], high_level: int = 3, gsd_m: float = _EVAL_GSD_M) -> Counts:
    """The counts over every pair, each seen by the network at `gsd_m` metres per input pixel."""
    n = len(Cls)
    confusion = np.zeros((n, n), np.int64)
    flagged = np.zeros((n, 2), np.int64)
    flagged_as = np.zeros((n, n), np.int64)
    read_safe = np.zeros(n, np.int64)
    for pair in pairs:
        for rows, cols in _windows(pair, segmenter.meta.input_hw, gsd_m):
            truth = pair.labels[rows, cols]
            pred, risk = segmenter.classes_and_risk(np.ascontiguousarray(pair.image[rows, cols]))
            keep = truth != IGNORE
            true_ids, pred_ids = truth[keep].astype(np.int64), pred[keep]
            confusion += np.bincount(true_ids * n + pred_ids, minlength=n * n).reshape(n, n)
            high_here = risk[keep] >= high_level
            flagged += np.bincount(true_ids * 2 + high_here, minlength=n * 2).reshape(n, 2)
            flagged_as += np.bincount(true_ids[high_here] * n + pred_ids[high_here], minlength=n * n).reshape(n, n)
            read_safe += np.bincount(true_ids[risk[keep] <= _SAFE_READ_MAX], minlength=n)
    return Counts(confusion, flagged, flagged_as, read_safe, high_level)


def evaluate(segmenter, pairs: list[LabelledImage], risk_lut: np.ndarray, high_level: int = 3, gsd_m: float = _EVAL_GSD_M) -> Scores:
    """Scores over every pair, each seen by the network at `gsd_m` metres per input pixel;
    `risk_lut` rates the true classes."""
    return scores(count(segmenter, pairs, high_level, gsd_m), risk_lut)


def scores(counts: Counts, risk_lut: np.ndarray) -> Scores:
    """The Scores that `counts` give, high from the level they were flagged at; `risk_lut` rates
    the true classes."""
    n, high_level = len(Cls), counts.high_level
    confusion, flagged, flagged_as, read_safe = counts.confusion, counts.flagged, counts.flagged_as, counts.read_safe
    tp = np.diag(confusion).astype(float)
    union = confusion.sum(0) + confusion.sum(1) - tp
    present = confusion.sum(1) > 0
    iou = {Cls(i).name.lower(): float(tp[i] / union[i]) for i in range(n) if present[i]}
    level = risk_lut[:n].astype(int)
    high = level >= high_level
    both = flagged[high, 1].sum()
    either = flagged[high].sum() + flagged[:, 1].sum() - both
    safe = safe_classes(risk_lut, high_level)
    vehicles = confusion[int(Cls.VEHICLE)].sum()
    agents = [int(Cls.PERSON), int(Cls.VEHICLE), int(Cls.BIKE)]
    agent_pixels = confusion[agents].sum()
    grass = confusion[int(Cls.GRASS)].sum()
    safe_flags = flagged_as[safe].sum(0)
    return Scores(
        class_iou=iou,
        miou=float(np.mean(list(iou.values()))) if iou else 0.0,
        high_risk_iou=float(both / either) if either else 1.0,
        vehicle_recall=float(tp[int(Cls.VEHICLE)] / vehicles) if vehicles else None,
        safe_flagged_high=float(flagged[safe, 1].sum() / max(flagged[safe].sum(), 1)),
        pixels=int(confusion.sum()),
        agent_recall=float(flagged[agents, 1].sum() / agent_pixels) if agent_pixels else None,
        grass_flagged_high=float(flagged[int(Cls.GRASS), 1] / grass) if grass else None,
        class_flagged_high={Cls(i).name.lower(): float(flagged[i, 1] / flagged[i].sum()) for i in range(n) if present[i]},
        safe_flagged_as={Cls(i).name.lower(): float(safe_flags[i] / safe_flags.sum()) for i in range(n) if safe_flags[i]},
        class_read_safe={Cls(i).name.lower(): float(read_safe[i] / flagged[i].sum()) for i in range(n) if present[i]},
        class_pixels={Cls(i).name.lower(): int(flagged[i].sum()) for i in range(n) if present[i]},
    )


def synthetic_validation(count: int = 40, seed: int = 77, gsd_m: float | None = None) -> list[LabelledImage]:
    """Camera views of synthetic scenes made from seeds no training run draws (training uses
    scenes 0..7 of its own seed), at a random ground scale or at `gsd_m`."""
    views = SyntheticViews(SampleSpec(input_hw=(360, 640)), pool_size=min(4, count), seed=seed)
    rng = np.random.default_rng(seed)
    # At _EVAL_GSD_M the windows are network-sized, so the network sees each view at its own scale.
    return [LabelledImage(f"synthetic/{i}", *views.sample(rng, gsd_m), _EVAL_GSD_M) for i in range(count)]
