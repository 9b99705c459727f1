"""What differs between PX4 and ArduCopter: how a HEARTBEAT names the flight mode, and how a
climb rate becomes the thrust of an attitude setpoint.

No MAVLink attitude setpoint takes a climb rate, and the two autopilots read its thrust
differently. ArduCopter in GUIDED reads it as a climb-rate demand (0.5 holds, 1 climbs at
WP_SPD_UP, 0 sinks at WP_SPD_DN) unless GUID_OPTIONS bit 3 is set. PX4 reads it as collective
thrust, so riskland closes the climb-rate loop itself around the hover thrust.

Pure: the time is an input, and nothing here reads a clock or a socket.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

from pymavlink.dialects.v20 import all as mavlink

from riskland.config import VehicleConfig
from riskland.telemetry import FlightMode



class Autopilot(str, Enum):
    PX4 = "PX4"
    ARDUPILOT = "ArduPilot"

    @classmethod
    def from_heartbeat(cls, autopilot: int) -> "Autopilot | None":
        """The dialect of a HEARTBEAT's `autopilot` field; None for one riskland cannot fly."""
        return {mavlink.MAV_AUTOPILOT_PX4: cls.PX4, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA: cls.ARDUPILOT}.get(autopilot)


_PX4_MAIN = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO", 6: "OFFBOARD", 7: "STABILIZED", 8: "RATTITUDE", 9: "SIMPLE", 10: "TERMINATION"}
_PX4_AUTO = {1: "READY", 2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL", 6: "LAND", 8: "FOLLOW_TARGET", 9: "PRECLAND", 10: "VTOL_TAKEOFF"}
_COPTER = {
    0: "STABILIZE", 1: "ACRO", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 5: "LOITER", 6: "RTL", 7: "CIRCLE", 9: "LAND",
    11: "DRIFT", 13: "SPORT", 14: "FLIP", 15: "AUTOTUNE", 16: "POSHOLD", 17: "BRAKE", 18: "THROW", 19: "AVOID_ADSB",
    20: "GUIDED_NOGPS", 21: "SMART_RTL", 22: "FLOWHOLD", 23: "FOLLOW", 24: "ZIGZAG", 25: "SYSTEMID", 26: "AUTOROTATE", 27: "AUTO_RTL",
}
# The modes in which the autopilot follows riskland's attitude setpoints, and its own land modes.
_OFFBOARD_MODES = {"OFFBOARD", "GUIDED", "GUIDED_NOGPS"}
_LAND_MODES = {"AUTO.LAND", "LAND"}
RETURN_MODES = frozenset({"AUTO.RTL", "RTL", "SMART_RTL", "AUTO_RTL"})


# The message that reports a mode change soonest: ArduPilot sends HEARTBEAT at any requested
# rate; PX4 keeps HEARTBEAT at 1 Hz but sends CURRENT_MODE on every change and on request.
MODE_MESSAGE = {Autopilot.ARDUPILOT: mavlink.MAVLINK_MSG_ID_HEARTBEAT, Autopilot.PX4: mavlink.MAVLINK_MSG_ID_CURRENT_MODE}


@dataclass(frozen=True)
class Mode:
    name: str  # as the autopilot's own tools print it: "AUTO.LOITER", "GUIDED"
    flight_mode: FlightMode  # what the lander needs to know of it


def decode_mode(autopilot: Autopilot, base_mode: int, custom_mode: int) -> Mode:
    """The flight mode a HEARTBEAT reports. PX4 packs its main mode in bits 16-23 and the AUTO
    sub-mode in bits 24-31; ArduCopter numbers its modes."""
    if not base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return Mode("UNKNOWN", FlightMode.OTHER)
    if autopilot is Autopilot.PX4:
        main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
        name = _PX4_MAIN.get(main, f"MAIN_{main}")
        if main == 4:
            name += "." + _PX4_AUTO.get(sub, f"SUB_{sub}")
    else:
        name = _COPTER.get(custom_mode, f"MODE_{custom_mode}")
    kind = FlightMode.OFFBOARD if name in _OFFBOARD_MODES else FlightMode.LAND if name in _LAND_MODES else FlightMode.OTHER
    return Mode(name, kind)


def encode_mode(autopilot: Autopilot, name: str) -> int:
    """The HEARTBEAT custom_mode of a mode named as `decode_mode` names it."""
    try:
        if autopilot is Autopilot.PX4:
            main, _, sub = name.partition(".")
            main_id = {v: k for k, v in _PX4_MAIN.items()}[main]
            sub_id = {v: k for k, v in _PX4_AUTO.items()}[sub] if sub else 0
            return main_id << 16 | sub_id << 24
        return {v: k for k, v in _COPTER.items()}[name]
    except KeyError:
        raise ValueError(f"{autopilot.value} has no mode {name!r}") from None


def set_mode_params(autopilot: Autopilot, name: str) -> tuple[int, int]:
    """MAV_CMD_DO_SET_MODE's param2 and param3 for a mode: PX4's main and sub mode, or
    ArduCopter's mode number and 0."""
    custom = encode_mode(autopilot, name)
    return ((custom >> 16) & 0xFF, (custom >> 24) & 0xFF) if autopilot is Autopilot.PX4 else (custom, 0)


def mode_from_set_mode(autopilot: Autopilot, param2: float, param3: float) -> int:
    """The custom_mode a MAV_CMD_DO_SET_MODE asks for."""
    return int(param2) << 16 | int(param3) << 24 if autopilot is Autopilot.PX4 else int(param2)


class ArduCopterThrust:
    """ArduCopter GUIDED: thrust 0.5 holds altitude, and above or below it scales linearly to
    the climb at WP_SPD_UP and the sink at WP_SPD_DN. Demands beyond those saturate."""

    def __init__(self, climb_up_m_s: float, climb_down_m_s: float) -> None:
        self.climb_up_m_s = climb_up_m_s
        self.climb_down_m_s = climb_down_m_s

    def reset(self) -> None:
        """Nothing to forget: the map holds no state."""

    def thrust(self, climb_m_s: float, measured_climb_m_s: float, roll_rad: float, pitch_rad: float, t: float) -> float:
        scale = self.climb_up_m_s if climb_m_s >= 0 else self.climb_down_m_s
        return min(max(0.5 + 0.5 * climb_m_s / scale, 0.0), 1.0)


class Px4Thrust:
    """PX4: collective thrust from a PI loop on the climb rate, feeding forward the hover thrust.

    The integral learns the hover thrust the vehicle really needs (payload, battery sag), so the
    configured value only has to be close. The tilt term keeps the vertical share of the thrust
    when the vehicle leans to move.
    """

    def __init__(self, hover: float, kp: float, ki: float, lo: float, hi: float) -> None:
        self.hover, self.kp, self.ki, self.lo, self.hi = hover, kp, ki, lo, hi
        self.reset()

    def reset(self) -> None:
        self._integral = 0.0
        self._t: float | None = None

    def thrust(self, climb_m_s: float, measured_climb_m_s: float, roll_rad: float, pitch_rad: float, t: float) -> float:
        error = climb_m_s - measured_climb_m_s
        dt = 0.0 if self._t is None else min(max(t - self._t, 0.0), 0.2)
        self._t = t
        tilt = max(math.cos(roll_rad) * math.cos(pitch_rad), 0.5)
        unclipped = (self.hover + self._integral + self.kp * error) / tilt
        # Anti-windup: the integral only moves while the output is not pinned in that direction.
        if not ((unclipped >= self.hi and error > 0) or (unclipped <= self.lo and error < 0)):
            self._integral = min(max(self._integral + self.ki * error * dt, -self.hover + self.lo), self.hi - self.hover)
        return min(max((self.hover + self._integral + self.kp * error) / tilt, self.lo), self.hi)


ClimbThrust = ArduCopterThrust | Px4Thrust


def climb_thrust(autopilot: Autopilot, config: VehicleConfig, params: dict[str, float] | None = None) -> ClimbThrust:
    """The climb→thrust map for this autopilot; `params` holds values read from it, which win
    over the configured ones (ArduCopter 4.7's WP_SPD_UP/WP_SPD_DN, PX4's MPC_THR_HOVER)."""
    params = params or {}
    if autopilot is Autopilot.ARDUPILOT:
        # ArduCopter before 4.7 names them WPNAV_SPEED_UP/_DN, in cm/s.
        up = params.get("WP_SPD_UP", params.get("WPNAV_SPEED_UP", 100 * config.ardupilot_climb_up_m_s) / 100)
        down = params.get("WP_SPD_DN", params.get("WPNAV_SPEED_DN", 100 * config.ardupilot_climb_down_m_s) / 100)
        return ArduCopterThrust(up, down)
    hover = params.get("MPC_THR_HOVER", config.px4_hover_thrust)
    return Px4Thrust(hover, config.px4_climb_kp, config.px4_climb_ki, config.min_thrust, config.max_thrust)


def descent_limit_m_s(autopilot: Autopilot, params: dict[str, float]) -> float | None:
    """The fastest descent the autopilot allows itself, from the parameters read from it
    (PX4's MPC_Z_VEL_MAX_DN, ArduCopter's WP_SPD_DN or, before 4.7, WPNAV_SPEED_DN in cm/s);
    None when it did not say."""
    if autopilot is Autopilot.ARDUPILOT:
        if "WP_SPD_DN" in params:
            return params["WP_SPD_DN"]
        return params["WPNAV_SPEED_DN"] / 100 if "WPNAV_SPEED_DN" in params else None
    return params.get("MPC_Z_VEL_MAX_DN")


AUTOPILOT_PARAMS = {
    Autopilot.ARDUPILOT: (("WP_SPD_UP", "WP_SPD_DN"), ("WPNAV_SPEED_UP", "WPNAV_SPEED_DN")),
    Autopilot.PX4: (("MPC_THR_HOVER", "MPC_Z_VEL_MAX_DN"), ("MPC_THR_HOVER",)),
}
"""The parameters `climb_thrust` and `descent_limit_m_s` read, by autopilot: the first group
the autopilot knows."""
