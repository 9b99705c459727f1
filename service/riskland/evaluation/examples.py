"""One example landing per configuration for the report: the camera's view as the lander saw it
(risk tinted, spot, p̄ and τ drawn, as `riskland demo` draws them), a few moments from trigger
to touchdown side by side."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from riskland.config import Config
from riskland.emulation.loop import FlightConfig, FlightStep, LandingResult, Segmenter, fly_landing
from riskland.emulation.scene import Scene
from riskland.emulation.scene_camera import SceneCamera
from riskland.geometry import CameraModel, Pose
from riskland.records.overlay import annotate

MOMENTS = 5
WIDTH_PX = 400
EVERY_S = 1.0
MIN_ALTITUDE_M = 0.2


@dataclass(frozen=True)
class ExampleLanding:
    config: str
    trial: int
    strip: np.ndarray  # BGR: MOMENTS annotated frames side by side
    result: LandingResult


def example_landing(scene: Scene, start: Pose, config: Config, segmenter: Segmenter, *, name: str, trial: int, controlled: bool, seed: int,
                    flight: FlightConfig = FlightConfig()) -> ExampleLanding:
    """Fly the trial again (the same seed flies the same landing) and keep a frame a second;
    the strip shows MOMENTS of them evenly spread, the last near touchdown."""
    camera = CameraModel.from_config(config.camera)
    scene_camera = SceneCamera(scene, camera)
    rate_hz = flight.rate_hz  # fly_landing's own step rate
    every = round(EVERY_S * rate_hz)
    kept: list[np.ndarray] = []

    def observe(step: FlightStep) -> None:
        if round(step.t * rate_hz) % every or (step.view is None and step.pose.altitude_m < MIN_ALTITUDE_M):
            return  # on the ground a camera sees nothing: its homography is singular
        # The baseline segments nothing, so its view is rendered here, untinted.
        view = step.view if step.view is not None else scene_camera.render(step.pose, step.t)
        frame = annotate(view.image, step.risk, step.decision, camera, step.pose, config.stabilizer.tau_m)
        kept.append(cv2.resize(frame, (WIDTH_PX, round(frame.shape[0] * WIDTH_PX / frame.shape[1])), interpolation=cv2.INTER_AREA))

    result = fly_landing(scene, start, config, segmenter, controlled=controlled, flight=flight, seed=seed, observer=observe)
    picks = np.unique(np.linspace(0, len(kept) - 1, MOMENTS).round().astype(int))
    gap = np.full((kept[0].shape[0], 6, 3), 255, np.uint8)
    tiles = [tile for i in picks for tile in (kept[i], gap)][:-1]
    return ExampleLanding(name, trial, np.hstack(tiles), result)
