"""The vehicle state the core reads each step, as the shell (or the emulator) reports it."""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

from riskland.geometry import Pose


class FlightMode(str, Enum):
    OFFBOARD = "offboard"
    LAND = "land"
    OTHER = "other"


_POSE_FIELDS = ("north_m", "east_m", "down_m", "roll_rad", "pitch_rad", "yaw_rad")


@dataclass(frozen=True)
class Telemetry:
    """One telemetry sample. Unlike Pose it may hold NaN, as a link can deliver; the lander
    checks it at its entry (`problem`) and refuses it there."""

    t: float
    north_m: float
    east_m: float
    down_m: float
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    yaw_rad: float = 0.0
    mode: FlightMode = FlightMode.OTHER
    landed: bool = False

    def problem(self) -> str | None:
        """Why this sample is unusable, naming the field; None when it is fine."""
        for name in ("t",) + _POSE_FIELDS:
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                return f"telemetry.{name} is {value!r}"
        return None

    def pose(self) -> Pose:
        return Pose(*(getattr(self, name) for name in _POSE_FIELDS))

    @property
    def altitude_m(self) -> float:
        return -self.down_m
