"""The uncontrolled baseline of the paper: a uniformly random landing spot, flown to and landed
on without looking at risk. It uses the lander's own controllers and writes the same records."""

from __future__ import annotations

import numpy as np

from riskland.config import Config
from riskland.control.lander import Command, Event, LanderDecision, LanderInput, State
from riskland.control.descent import DescentLaw, descent_rate, sink_limit_m_s
from riskland.control.pid import AltitudeController, HorizontalController
from riskland.control.setpoint import Setpoint
from riskland.geometry import CameraModel
from riskland.telemetry import FlightMode


class UncontrolledLander:
    def __init__(self, config: Config, camera: CameraModel, rng: np.random.Generator) -> None:
        self.config = config
        self.camera = camera
        self.rng = rng
        self.horizontal = HorizontalController(config.control)
        self.altitude = AltitudeController(config.control)
        self.descent = DescentLaw.from_config(config.descent)
        self.state = State.STANDBY
        self.target_ne = np.zeros(2)
        self._yaw = 0.0

    def _pick_spot(self, inp: LanderInput) -> None:
        """A uniform point of the ground in view when the emergency begins."""
        pose = inp.telemetry.pose()  # type: ignore[union-attr]
        u = self.rng.uniform(0, self.camera.width_px - 1)
        v = self.rng.uniform(0, self.camera.height_px - 1)
        self.target_ne = self.camera.image_to_ground(pose, np.array([u, v]))
        self.descent.reset(pose.altitude_m, inp.t)
        self._yaw = pose.yaw_rad

    def step(self, inp: LanderInput) -> LanderDecision:
        tel = inp.telemetry
        event, command = None, Command.NONE
        if self.state is State.STANDBY and inp.failsafe and tel is not None:
            self._pick_spot(inp)
            self.state, event, command = State.TAKEOVER, Event.FAILSAFE, Command.START_OFFBOARD
        elif self.state is State.TAKEOVER and tel is not None and tel.mode is FlightMode.OFFBOARD:
            self.state, event = State.DESCEND, Event.OFFBOARD_CONFIRMED
        elif self.state is State.DESCEND and tel is not None and tel.altitude_m <= self.config.lander.final_altitude_m:
            self.state, event, command = State.TOUCHDOWN, Event.FINAL_ALTITUDE, Command.LAND
        elif self.state is State.TOUCHDOWN and tel is not None and tel.landed:
            self.state, event = State.LANDED, Event.TOUCHED_DOWN
        setpoint, target_alt = None, None
        if self.state in (State.TAKEOVER, State.DESCEND) and tel is not None:
            position = np.array([tel.north_m, tel.east_m])
            above = np.linalg.norm(self.target_ne - position) < self.config.stabilizer.tau_m
            # It looks at nothing, so it descends as over clear ground: the times compare searches.
            rate = descent_rate(self.config.descent, tel.altitude_m, None)
            target_alt = self.descent.update(self.state is State.DESCEND and above, tel.altitude_m, inp.t, rate)
            roll, pitch = self.horizontal.update(self.target_ne, position, tel.yaw_rad, inp.t)
            climb = self.altitude.update(target_alt, tel.altitude_m, inp.t, sink_limit_m_s(rate))
            setpoint = Setpoint.from_radians(roll, pitch, self._yaw, climb)
        target = (float(self.target_ne[0]), float(self.target_ne[1]))
        return LanderDecision(inp.t, self.state, event, command, setpoint, target, target_alt, None)
