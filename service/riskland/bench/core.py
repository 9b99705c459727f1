"""`riskland bench`: how long each stage of the core takes per frame.

A seeded ground risk field is flown over along a descending, drifting, slightly tilted path, and
every frame's stage timings are collected. Rendering the risk frames is not timed: it stands in
for the camera and the segmentation network. Then a few whole emulated landings are flown, for
the wall time per landing and the emulated frame rate.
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


def run_emulation_bench(config: Config, landings: int, seed: int = 0, progress: bool = True) -> dict[str, float]:
    """Whole emulated landings over the synthetic scene with the oracle segmenter."""
    from riskland.emulation.loop import fly_landing, random_starts
    from riskland.emulation.synthetic import generate_scene
    from riskland.emulation.label_segmenter import LabelSegmenter

    scene = generate_scene(seed)
    segmenter = LabelSegmenter(config.perception.risk_table or None)
    results = [
        fly_landing(scene, start, config, segmenter, seed=i)
        for i, start in enumerate(tqdm(random_starts(scene, landings, seed + 1), desc="emulated landings", disable=not progress, leave=False))
    ]
    wall = sum(r.wall_s for r in results)
    return {
        "landings": landings,
        "wall_s_per_landing": round(wall / landings, 3),
        "landings_per_min": round(60 * landings / wall, 1),
        "emulated_s_per_landing": round(sum(r.time_s or 0.0 for r in results) / landings, 2),
        "real_time_factor": round(sum(r.time_s or 0.0 for r in results) / wall, 2),
        "control_steps_per_s": round(sum(r.steps for r in results) / wall, 1),
        "camera_frames_per_s": round(sum(r.frames for r in results) / wall, 1),
    }


def run_height_bench(config: Config, frames: int, seed: int = 0, progress: bool = True) -> dict[str, object]:
    """The 2.5D scene camera and the height cue, per frame, along the bench's flight path over
    the synthetic block standing up (the height cue's own parameters, enabled or not, each frame
    estimated: `every_frames` divides the cost per frame of a flight)."""
    import dataclasses
    import time

    from riskland.emulation.scene_camera import SceneCamera
    from riskland.emulation.synthetic import SyntheticSpec, generate_scene
    from riskland.perception.height_cue import HeightCue, height_risk

    camera = CameraModel.from_config(config.camera)
    scene_camera = SceneCamera(generate_scene(seed, SyntheticSpec(heights=True)), camera)
    cue = HeightCue(dataclasses.replace(config.height, every_frames=1), camera)
    in_flight = HeightCue(config.height, camera)  # estimating every `every_frames`-th frame, as flight does
    render_ms, cue_ms, flight_ms, known = [], [], [], []
    for i in tqdm(range(frames), desc="height bench", unit="frame", disable=not progress, leave=False):
        pose = flight_pose(i, frames, end_alt_m=10.0)
        t0 = time.perf_counter()
        view = scene_camera.render(pose, i / 15.0)
        t1 = time.perf_counter()
        estimate = cue.update(view.image, pose, i / 15.0)
        height_risk(np.zeros(view.image.shape[:2], np.uint8), estimate, config.height, config.risk.high_level, camera.gsd_m(pose.altitude_m))
        t2 = time.perf_counter()
        flight_estimate = in_flight.update(view.image, pose, i / 15.0)
        height_risk(np.zeros(view.image.shape[:2], np.uint8), flight_estimate, config.height, config.risk.high_level, camera.gsd_m(pose.altitude_m))
        t3 = time.perf_counter()
        render_ms.append((t1 - t0) * 1e3)
        cue_ms.append((t2 - t1) * 1e3)
        flight_ms.append((t3 - t2) * 1e3)
        known.append(estimate.known_share)
    return {
        "render_2_5d_ms_median": round(float(np.median(render_ms)), 3),
        "render_2_5d_ms_p95": round(float(np.percentile(render_ms, 95)), 3),
        "height_cue_ms_median": round(float(np.median(cue_ms)), 3),
        "height_cue_ms_p95": round(float(np.percentile(cue_ms, 95)), 3),
        "height_cue_ms_per_frame_in_flight": round(float(np.mean(flight_ms)), 3),
        "height_known_share_median": round(float(np.median(known)), 3),
        "work_width_px": config.height.work_width_px,
        "every_frames": config.height.every_frames,
        "sweep_heights_m": list(config.height.sweep_heights_m),
    }


def run_odometry_bench(config: Config, frames: int, seed: int = 0, progress: bool = True) -> dict[str, object]:
    """The visual odometry per frame along the bench's flight path over the synthetic block
    standing up (roofs and crowns give wrong measurements it must reject), and its drift over
    the path, by the rendered truth."""
    import time

    from riskland.emulation.scene_camera import SceneCamera
    from riskland.emulation.synthetic import SyntheticSpec, generate_scene
    from riskland.perception.visual_odometry import OdometryParams, VisualOdometry

    camera = CameraModel.from_config(config.camera)
    scene_camera = SceneCamera(generate_scene(seed, SyntheticSpec(heights=True)), camera)
    odometry = VisualOdometry(camera, OdometryParams(min_inliers=config.odometry.min_inliers))
    start = flight_pose(0, frames, end_alt_m=10.0)
    odometry.reset(start.north_m, start.east_m)
    ms, ok = [], 0
    for i in tqdm(range(frames), desc="odometry bench", unit="frame", disable=not progress, leave=False):
        pose = flight_pose(i, frames, end_alt_m=10.0)
        image = scene_camera.render(pose, i / 15.0).image
        t0 = time.perf_counter()
        step = odometry.update(image, i / 15.0, pose)
        ms.append((time.perf_counter() - t0) * 1e3)
        ok += step.ok
    flown = float(np.hypot(pose.north_m - start.north_m, pose.east_m - start.east_m))
    drift = float(np.hypot(step.north_m - pose.north_m, step.east_m - pose.east_m))
    return {
        "odometry_ms_median": round(float(np.median(ms)), 3),
        "odometry_ms_p95": round(float(np.percentile(ms, 95)), 3),
        "ok_share": round(ok / frames, 3),
        "flown_m": round(flown, 2),
        "drift_pct": round(100 * drift / flown, 3),
    }


def run_segment_bench(model_path: str | None, frames: int, threads: int, progress: bool = True) -> dict[str, object]:
    """Frame in, risk image out, at the camera's resolution; and the network alone per batch.

    Speed depends on the architecture only, so without a model file a randomly initialised
    network of the default architecture is timed (and the report says so)."""
    import tempfile
    import time
    from pathlib import Path

    from riskland.perception.classes import Cls
    from riskland.perception.model_meta import ModelMeta
    from riskland.perception.segmenter import NetworkSegmenter
    from riskland.perception.torch_model import export_onnx
    from riskland.perception.unet import UNet

    with tempfile.TemporaryDirectory() as tmp:
        source = model_path
        if not model_path or not Path(model_path).is_file():
            source = str(Path(tmp) / "random.onnx")
            export_onnx(UNet(len(Cls)).eval(), ModelMeta(), source)
        segmenter = NetworkSegmenter(source, threads=threads)
    rng = np.random.default_rng(0)
    frame = rng.integers(0, 255, (360, 640, 3), dtype=np.uint8)
    for _ in range(5):
        segmenter.risk_image(frame)
    times = []
    for _ in tqdm(range(frames), desc="segment bench", unit="frame", disable=not progress, leave=False):
        t0 = time.perf_counter()
        segmenter.risk_image(frame)
        times.append((time.perf_counter() - t0) * 1e3)
    h, w = segmenter.meta.input_hw
    per_batch = {}
    for batch in (1, 4, 8):
        blob = np.zeros((batch, 3, h, w), np.float32)
        segmenter.ids(blob)
        t0 = time.perf_counter()
        for _ in range(5):
            segmenter.ids(blob)
        per_batch[str(batch)] = round((time.perf_counter() - t0) / 5 / batch * 1e3, 3)
    return {
        "weights": model_path if source == model_path else "random (no model file; same architecture)",
        "input_hw": [h, w],
        "segment_ms_median": round(float(np.median(times)), 3),
        "segment_ms_p95": round(float(np.percentile(times, 95)), 3),
        "network_ms_per_frame_by_batch": per_batch,
    }


def bench_report(
    config: Config, frames: int, threads: int, landings: int = 3, seed: int = 0, progress: bool = True, model_path: str | None = None
) -> dict[str, object]:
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
    segment = run_segment_bench(model_path, min(frames, 200), threads, progress)
    report["segment_ms_median"] = segment.pop("segment_ms_median")
    report["segmentation"] = segment
    report["heights"] = run_height_bench(config, min(frames, 150), seed, progress)
    report["odometry"] = run_odometry_bench(config, min(frames, 150), seed, progress)
    if landings:
        report["emulation"] = run_emulation_bench(config, landings, seed, progress)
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
    seg = report["segmentation"]
    lines += [
        "",
        f"segmentation, {w}×{h} frame in, risk image out (net input {seg['input_hw'][1]}×{seg['input_hw'][0]}; weights: {seg['weights']})",  # type: ignore[index]
        f"  median {report['segment_ms_median']:.2f} ms   p95 {seg['segment_ms_p95']:.2f} ms   network per frame by batch: "  # type: ignore[index]
        + ", ".join(f"{b}: {ms:.2f} ms" for b, ms in seg["network_ms_per_frame_by_batch"].items()),  # type: ignore[index]
    ]
    hb = report["heights"]
    config_every = hb["every_frames"]  # type: ignore[index]
    lines += [
        "",
        f"2.5D (the synthetic block standing up; height cue at {hb['work_width_px']} px, planes {hb['sweep_heights_m']} m)",  # type: ignore[index]
        f"  scene camera   median {hb['render_2_5d_ms_median']:.2f} ms   p95 {hb['render_2_5d_ms_p95']:.2f} ms",  # type: ignore[index]
        f"  height cue     median {hb['height_cue_ms_median']:.2f} ms   p95 {hb['height_cue_ms_p95']:.2f} ms per estimate   share of pixels with a height {hb['height_known_share_median']:.2f}",  # type: ignore[index]
        f"                 mean {hb['height_cue_ms_per_frame_in_flight']:.2f} ms per frame in flight (an estimate every {config_every} frames)",  # type: ignore[index]
    ]
    vo = report["odometry"]
    lines += [
        f"  odometry       median {vo['odometry_ms_median']:.2f} ms   p95 {vo['odometry_ms_p95']:.2f} ms per frame   ok {vo['ok_share']:.2f}   drift {vo['drift_pct']:.2f}% of {vo['flown_m']:.1f} m flown",  # type: ignore[index]
    ]
    emulation = report.get("emulation")
    if emulation:
        e = emulation  # type: ignore[assignment]
        lines += [
            "",
            f"emulated landings (synthetic scene, oracle segmenter): {e['landings']}",  # type: ignore[index]
            f"  wall time per landing  {e['wall_s_per_landing']:.2f} s for {e['emulated_s_per_landing']:.1f} s of flight ({e['real_time_factor']:.1f}× real time; {e['landings_per_min']:.1f} landings/min)",  # type: ignore[index]
            f"  camera frames per s    {e['camera_frames_per_s']:.0f}   control steps per s {e['control_steps_per_s']:.0f}",  # type: ignore[index]
        ]
    return "\n".join(lines)
