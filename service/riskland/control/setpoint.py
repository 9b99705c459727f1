"""The attitude-and-climb setpoint the core hands to the vehicle layer."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Setpoint:
    """Degrees because that is what MAVSDK's offboard attitude takes; climb is up-positive."""

    roll_deg: float
    pitch_deg: float
    yaw_deg: float
    climb_m_s: float

    @classmethod
    def from_radians(cls, roll_rad: float, pitch_rad: float, yaw_rad: float, climb_m_s: float) -> "Setpoint":
        return cls(math.degrees(roll_rad), math.degrees(pitch_rad), math.degrees(yaw_rad), climb_m_s)

    @property
    def roll_rad(self) -> float:
        return math.radians(self.roll_deg)

    @property
    def pitch_rad(self) -> float:
        return math.radians(self.pitch_deg)

    @property
    def yaw_rad(self) -> float:
        return math.radians(self.yaw_deg)

    @classmethod
    def level_hover(cls, yaw_rad: float) -> "Setpoint":
        return cls.from_radians(0.0, 0.0, yaw_rad, 0.0)
