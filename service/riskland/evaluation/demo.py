"""`riskland demo`: one emulated emergency landing, written out as a video, a plot and a summary.

This is shell code: it owns the files and the progress bar, and drives the pure core through
the emulation loop's observer.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from riskland.config import Config
from riskland.emulation.loop import FlightConfig, FlightStep, LandingResult, Segmenter, fly_landing
from riskland.emulation.scene import Scene
from riskland.geometry import CameraModel, Pose
from riskland.records.overlay import annotate
from riskland.records.trajectory_plot import plot_trajectory
from riskland.records.video import VideoWriter, frame_size, pad_to_16


@dataclass(frozen=True)
class DemoOutputs:
    video: Path
    trajectory: Path
    summary: Path
    result: LandingResult


def run_demo(
    scene: Scene,
    start: Pose,
    config: Config,
    segmenter: Segmenter,
    out_dir: Path,
    *,
    seed: int = 0,
    controlled: bool = True,
    progress: bool = True,
    flight: FlightConfig = FlightConfig(),
) -> DemoOutputs:
    out_dir.mkdir(parents=True, exist_ok=True)
    camera = CameraModel.from_config(config.camera)
    fps = flight.rate_hz / flight.perception_every
    video = VideoWriter(out_dir / "landing.mp4", frame_size(camera), fps)
    bar = tqdm(desc="emulated flight", unit=" s", total=None, disable=not progress, bar_format="{desc}: {n:.1f}{unit} {postfix}")

    def observe(step: FlightStep) -> None:
        d = step.decision
        target = d.target_ne
        distance = math.dist(target, step.pose.ground_xy) if target is not None else None
        if step.view is not None:
            heights = step.heights.height_m if step.heights is not None else None
            video.write(pad_to_16(annotate(step.view.image, step.risk, d, camera, step.pose, config.stabilizer.tau_m, None, heights, config.height.elevated_m)))
        if progress and (round(step.t * flight.rate_hz) % 15 == 0):
            bar.n = step.t
            bar.set_postfix_str(f"{d.state.value:<9} alt {step.pose.altitude_m:5.1f} m  to target {distance if distance is not None else float('nan'):5.1f} m")

    try:
        result = fly_landing(scene, start, config, segmenter, controlled=controlled, flight=flight, seed=seed, observer=observe)
    finally:
        video.close()
        bar.close()
    summary = {
        **result.summary(),
        "scene": scene.name,
        "dynamic": scene.dynamic,
        "controlled": controlled,
        "segmenter": segmenter.name,
        "seed": seed,
        "start_m": {"north": start.north_m, "east": start.east_m, "altitude": start.altitude_m},
        "video_frames": video.frames,
    }
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    verdict = {True: "success", False: "FAILED", None: "no labels to judge by"}[result.success]
    title = f"{scene.name}: {verdict}, {result.time_s or float('nan'):.1f} s, nearest hazard {result.nearest_hazard_m if result.nearest_hazard_m is not None else float('inf'):.1f} m"
    believed = None
    if result.believed is not None and flight.gps_loss_after_s is not None:
        believed = result.believed[result.believed[:, 0] >= flight.gps_loss_after_s]
    if result.position_error_m is not None:
        title += f"\n{result.without_gps_s:.1f} s without GPS; it touched down {result.position_error_m:.2f} m from where it believed"
    plot_trajectory(scene, result.trajectory, result.touchdown_ne, result.success, out_dir / "trajectory.png", title, believed)
    return DemoOutputs(out_dir / "landing.mp4", out_dir / "trajectory.png", out_dir / "summary.json", result)
