"""The position the lander flies by: the autopilot's while it has one, the visual odometry's from
the moment it is lost, and back to the autopilot's without a jump when it returns.

- GPS good: the odometry runs beside the autopilot from a fresh start every
  `compare_window_s`, and `drift_m` says how far apart the two came over the window. That is
  how a user sees, before an emergency, whether vision can be trusted over this ground.
- Lost: the visual track is pinned to the autopilot's last good position at the loss, and the
  telemetry the lander gets carries the visual position and velocity, extrapolated from the
  last frame to the sample's time. The autopilot's own drifting estimate is not used.
- Vision blind (no ok step: too little texture, blur, the dark): the position coasts on the
  odometry's guess ("coast"), and the lander steers nowhere but holds the wind's share of its
  tilt. After `max_blind_s` of it ("lost") the lander descends where it is.
- Back: the visual position's offset from the autopilot's fades to zero over `blend_s`.

Pure: frames, telemetry and times in, telemetry out.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from riskland.config import OdometryConfig
from riskland.geometry import CameraModel
from riskland.perception.visual_odometry import OdometryParams, OdometryStep, VisualOdometry
from riskland.telemetry import Telemetry


def lander_flags(lost: bool, state: "PositionState | None") -> dict[str, bool]:
    """What the lander's input says of the position: lost with nothing to place the vehicle
    (`state` None: no odometry), or on vision, a guess through blind frames, or blind."""
    vision = lost and state is not None
    source = state.source if vision else "gps"
    return {"position_lost": lost and state is None, "vision_position": vision, "coasting": source in ("coast", "lost"), "vision_blind": source == "lost"}


@dataclass(frozen=True)
class PositionState:
    """What the lander's position rests on now, for the log and the operator."""

    source: str  # "gps", "vision", "coast" (vision's guess through frames it cannot read), "lost", "blend" (back to the GPS)
    without_gps_s: float  # flown without the autopilot's position so far, this loss
    drift_m: float | None  # GPS good: how far the odometry came from it over the comparison window
    step: OdometryStep | None  # the odometry's latest estimate


class VisualPosition:
    def __init__(self, config: OdometryConfig, camera: CameraModel) -> None:
        self.config = config
        self.odometry = VisualOdometry(camera, OdometryParams(min_inliers=config.min_inliers))
        self._t_loss: float | None = None  # when the autopilot's position went
        self._t_back: float | None = None  # when it came back, while blending
        self._offset = np.zeros(2)  # visual minus autopilot: pinned at the loss, faded after it
        self._t_window = -np.inf
        self._t_ok = -np.inf
        self._last_good: Telemetry | None = None
        self.drift_m: float | None = None

    def on_frame(self, image: np.ndarray, t: float, telemetry: Telemetry, position_lost: bool) -> OdometryStep:
        """A camera frame and the telemetry it was seen with."""
        lost = position_lost or self._t_loss is not None  # the window stops at the loss, until correct() sees it back
        if not lost and t - self._t_window >= self.config.compare_window_s:
            self.odometry.reset(telemetry.north_m, telemetry.east_m)
            self._t_window = t
        step = self.odometry.update(image, t, telemetry.pose())
        if step.ok:
            self._t_ok = t
        if not lost:
            self._last_good = telemetry
            self.drift_m = float(np.hypot(step.north_m - telemetry.north_m, step.east_m - telemetry.east_m))
        return step

    def correct(self, telemetry: Telemetry, position_lost: bool) -> tuple[Telemetry, PositionState]:
        """The telemetry to fly by, and what it rests on."""
        step = self.odometry.last
        t = telemetry.t
        if position_lost:
            if self._t_loss is None:
                self._start_loss(t, step)
            blind = step is None or t - self._t_ok > self.config.max_blind_s
            source = "lost" if blind else "vision" if step.ok else "coast"
            state = PositionState(source, t - self._t_loss, None, step)
            return self._visual(telemetry, step), state
        if self._t_loss is not None:  # back: blend from where vision had it
            visual = self._visual(telemetry, step)
            self._offset = np.array([visual.north_m - telemetry.north_m, visual.east_m - telemetry.east_m])
            self._t_loss, self._t_back = None, t
            self._t_window = -np.inf
        if self._t_back is not None:
            fade = 1.0 - (t - self._t_back) / self.config.blend_s if self.config.blend_s > 0 else 0.0
            if fade > 0:
                shift = self._offset * fade
                moved = dataclasses.replace(telemetry, north_m=telemetry.north_m + shift[0], east_m=telemetry.east_m + shift[1])
                return moved, PositionState("blend", 0.0, self.drift_m, step)
            self._t_back = None
        self._last_good = telemetry
        return telemetry, PositionState("gps", 0.0, self.drift_m, step)

    def _start_loss(self, t: float, step: OdometryStep | None) -> None:
        """Pin the visual track to the autopilot's last good position."""
        self._t_loss, self._t_back = t, None
        good = self._last_good
        if step is None or good is None:
            self.odometry.reset(good.north_m if good else 0.0, good.east_m if good else 0.0)
            self._offset = np.zeros(2)
            return
        at_good = step.position_ne + np.array(step.velocity_ne_m_s) * (good.t - step.t)
        self._offset = np.array([good.north_m, good.east_m]) - at_good

    def position_at(self, t: float) -> tuple[float, float] | None:
        """The visual position at `t` while the loss lasts, else None, changing nothing: the
        pose of the frame a camera saw at `t`."""
        step = self.odometry.last
        if self._t_loss is None or step is None:
            return None
        north, east = self._extrapolated(step, t)
        return float(north), float(east)

    def _extrapolated(self, step: OdometryStep, t: float) -> np.ndarray:
        """On from the newest step at its velocity, fading as a coast does: with no frame at
        all (the camera's view gone on the ground), the position must not walk away for ever."""
        tau = self.odometry.params.coast_tau_s
        dt = max(t - step.t, 0.0)
        return step.position_ne + self._offset + np.array(step.velocity_ne_m_s) * tau * (1.0 - np.exp(-dt / tau))

    def _visual(self, telemetry: Telemetry, step: OdometryStep | None) -> Telemetry:
        if step is None:
            return telemetry
        vn, ve = step.velocity_ne_m_s
        north, east = self._extrapolated(step, telemetry.t)
        vd = telemetry.velocity_ned_m_s[2] if telemetry.velocity_ned_m_s is not None else 0.0
        velocity = (vn, ve, vd) if telemetry.velocity_ned_m_s is not None else None
        return dataclasses.replace(telemetry, north_m=float(north), east_m=float(east), velocity_ned_m_s=velocity)
