"""The lockstep closed loop: scene camera → perception → core → dynamics, on the scene clock.

Control runs at a fixed rate (30 Hz by default) and segmentation every `perception_every`
steps. Time comes from the step count, never from the wall clock, so a landing runs as fast as
the machine allows and the same seed gives the same flight. The demo, the tests and the
benchmark all fly through `fly_landing`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from riskland.camera_view import CameraView
from riskland.emulation.scene_camera import SceneCamera
from riskland.config import Config
from riskland.control.lander import Lander, LanderDecision, LanderInput, RiskFrame, State
from riskland.emulation.baseline import UncontrolledLander
from riskland.emulation.depth_camera import noisy_depth
from riskland.emulation.dynamics import DynamicsConfig
from riskland.emulation.scene import Scene
from riskland.emulation.truth import touchdown_truth
from riskland.emulation.vehicle import EmulatedVehicle
from riskland.geometry import CameraModel, Pose
from riskland.perception.classes import load_risk_table, risk_lut
from riskland.perception.height_cue import HeightCue
from riskland.perception.parallax import HeightEstimate
from riskland.perception.visual_position import PositionState, VisualPosition, lander_flags


class Segmenter(Protocol):
    name: str

    def risk(self, view: CameraView) -> np.ndarray: ...


@dataclass(frozen=True)
class FlightConfig:
    rate_hz: float = 30.0
    perception_every: int = 2
    t_max_s: float = 180.0
    dynamics: DynamicsConfig = field(default_factory=DynamicsConfig)
    gps_loss_after_s: float | None = None  # the autopilot loses its position this long after the trigger


@dataclass(frozen=True)
class FlightStep:
    """What the loop hands to an observer (the demo's video, a progress bar) each step."""

    t: float
    pose: Pose  # true pose
    decision: LanderDecision
    view: CameraView | None  # the camera frame, on perception steps
    risk: np.ndarray | None
    heights: HeightEstimate | None = None  # the height cue's estimate, where it runs
    position: PositionState | None = None  # what the lander's position rests on, where the odometry runs


@dataclass
class LandingResult:
    landed: bool
    touchdown_ne: tuple[float, float] | None
    time_s: float | None
    frames: int
    success: bool | None  # None: the scene has no labels to judge by
    nearest_hazard_m: float | None
    touchdown_level: int | None  # the true risk level under the touchdown point
    final_state: str
    wall_s: float
    steps: int
    trajectory: np.ndarray  # (n, 4): t, north, east, altitude of the true pose
    decisions: list[LanderDecision]
    position_error_m: float | None = None  # how far from the true touchdown riskland believed it touched down
    without_gps_s: float | None = None  # flown without the autopilot's position (None: it was never lost)
    believed: np.ndarray | None = None  # (n, 5): t, north, east the lander flew by, and the autopilot's own north, east

    def summary(self) -> dict[str, object]:
        """The record `summary.json` holds; distances to the centimetre, times to the step."""

        def cm(v: float | None) -> float | None:
            return None if v is None else round(v, 2)

        return {
            "landed": self.landed,
            "touchdown_xy_m": [cm(v) for v in self.touchdown_ne] if self.touchdown_ne else None,
            "time_s": None if self.time_s is None else round(self.time_s, 3),
            "frames": self.frames,
            "success": self.success,
            "nearest_hazard_m": cm(self.nearest_hazard_m),
            "touchdown_level": self.touchdown_level,
            "final_state": self.final_state,
            "wall_s": round(self.wall_s, 3),
            "steps": self.steps,
            "position_error_m": cm(self.position_error_m),
            "without_gps_s": None if self.without_gps_s is None else round(self.without_gps_s, 2),
        }


def fly_landing(
    scene: Scene,
    start: Pose,
    config: Config,
    segmenter: Segmenter,
    *,
    controlled: bool = True,
    flight: FlightConfig = FlightConfig(),
    seed: int = 0,
    observer: Callable[[FlightStep], None] | None = None,
) -> LandingResult:
    """Trigger the failsafe at t = 0 over `scene` from `start` and fly until touchdown."""
    wall0 = time.perf_counter()
    camera = CameraModel.from_config(config.camera)
    scene_camera = SceneCamera(scene, camera)
    vehicle = EmulatedVehicle(start, flight.dynamics, seed, scene.surface_height_m)
    lander = Lander(config, camera) if controlled else UncontrolledLander(config, camera, np.random.default_rng(seed))
    height_cue = HeightCue(config.height, camera) if config.height.enabled and controlled else None
    visual = VisualPosition(config.odometry, camera) if config.odometry.enabled and controlled else None
    depth_noise = np.random.default_rng([seed, 3])
    dt = 1.0 / flight.rate_hz
    trajectory, decisions, believed = [], [], []
    frames, touchdown_t, t_lost = 0, None, None
    for i in range(int(flight.t_max_s * flight.rate_hz) + 1):
        t = i * dt
        if flight.gps_loss_after_s is not None and t >= flight.gps_loss_after_s and t_lost is None:
            vehicle.lose_position()
            t_lost = t
        lost = t_lost is not None
        telemetry = vehicle.telemetry(t)
        view = risk = frame = heights = surface = position = None
        perceive = controlled and i % flight.perception_every == 0 and not vehicle.landed
        if perceive:
            view = scene_camera.render(vehicle.pose, t)
        if visual is not None:
            if view is not None:
                visual.on_frame(view.image, t, telemetry, lost)
            reported = telemetry
            telemetry, position = visual.correct(telemetry, lost)
            believed.append((t, telemetry.north_m, telemetry.east_m, reported.north_m, reported.east_m))
        if perceive:
            risk = segmenter.risk(view)
            seen_from = telemetry.pose()
            if height_cue is not None:
                depth = noisy_depth(view.depth_m, camera, height_cue.depth_model, depth_noise) if config.height.source != "motion" and view.depth_m is not None else None
                reading = height_cue.read(risk, view.image, seen_from, t, config.risk.high_level, depth)
                risk, heights, surface = reading.risk, reading.estimate, reading.surface
            frame = RiskFrame(t, risk, seen_from, surface)
            frames += 1
        decision = lander.step(LanderInput(t, telemetry, frame, failsafe=(i == 0), **lander_flags(lost, position)))
        decisions.append(decision)
        trajectory.append((t, vehicle.pose.north_m, vehicle.pose.east_m, vehicle.pose.altitude_m))
        if observer is not None:
            observer(FlightStep(t, vehicle.pose, decision, view, risk, heights, position))
        if vehicle.landed:
            touchdown_t = t
            break
        if decision.state is State.HANDBACK:
            break  # the pilot or the operator has it now
        vehicle.command(decision.command)
        vehicle.step(decision.setpoint, dt)

    touchdown = (vehicle.pose.north_m, vehicle.pose.east_m) if vehicle.landed else None
    error = None
    if touchdown is not None and t_lost is not None:
        error = float(np.hypot(telemetry.north_m - touchdown[0], telemetry.east_m - touchdown[1]))
    success, nearest, level = (False, None, None) if scene.labels is not None else (None, None, None)
    if touchdown is not None and scene.labels is not None:
        truth = touchdown_truth(scene, touchdown_t or 0.0, touchdown, risk_lut(load_risk_table(config.perception.risk_table or None)), config.risk.high_level)
        success, nearest, level = truth.success, truth.nearest_hazard_m, truth.risk_at_point
    return LandingResult(
        landed=vehicle.landed,
        touchdown_ne=touchdown,
        time_s=touchdown_t,
        frames=frames,
        success=success,
        nearest_hazard_m=nearest,
        touchdown_level=level,
        final_state=decisions[-1].state.value,
        wall_s=time.perf_counter() - wall0,
        steps=len(decisions),
        trajectory=np.array(trajectory),
        decisions=decisions,
        position_error_m=error,
        without_gps_s=None if t_lost is None else decisions[-1].t - t_lost,
        believed=np.array(believed) if believed else None,
    )


def random_starts(scene: Scene, count: int, seed: int, altitude_m: tuple[float, float] = (20.0, 60.0), margin_m: float = 50.0) -> list[Pose]:
    """Seeded level starts, uniform over the scene less `margin_m` from each edge, any heading."""
    rng = np.random.default_rng(seed)
    half_ns, half_ew = (e / 2 - margin_m for e in scene.extent_m)
    return [
        Pose.at(rng.uniform(-half_ns, half_ns), rng.uniform(-half_ew, half_ew), rng.uniform(*altitude_m), rng.uniform(-np.pi, np.pi))
        for _ in range(count)
    ]
