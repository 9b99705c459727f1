"""The vehicle state the core reads each step, as the shell (or the emulator) reports it."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from enum import Enum

from riskland.geometry import Pose, PoseValues

TRUE_POSE_FRESH_S = 0.5
"""A simulator's true pose older than this is not where the vehicle is now: the scene source
renders no frame from it, and the truth reads as unknown."""


class FlightMode(str, Enum):
    OFFBOARD = "offboard"
    LAND = "land"
    OTHER = "other"


@dataclass(frozen=True, kw_only=True)
class Telemetry(PoseValues):
    """One telemetry sample at time `t`. Unlike Pose it may hold NaN, as a link can deliver;
    the lander checks it at its entry (`problem`) and refuses it there."""

    t: float
    mode: FlightMode = FlightMode.OTHER
    landed: bool = False
    velocity_ned_m_s: tuple[float, float, float] | None = None  # None: the source reports none

    def problem(self) -> str | None:
        """Why this sample is unusable, naming the field; None when it is fine."""
        name = "t" if not (isinstance(self.t, (int, float)) and math.isfinite(self.t)) else self.non_finite_field()
        if name is None and self.velocity_ned_m_s is not None and not all(math.isfinite(v) for v in self.velocity_ned_m_s):
            name = "velocity_ned_m_s"
        return None if name is None else f"telemetry.{name} is {getattr(self, name)!r}"

    def pose(self) -> Pose:
        return Pose(*(getattr(self, f.name) for f in dataclasses.fields(PoseValues)))

    @property
    def altitude_m(self) -> float:
        return -self.down_m

    @property
    def climb_m_s(self) -> float:
        """Vertical speed, up-positive; 0 when the source reports no velocity."""
        return -self.velocity_ned_m_s[2] if self.velocity_ned_m_s is not None else 0.0
