"""Where a simulated vehicle really is, from its simulator's own messages: the pose the scene
camera must render from once the autopilot's estimate has drifted off the truth.

Over SITL the scene source stands in for a camera, and a camera sees from where the vehicle is,
not from where its autopilot believes it is. With the GPS good the two agree to a few tenths of
a metre; without it PX4's estimate dead-reckons tens of metres away in as many seconds, and a
frame rendered at the estimate would show visual odometry the estimate's drift instead of the
vehicle's motion. So the frames are rendered at the simulator's truth, and keep the estimate's
pose, as a real camera's frames do.

- PX4 SIH: HIL_STATE_QUATERNION (attitude quaternion, latitude, longitude, altitude AMSL).
- ArduPilot SITL: SIMSTATE (attitude, latitude and longitude to 1e-7°), with the altitude of
  SIM_STATE (whose float latitude is only good to some 0.4 m).

Latitude and longitude become the autopilot's local NED frame through HOME_POSITION, which
gives the home's place in both; over the few hundred metres of a landing a flat earth is exact
to millimetres.

Pure: messages and times in, poses out. Only the autopilot's own messages (its system id,
component 1) are read.
"""

from __future__ import annotations

import math
from collections import deque

from pymavlink.dialects.v20 import all as mavlink

from riskland.geometry import Pose
from riskland.telemetry import TRUE_POSE_FRESH_S
from riskland.vehicle.dialect import Autopilot
from riskland.vehicle.telemetry import PoseHistory, Sample, push_sample

EARTH_RADIUS_M = 6378137.0

TRUTH_MESSAGES = {
    Autopilot.PX4: (mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION,),
    Autopilot.ARDUPILOT: (mavlink.MAVLINK_MSG_ID_SIMSTATE, mavlink.MAVLINK_MSG_ID_SIM_STATE),
}
"""What each simulator is asked to stream for its truth."""


def euler_from_quaternion(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """Roll, pitch and yaw (Z-Y-X, radians) of a body-to-NED quaternion."""
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


class SimulatorTruth:
    def __init__(self, autopilot_system_id: int, history_s: float = 2.0) -> None:
        self.autopilot_system_id = autopilot_system_id
        self.history_s = history_s
        self._home: tuple[float, float, float, float, float, float] | None = None  # lat°, lon°, alt m; local x, y, z
        self._position: deque[Sample] = deque()
        self._attitude: deque[Sample] = deque()
        self._altitude_amsl_m: float | None = None  # ArduPilot's, from SIM_STATE

    def feed(self, msg, t: float) -> None:
        if msg.get_srcSystem() != self.autopilot_system_id or msg.get_srcComponent() != mavlink.MAV_COMP_ID_AUTOPILOT1:
            return
        kind = msg.get_type()
        if kind == "HOME_POSITION":
            home = (msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1000, msg.x, msg.y, msg.z)
            if all(math.isfinite(v) for v in home):
                self._home = home
        elif kind == "HIL_STATE_QUATERNION":
            self._add(t, msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1000, euler_from_quaternion(*msg.attitude_quaternion))
        elif kind == "SIM_STATE":
            self._altitude_amsl_m = msg.alt
        elif kind == "SIMSTATE" and self._altitude_amsl_m is not None:
            self._add(t, msg.lat / 1e7, msg.lng / 1e7, self._altitude_amsl_m, (msg.roll, msg.pitch, msg.yaw))

    def _add(self, t: float, lat: float, lon: float, alt: float, attitude: tuple[float, float, float]) -> None:
        if self._home is None or not all(math.isfinite(v) for v in (lat, lon, alt, *attitude)):
            return
        lat0, lon0, alt0, x0, y0, z0 = self._home
        north = x0 + math.radians(lat - lat0) * EARTH_RADIUS_M
        east = y0 + math.radians(lon - lon0) * EARTH_RADIUS_M * math.cos(math.radians(lat0))
        push_sample(self._position, Sample(t, (north, east, z0 - (alt - alt0), 0.0, 0.0, 0.0)), self.history_s)
        push_sample(self._attitude, Sample(t, attitude), self.history_s)

    def history(self) -> PoseHistory:
        return PoseHistory(tuple(self._position), tuple(self._attitude), self._home[5] if self._home else 0.0)

    def newest_t(self) -> float | None:
        """When the newest true pose was received; None before any."""
        return self._position[-1].t if self._position else None

    def pose_at(self, t: float, fresh_s: float = TRUE_POSE_FRESH_S) -> Pose | None:
        """The true pose at `t`; None before it is known, or once the simulator has said
        nothing for `fresh_s`."""
        if not self._position or t - self._position[-1].t > fresh_s:
            return None
        return self.history().pose_at(t)
