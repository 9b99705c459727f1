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
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402
from tqdm import tqdm  # noqa: E402

from riskland.config import Config  # noqa: E402
from riskland.emulation.loop import FlightConfig, FlightStep, LandingResult, Segmenter, fly_landing  # noqa: E402
from riskland.emulation.scene import Scene  # noqa: E402
from riskland.geometry import CameraModel, Pose  # noqa: E402
from riskland.overlay import STRIP_PX, draw_decision  # noqa: E402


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


def plot_trajectory(scene: Scene, result: LandingResult, path: Path, title: str) -> None:
    """The path over the scene, coloured by altitude, with the start and touchdown marked."""
    traj = result.trajectory
    north, east, alt = traj[:, 1], traj[:, 2], traj[:, 3]
    margin = 25.0
    n0, n1 = north.min() - margin, north.max() + margin
    e0, e1 = east.min() - margin, east.max() + margin
    grid = scene.grid
    (c0, r0), (c1, r1) = grid.to_cell(np.array([n1, e0])), grid.to_cell(np.array([n0, e1]))
    h, w = scene.shape_px
    r0, r1 = int(np.clip(r0, 0, h - 1)), int(np.clip(r1, 1, h))
    c0, c1 = int(np.clip(c0, 0, w - 1)), int(np.clip(c1, 1, w))
    crop = cv2.cvtColor(scene.image_at(0.0)[r0:r1, c0:c1], cv2.COLOR_BGR2RGB)
    (top, left), (bottom, right) = grid.to_ground(np.array([c0 - 0.5, r0 - 0.5])), grid.to_ground(np.array([c1 - 0.5, r1 - 0.5]))

    fig, ax = plt.subplots(figsize=(7, 7), dpi=110)
    ax.imshow(crop, extent=(left, right, bottom, top))
    points = np.stack([east, north], axis=1)
    segments = np.stack([points[:-1], points[1:]], axis=1)
    line = LineCollection(segments, cmap="plasma", linewidths=2.5)
    line.set_array(alt[:-1])
    ax.add_collection(line)
    fig.colorbar(line, ax=ax, fraction=0.046, pad=0.04, label="altitude (m)")
    ax.plot(east[0], north[0], "o", color="white", markeredgecolor="black", markersize=9, label="failsafe")
    if result.touchdown_ne is not None:
        colour = {True: "lime", False: "red", None: "white"}[result.success]
        ax.plot(result.touchdown_ne[1], result.touchdown_ne[0], "*", color=colour, markeredgecolor="black", markersize=18, label="touchdown")
    ax.set_xlim(left, right)
    ax.set_ylim(bottom, top)
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_title(title, fontsize=10)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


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
    plot_trajectory(scene, result, out_dir / "trajectory.png", title)
    return DemoOutputs(out_dir / "landing.mp4", out_dir / "trajectory.png", out_dir / "summary.json", result)
