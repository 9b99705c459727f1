"""`riskland replay LOG --out DIR`: see what the daemon decided, from its flight log.

Each emergency in the log becomes an annotated video, drawn as `riskland demo` draws its own
and as the daemon does live with `log.video`: the camera view, its risk, the spot chosen, the
mean spot and the state. A flight with the scene camera is rendered again, exactly: the log
holds the configuration, the scene's clock origin, and the pose and time of every frame, and
the same network segments it again. A real camera's frames are not in the log, so its
decisions are drawn over a black frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from riskland.camera.scene_source import SceneSource, open_scene
from riskland.config import config_from_dict
from riskland.control.lander import TERMINAL, Event, LanderDecision
from riskland.errors import RisklandError
from riskland.geometry import CameraModel, Pose
from riskland.records.decision_log import decision_from_dict, json_lines
from riskland.emulation.segmenters import open_segmenter
from riskland.records.video import LandingVideo


@dataclass
class Emergency:
    """One emergency's decisions with their frames' poses, and the name of its landing record."""

    steps: list[tuple[LanderDecision, Pose | None]] = field(default_factory=list)
    name: str | None = None


def read_flight_log(path: Path) -> tuple[dict, dict, list[Emergency]]:
    """The configuration, the ready event and the emergencies of a flight log, up to a torn
    last line (a killed process's); a line that is not JSON elsewhere, or a log without the
    daemon's start, is an error naming the file."""
    config = ready = None
    emergencies: list[Emergency] = []
    current: Emergency | None = None
    for number, record in json_lines(path, "flight-log record"):
        try:
            kind = record.get("kind")
            if kind == "event" and record["what"] == "config":
                config = record["config"]
            elif kind == "event" and record["what"] == "ready":
                ready = record
            elif kind == "event" and record["what"] == "landing" and emergencies:
                emergencies[-1].name = Path(record["path"]).stem
            elif kind == "decision":
                decision = decision_from_dict(record)
                if decision.event is Event.FAILSAFE:
                    current = Emergency()
                    emergencies.append(current)
                if current is not None:
                    pose = record.get("frame_pose")
                    current.steps.append((decision, Pose(**pose) if pose else None))
                    if decision.state in TERMINAL:
                        current = None
        except (ValueError, KeyError, TypeError, AttributeError) as err:
            raise RisklandError(f"{path}:{number}: not a riskland flight-log record ({err})") from None
    if config is None or ready is None:
        raise RisklandError(f"{path}: no configuration or ready event: not a flight log of riskland serve, or one cut short before it connected")
    return config, ready, emergencies


def replay(log_path: str | Path, out_dir: str | Path, progress: bool = True) -> list[Path]:
    """Write one video per emergency of the log into `out_dir`; their paths."""
    log_path, out_dir = Path(log_path), Path(out_dir)
    data, ready, emergencies = read_flight_log(log_path)
    if not emergencies:
        raise RisklandError(f"{log_path}: no emergency in this log: nothing to replay")
    config = config_from_dict(data, f"{log_path} (its config event)")
    camera = CameraModel.from_config(config.camera)
    source = SceneSource(open_scene(config.camera), camera, config.camera.origin_ne_m, ready["scene_t0"]) if config.camera.source == "scene" else None
    segmenter = open_segmenter(config.perception) if source is not None else None
    black = np.zeros((camera.height_px, camera.width_px, 3), np.uint8)
    out_dir.mkdir(parents=True, exist_ok=True)
    videos = []
    for i, emergency in enumerate(emergencies, start=1):
        path = out_dir / f"{emergency.name or f'emergency-{i}'}.mp4"
        video = LandingVideo(path, camera, config.stabilizer.tau_m, config.service.perception_rate_hz, block=True)
        t_trigger = emergency.steps[0][0].t
        framed = [(d, pose) for d, pose in emergency.steps if d.frame is not None and pose is not None]
        for decision, pose in tqdm(framed, desc=path.name, unit="frame", disable=not progress, leave=False):
            image, risk = black, None
            if source is not None and segmenter is not None:
                view = source.grab(decision.frame.t, lambda t, pose=pose: pose)  # type: ignore[union-attr]
                image, risk = view.image, segmenter.risk(view)
            video.add(image, risk, decision, pose, decision.t - t_trigger)
        video.close()
        videos.append(path)
    return videos
