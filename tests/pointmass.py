"""A point-mass multirotor integrated in the tests, and a helper that flies the core over a
ground risk raster. No images: the risk frame is the raster seen through the camera geometry."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from riskland.config import Config
from riskland.control.lander import Command, Lander, LanderDecision, LanderInput, RiskFrame, TERMINAL
from riskland.control.setpoint import Setpoint
from riskland.geometry import CameraModel, GroundGrid, Pose, render_from_ground
from riskland.telemetry import FlightMode, Telemetry

G = 9.81


@dataclass
class PointMass:
    """Tilt makes horizontal thrust, attitude and climb follow their setpoints with a lag."""

    north_m: float
    east_m: float
    altitude_m: float
    yaw_rad: float = 0.0
    drag_per_s: float = 0.32  # VIVA-SAFELAND's 0.15 kg/s linear drag on 0.468 kg
    attitude_tau_s: float = 0.1
    climb_tau_s: float = 0.3
    land_speed_m_s: float = 0.7
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))  # north, east, up
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    mode: FlightMode = FlightMode.OTHER
    landed: bool = False

    def command(self, command: Command) -> None:
        if command is Command.START_OFFBOARD:
            self.mode = FlightMode.OFFBOARD
        elif command is Command.LAND:
            self.mode = FlightMode.LAND
        elif command in (Command.HOLD, Command.RELEASE):
            self.mode = FlightMode.OTHER

    def step(self, setpoint: Setpoint | None, dt: float) -> None:
        if self.landed:
            return
        if self.mode is FlightMode.LAND or setpoint is None:
            # The autopilot's own land mode: level, brake, descend at a fixed rate.
            roll_c, pitch_c = 0.0, 0.0
            climb_c = -self.land_speed_m_s if self.mode is FlightMode.LAND else 0.0
            self.velocity[:2] *= math.exp(-2.0 * dt)
        else:
            roll_c, pitch_c, climb_c = setpoint.roll_rad, setpoint.pitch_rad, setpoint.climb_m_s
            self.yaw_rad = setpoint.yaw_rad
        a = dt / (self.attitude_tau_s + dt)
        self.roll_rad += a * (roll_c - self.roll_rad)
        self.pitch_rad += a * (pitch_c - self.pitch_rad)
        forward, right = -G * math.tan(self.pitch_rad), G * math.tan(self.roll_rad)
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        accel = np.array([c * forward - s * right, s * forward + c * right]) - self.drag_per_s * self.velocity[:2]
        self.velocity[:2] += accel * dt
        self.velocity[2] += dt / (self.climb_tau_s + dt) * (climb_c - self.velocity[2])
        self.north_m += self.velocity[0] * dt
        self.east_m += self.velocity[1] * dt
        self.altitude_m += self.velocity[2] * dt
        if self.altitude_m <= 0.0:
            self.altitude_m, self.landed, self.velocity[:] = 0.0, True, 0.0

    def pose(self) -> Pose:
        return Pose(self.north_m, self.east_m, -self.altitude_m, self.roll_rad, self.pitch_rad, self.yaw_rad)

    def telemetry(self, t: float) -> Telemetry:
        p = self.pose()
        return Telemetry(p.north_m, p.east_m, p.down_m, p.roll_rad, p.pitch_rad, p.yaw_rad, t=t, mode=self.mode, landed=self.landed)


def fly(
    config: Config,
    vehicle: PointMass,
    risk_field: np.ndarray | Callable[[PointMass], np.ndarray],
    grid: GroundGrid,
    *,
    rate_hz: float = 30.0,
    frame_every: int = 2,
    t_max_s: float = 120.0,
) -> list[LanderDecision]:
    """Trigger the failsafe at t = 0 and fly until the lander stops or the vehicle lands. A
    callable `risk_field` gives the ground as it is for the vehicle's state (a hazard that
    appears during the descent)."""
    camera = CameraModel.from_config(config.camera)
    lander = Lander(config, camera)
    decisions: list[LanderDecision] = []
    dt = 1.0 / rate_hz
    for i in range(int(t_max_s * rate_hz)):
        t = i * dt
        frame = None
        if i % frame_every == 0 and vehicle.altitude_m > 0.2:
            pose = vehicle.pose()
            ground = risk_field(vehicle) if callable(risk_field) else risk_field
            frame = RiskFrame(t, render_from_ground(ground, grid, camera, pose, border_value=4), pose)
        decision = lander.step(LanderInput(t, vehicle.telemetry(t), frame, failsafe=(i == 0)))
        decisions.append(decision)
        vehicle.command(decision.command)
        vehicle.step(decision.setpoint, dt)
        if decision.state in TERMINAL:
            break
    return decisions


def ring_field(centre_ne: tuple[float, float], ring_m: float = 1.5, size_m: float = 120.0, resolution_m: float = 0.05) -> tuple[np.ndarray, GroundGrid]:
    """Risk that grows one level every `ring_m` from a single lowest-risk point, on a raster
    centred on the origin; everything past 4 rings is level 4."""
    n = int(size_m / resolution_m)
    grid = GroundGrid(size_m / 2, -size_m / 2, resolution_m)
    cols, rows = np.meshgrid(np.arange(n), np.arange(n))
    ne = grid.to_ground(np.stack([cols, rows], axis=-1).astype(float))
    r = np.hypot(ne[..., 0] - centre_ne[0], ne[..., 1] - centre_ne[1])
    return np.minimum(np.floor(r / ring_m), 4).astype(np.uint8), grid
