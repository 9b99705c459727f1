"""`riskland bench`: how long each stage of the core takes per frame.

A seeded ground risk field is flown over along a descending, drifting, slightly tilted path, and
every frame's stage timings are collected. Rendering the risk frames is not timed: it stands in
for the camera and the segmentation network.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from tqdm import tqdm

from riskland.config import Config
from riskland.geometry import CameraModel, GroundGrid, Pose, render_from_ground
from riskland.risk.pipeline import STAGES, RiskPipeline


@dataclass(frozen=True)
class StageStats:
    median_ms: float
    p95_ms: float


def random_risk_field(size_m: float, resolution_m: float, seed: int) -> tuple[np.ndarray, GroundGrid]:
    """Blobs and blocks of every risk level on mostly low-risk ground, centred on the origin."""
    rng = np.random.default_rng(seed)
    n = int(round(size_m / resolution_m))
    field = (rng.random((n // 64 + 1, n // 64 + 1)) < 0.3).astype(np.uint8)
    field = cv2.resize(field, (n, n), interpolation=cv2.INTER_NEAREST)
    for _ in range(int(size_m * size_m / 40)):
        level = int(rng.integers(1, 5))
        centre = (int(rng.integers(n)), int(rng.integers(n)))
        extent = int(rng.uniform(0.3, 6.0) / resolution_m)
        if rng.random() < 0.5:
            cv2.circle(field, centre, extent, level, -1)
        else:
            cv2.rectangle(field, centre, (centre[0] + extent, centre[1] + extent // 2), level, -1)
    return field, GroundGrid(size_m / 2, -size_m / 2, resolution_m)


def flight_pose(i: int, frames: int, start_alt_m: float = 40.0, end_alt_m: float = 2.0) -> Pose:
    """Frame i of a descending drift with a few degrees of roll and pitch."""
    s = i / max(frames - 1, 1)
    return Pose(
        north_m=12.0 * s,
        east_m=-8.0 * s + 1.5 * math.sin(6 * s),
        down_m=-(start_alt_m + (end_alt_m - start_alt_m) * s),
        roll_rad=math.radians(4.0) * math.sin(11 * s),
        pitch_rad=math.radians(-5.0) * math.cos(7 * s),
        yaw_rad=0.4 + 0.3 * s,
    )


def run_core_bench(config: Config, frames: int = 300, seed: int = 0, progress: bool = True) -> dict[str, StageStats]:
    """Per-stage timing of the risk pipeline at the configured camera resolution."""
    camera = CameraModel.from_config(config.camera)
    field, grid = random_risk_field(160.0, 0.05, seed)
    pipeline = RiskPipeline(config, camera)
    pipeline.reset((0.0, 0.0))
    samples: dict[str, list[float]] = {stage: [] for stage in STAGES}
    totals: list[float] = []
    for i in tqdm(range(frames), desc="core bench", unit="frame", disable=not progress, leave=False):
        pose = flight_pose(i, frames)
        risk = render_from_ground(field, grid, camera, pose, border_value=4)
        assessment = pipeline.step(risk, pose, i / 30.0)
        for stage in STAGES:
            samples[stage].append(assessment.timings_ms.get(stage, 0.0))
        totals.append(sum(assessment.timings_ms.values()))
    stats = {stage: StageStats(float(np.median(v)), float(np.percentile(v, 95))) for stage, v in samples.items()}
    stats["core_total"] = StageStats(float(np.median(totals)), float(np.percentile(totals, 95)))
    return stats


def bench_report(config: Config, frames: int, threads: int, seed: int = 0, progress: bool = True) -> dict[str, object]:
    """The numbers `riskland bench --json` prints."""
    cv2.setNumThreads(threads)
    stats = run_core_bench(config, frames, seed, progress)
    report: dict[str, object] = {
        "frames": frames,
        "threads": threads,
        "resolution_px": [config.camera.width_px, config.camera.height_px],
    }
    for stage in STAGES:
        report[stage] = {"median_ms": round(stats[stage].median_ms, 4), "p95_ms": round(stats[stage].p95_ms, 4)}
    report["core_total_ms_median"] = round(stats["core_total"].median_ms, 4)
    report["core_total_ms_p95"] = round(stats["core_total"].p95_ms, 4)
    return report


def format_report(report: dict[str, object]) -> str:
    w, h = report["resolution_px"]  # type: ignore[misc]
    lines = [
        f"riskland core, {report['frames']} frames at {w}×{h}, {report['threads']} threads",
        f"{'stage':<16}{'median ms':>12}{'p95 ms':>10}",
    ]
    for stage in STAGES:
        s = report[stage]
        lines.append(f"{stage:<16}{s['median_ms']:>12.3f}{s['p95_ms']:>10.3f}")  # type: ignore[index]
    lines.append(f"{'core total':<16}{report['core_total_ms_median']:>12.3f}{report['core_total_ms_p95']:>10.3f}")
    return "\n".join(lines)
