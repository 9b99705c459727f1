"""The emulated vehicle: the multirotor plus the parts of an autopilot riskland talks to.

It answers the lander's commands as PX4 or ArduPilot would: START_OFFBOARD switches to offboard
and follows the streamed setpoints; LAND descends at the autopilot's land speed holding position;
HOLD and RELEASE hover in place. It reports telemetry with the flight mode and a landed flag.
Once its position is lost (`lose_position`), the estimate it reports drifts as dead reckoning
does (a steady velocity error of 0.3 m/s in a seeded direction plus a random walk of 0.05 m/s
per √s), and its own modes hold no position: level, the wind takes the vehicle.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from riskland.control.lander import Command
from riskland.control.setpoint import Setpoint
from riskland.emulation.dynamics import DynamicsConfig, Multirotor, MultirotorState
from riskland.geometry import Pose, ned_to_heading
from riskland.telemetry import FlightMode, Telemetry

LAND_SPEED_M_S = 0.7
# Dead reckoning once the position is lost: the velocity the autopilot integrates is off by a
# steady bias and a random walk, as an IMU-and-baro estimate without GPS or flow drifts.
DEAD_RECKONING_BIAS_M_S = 0.3
DEAD_RECKONING_WALK_M_S = 0.05  # per √s
HOLD_CLIMB_LIMIT_M_S = 2.5  # how fast the hold climbs or sinks to its altitude (a takeoff's climb)
_HOLD_KP, _HOLD_KD, _HOLD_TILT = 0.25, 0.35, math.radians(10)


class EmulatedVehicle:
    def __init__(
        self, start: Pose, dynamics: DynamicsConfig = DynamicsConfig(), seed: int = 0, surface_m: Callable[[float, float], float] | None = None
    ) -> None:
        state = MultirotorState(np.array([start.north_m, start.east_m, start.down_m]), yaw_rad=start.yaw_rad)
        # Touchdown is on whatever stands under the vehicle (a scene's surface_height_m).
        self.body = Multirotor(dynamics, state, seed, surface_m)
        self.mode = FlightMode.OTHER
        self._hold_ne = np.array([start.north_m, start.east_m])
        self._hold_alt = start.altitude_m
        self._rng = np.random.default_rng([seed, 7])
        self.estimate_error_ne: np.ndarray | None = None  # the autopilot's estimate minus the truth, once the position is lost
        self._velocity_error = np.zeros(2)

    def lose_position(self) -> None:
        """From now the autopilot's own estimate is dead reckoning, and drifts."""
        if self.estimate_error_ne is None:
            angle = self._rng.uniform(0, 2 * math.pi)
            self.estimate_error_ne = np.zeros(2)
            self._velocity_error = DEAD_RECKONING_BIAS_M_S * np.array([math.cos(angle), math.sin(angle)])


    @property
    def pose(self) -> Pose:
        return self.body.pose

    @property
    def landed(self) -> bool:
        return self.body.state.landed

    def command(self, command: Command) -> None:
        if command is Command.NONE:
            return
        if command is Command.START_OFFBOARD:
            self.mode = FlightMode.OFFBOARD
            return
        # Every other command hands control to the autopilot, which holds where it is.
        pose = self.pose
        self._hold_ne, self._hold_alt = pose.ground_xy, pose.altitude_m
        self.mode = FlightMode.LAND if command is Command.LAND else FlightMode.OTHER

    def hold_at(self, north_m: float, east_m: float, altitude_m: float) -> None:
        """Hold (or take off to) this point, as the autopilot's position hold does."""
        self.mode = FlightMode.OTHER
        self._hold_ne, self._hold_alt = np.array([north_m, east_m]), altitude_m

    def _autopilot_setpoint(self) -> Setpoint:
        """Position hold, descending in LAND: level tilt toward the held point."""
        s = self.body.state
        error = ned_to_heading(self._hold_ne - s.position_ned[:2], s.yaw_rad)
        velocity = ned_to_heading(s.velocity_ned[:2], s.yaw_rad)
        forward, right = _HOLD_KP * error - _HOLD_KD * velocity
        pitch, roll = float(np.clip(-forward, -_HOLD_TILT, _HOLD_TILT)), float(np.clip(right, -_HOLD_TILT, _HOLD_TILT))
        if self.estimate_error_ne is not None:
            # Without a position neither autopilot holds one (ArduCopter's LAND, PX4's Descend):
            # level, and the wind takes it.
            pitch = roll = 0.0
        hold_climb = min(max(0.8 * (self._hold_alt + s.position_ned[2]), -HOLD_CLIMB_LIMIT_M_S), HOLD_CLIMB_LIMIT_M_S)
        climb = -LAND_SPEED_M_S if self.mode is FlightMode.LAND else hold_climb
        return Setpoint.from_radians(roll, pitch, s.yaw_rad, climb)

    def step(self, setpoint: Setpoint | None, dt: float) -> None:
        if self.mode is not FlightMode.OFFBOARD or setpoint is None:
            setpoint = self._autopilot_setpoint()
        self.body.step(setpoint.roll_rad, setpoint.pitch_rad, setpoint.yaw_rad, setpoint.climb_m_s, dt)
        if self.estimate_error_ne is not None:
            self._velocity_error = self._velocity_error + self._rng.normal(0.0, DEAD_RECKONING_WALK_M_S * math.sqrt(dt), 2)
            self.estimate_error_ne = self.estimate_error_ne + self._velocity_error * dt

    def telemetry(self, t: float) -> Telemetry:
        p = self.body.measured_pose()
        north, east = p.north_m, p.east_m
        if self.estimate_error_ne is not None:
            north, east = north + float(self.estimate_error_ne[0]), east + float(self.estimate_error_ne[1])
        return Telemetry(north, east, p.down_m, p.roll_rad, p.pitch_rad, p.yaw_rad, t=t, mode=self.mode, landed=self.landed)
