"""A multirotor model compatible with VIVA-SAFELAND's.

Mass 0.468 kg and linear drag 0.15 N·s/m against the air, a first-order attitude response
(τ = 0.1 s) to the commanded roll and pitch, a rate-limited yaw, and thrust along body-up. A
vertical-speed loop turns the commanded climb rate into thrust, as an autopilot's attitude mode
with climb-rate input does (PI, so drag leaves no steady error). Optional wind (mean plus Ornstein-Uhlenbeck gusts) and sensor noise.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from riskland.geometry import Pose, rotation_world_from_body

G = 9.81


@dataclass(frozen=True)
class DynamicsConfig:
    mass_kg: float = 0.468
    drag_n_s_m: float = 0.15
    attitude_tau_s: float = 0.1
    max_yaw_rate_rad_s: float = math.radians(90.0)
    max_thrust_n: float = 2.0 * 0.468 * G
    climb_gain_per_s: float = 4.0  # vertical-speed loop: vertical acceleration per m/s of error
    climb_integral_per_s2: float = 4.0  # ... and its integral, which takes out drag and load
    wind_ne_m_s: tuple[float, float] = (0.0, 0.0)
    gust_sigma_m_s: float = 0.0
    gust_tau_s: float = 2.0
    position_noise_m: float = 0.0
    attitude_noise_rad: float = 0.0


GUST_SHARE = 0.25  # a --wind's gusts: their standard deviation, as a share of its mean speed


def wind_from_spec(spec: str, base: DynamicsConfig = DynamicsConfig()) -> DynamicsConfig:
    """`SPEED[@DIRECTION]`: a steady wind of SPEED m/s from DIRECTION degrees (where it blows
    from, clockwise from north, as a weather report and ArduPilot's SIM_WIND_DIR give it; 0 by
    default), with Ornstein-Uhlenbeck gusts of GUST_SHARE of the speed over `gust_tau_s`."""
    speed_text, _, direction_text = spec.partition("@")
    try:
        speed, direction = float(speed_text), float(direction_text or 0.0)
    except ValueError:
        raise ValueError(f"--wind: SPEED[@DIRECTION] in m/s and degrees, e.g. 4@270, got {spec!r}") from None
    if not (math.isfinite(speed) and math.isfinite(direction) and 0 <= speed <= 30):
        raise ValueError(f"--wind: a speed from 0 to 30 m/s and a finite direction, got {spec!r}")
    blows_to = math.radians(direction + 180.0)
    wind = (speed * math.cos(blows_to), speed * math.sin(blows_to))
    return replace(base, wind_ne_m_s=wind, gust_sigma_m_s=GUST_SHARE * speed)


@dataclass
class MultirotorState:
    position_ned: np.ndarray = field(default_factory=lambda: np.zeros(3))
    velocity_ned: np.ndarray = field(default_factory=lambda: np.zeros(3))
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    yaw_rad: float = 0.0
    landed: bool = False


class Multirotor:
    def __init__(self, config: DynamicsConfig, state: MultirotorState, seed: int = 0, surface_m: Callable[[float, float], float] | None = None) -> None:
        self.config = config
        self.state = state
        self._surface_m = surface_m  # the height of what stands under (north, east); None: flat ground
        self._rng = np.random.default_rng(seed)
        self._gust = np.zeros(2)
        self._climb_integral = 0.0

    @property
    def pose(self) -> Pose:
        """The true pose."""
        s = self.state
        return Pose(*map(float, s.position_ned), s.roll_rad, s.pitch_rad, s.yaw_rad)

    def measured_pose(self) -> Pose:
        """The pose as noisy sensors report it."""
        c, s = self.config, self.state
        p = s.position_ned + self._rng.normal(0.0, c.position_noise_m, 3) if c.position_noise_m else s.position_ned
        a = self._rng.normal(0.0, c.attitude_noise_rad, 3) if c.attitude_noise_rad else np.zeros(3)
        return Pose(*map(float, p), s.roll_rad + a[0], s.pitch_rad + a[1], s.yaw_rad + a[2])

    def wind_ne(self) -> np.ndarray:
        return np.asarray(self.config.wind_ne_m_s, float) + self._gust

    def step(self, roll_rad: float, pitch_rad: float, yaw_rad: float, climb_m_s: float, dt: float) -> None:
        """Attitude and a climb-rate demand, as an attitude mode with climb-rate input flies them."""
        c, s = self.config, self.state
        if s.landed and climb_m_s <= 0:
            return
        rotation = self._turn(roll_rad, pitch_rad, yaw_rad, dt)
        tilt = max(rotation[2, 2], 0.2)  # cos(roll)·cos(pitch), kept away from zero
        climb_error = climb_m_s + s.velocity_ned[2]
        self._climb_integral += c.climb_integral_per_s2 * climb_error * dt
        vertical_accel = c.climb_gain_per_s * climb_error + self._climb_integral
        self._move(rotation, min(max(c.mass_kg * (G + vertical_accel) / tilt, 0.0), c.max_thrust_n), dt)

    def step_thrust(self, roll_rad: float, pitch_rad: float, yaw_rad: float, thrust: float, dt: float) -> None:
        """Attitude and collective thrust as a share of `max_thrust_n` (PX4's attitude setpoint)."""
        c = self.config
        thrust_n = min(max(thrust, 0.0), 1.0) * c.max_thrust_n
        if self.state.landed and thrust_n <= c.mass_kg * G:
            return
        self._move(self._turn(roll_rad, pitch_rad, yaw_rad, dt), thrust_n, dt)

    def _turn(self, roll_rad: float, pitch_rad: float, yaw_rad: float, dt: float) -> np.ndarray:
        """Attitude (and the gusts) one step on; the world-from-body rotation after it."""
        c, s = self.config, self.state
        s.landed = False
        a = dt / (c.attitude_tau_s + dt)
        s.roll_rad += a * (roll_rad - s.roll_rad)
        s.pitch_rad += a * (pitch_rad - s.pitch_rad)
        yaw_error = math.remainder(yaw_rad - s.yaw_rad, 2 * math.pi)
        s.yaw_rad += max(-c.max_yaw_rate_rad_s * dt, min(c.max_yaw_rate_rad_s * dt, yaw_error))
        if c.gust_sigma_m_s:
            # Ornstein-Uhlenbeck: gusts with a standard deviation and a correlation time.
            decay = math.exp(-dt / c.gust_tau_s)
            self._gust = decay * self._gust + c.gust_sigma_m_s * math.sqrt(1 - decay**2) * self._rng.standard_normal(2)
        return rotation_world_from_body(s.roll_rad, s.pitch_rad, s.yaw_rad)

    def _move(self, rotation: np.ndarray, thrust_n: float, dt: float) -> None:
        c, s = self.config, self.state
        air = s.velocity_ned - np.array([*self.wind_ne(), 0.0])
        force = rotation @ np.array([0.0, 0.0, -thrust_n]) + np.array([0.0, 0.0, c.mass_kg * G]) - c.drag_n_s_m * air
        s.velocity_ned = s.velocity_ned + force / c.mass_kg * dt
        s.position_ned = s.position_ned + s.velocity_ned * dt
        floor = -self._surface_m(float(s.position_ned[0]), float(s.position_ned[1])) if self._surface_m else 0.0
        if s.position_ned[2] >= floor:
            s.position_ned[2] = floor
            s.velocity_ned[:] = 0.0
            s.landed = True
