"""`riskland demo`: one emulated emergency landing, written out as a video, a plot and a summary.

This is shell code: it owns the files and the progress bar, and drives the pure core through
the emulation loop's observer.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import imageio_ffmpeg
import numpy as np
from tqdm import tqdm

from riskland.config import Config
from riskland.emulation.loop import FlightConfig, FlightStep, LandingResult, Segmenter, fly_landing
from riskland.emulation.scene import Scene
from riskland.geometry import CameraModel, Pose
from riskland.overlay import STRIP_PX, draw_decision
from riskland.trajectory_plot import plot_trajectory


@dataclass(frozen=True)
class DemoOutputs:
    video: Path
    trajectory: Path
    summary: Path
    result: LandingResult


class VideoWriter:
    """H.264 in yuv420p with the moov atom first: what browsers and READMEs play. OpenCV's
    bundled FFmpeg writes only MPEG-4 Part 2, which they do not."""

    def __init__(self, path: Path, size: tuple[int, int], fps: float) -> None:
        if size[0] % 16 or size[1] % 16:
            raise ValueError(f"video frames must be multiples of 16 px, got {size}")
        self._writer = imageio_ffmpeg.write_frames(
            str(path),
            size,
            fps=fps,
            codec="libx264",
            pix_fmt_in="bgr24",
            pix_fmt_out="yuv420p",
            quality=None,
            output_params=["-preset", "veryfast", "-crf", "23", "-movflags", "+faststart"],
            macro_block_size=16,
        )
        self._writer.send(None)
        self.frames = 0

    def write(self, frame_bgr: np.ndarray) -> None:
        self._writer.send(np.ascontiguousarray(frame_bgr).tobytes())
        self.frames += 1

    def close(self) -> None:
        self._writer.close()


def _pad_to_16(frame: np.ndarray) -> np.ndarray:
    h, w = frame.shape[:2]
    return cv2.copyMakeBorder(frame, 0, -h % 16, 0, -w % 16, cv2.BORDER_CONSTANT, value=(0, 0, 0))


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
) -> DemoOutputs:
    out_dir.mkdir(parents=True, exist_ok=True)
    camera = CameraModel.from_config(config.camera)
    flight = FlightConfig()
    fps = flight.rate_hz / flight.perception_every
    size = _pad_to_16(np.zeros((camera.height_px + STRIP_PX, camera.width_px, 3), np.uint8)).shape[1::-1]
    video = VideoWriter(out_dir / "landing.mp4", size, fps)
    bar = tqdm(desc="emulated flight", unit=" s", total=None, disable=not progress, bar_format="{desc}: {n:.1f}{unit} {postfix}")

    def observe(step: FlightStep) -> None:
        d = step.decision
        target = d.target_ne
        distance = math.dist(target, step.pose.ground_xy) if target is not None else None
        if step.view is not None:
            frame = draw_decision(step.view.image, step.risk, d, camera, step.pose, distance, config.stabilizer.tau_m)
            video.write(_pad_to_16(frame))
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
    plot_trajectory(scene, result.trajectory, result.touchdown_ne, result.success, out_dir / "trajectory.png", title)
    return DemoOutputs(out_dir / "landing.mp4", out_dir / "trajectory.png", out_dir / "summary.json", result)
