"""A MAVLink test vehicle: the emulator's multirotor behind the part of PX4 or ArduCopter that
MAVSDK and `riskland serve` use, so the real daemon, pymavlink and the MAVSDK core can be tested
end to end without any SITL (`riskland sim-vehicle`).

It is system 1, component 1, and speaks as the chosen autopilot:
- HEARTBEAT with that autopilot's custom modes, and the streams MAVSDK and riskland read
  (ATTITUDE, LOCAL_POSITION_NED, GLOBAL_POSITION_INT, EXTENDED_SYS_STATE, HOME_POSITION,
  SYS_STATUS, BATTERY_STATUS; PX4's CURRENT_MODE), at the rates SET_MESSAGE_INTERVAL asks for.
  As on the real ones, ArduPilot streams only what it is asked for and keeps HEARTBEAT at any
  rate; PX4 refuses a faster HEARTBEAT;
- COMMAND_ACK, answered again for a retried command, to DO_SET_MODE, arm and disarm (on the
  ground), NAV_TAKEOFF, NAV_LAND, SET_MESSAGE_INTERVAL, REQUEST_MESSAGE and the capabilities
  request; PARAM_VALUE for the parameters riskland reads, and PARAM_SET;
- attitude setpoints (SET_ATTITUDE_TARGET) flown in OFFBOARD (PX4: collective thrust) or GUIDED
  (ArduCopter: thrust as a climb-rate demand). PX4's offboard rules hold: OFFBOARD is refused
  without a setpoint in the last 0.5 s, and one second without setpoints falls back to Hold.
  ArduCopter holds where it is 3 s after the last setpoint;
- LAND at 0.7 m/s, landed detection, and a disarm 2 s after touchdown.

It routes every message not addressed to itself between its links, as the autopilots do, so a
ground station on the second link reaches the companion. Scheduled events inject what a flight
can throw at the companion: a battery failsafe (LAND, system CRITICAL), a critical system state,
a pilot's mode change, a companion link that goes silent for a while. A test drops that link
on cue with MAV_CMD_USER_3 (param1: seconds) sent to the vehicle from another link, and loses its
position estimate with MAV_CMD_USER_4 (param1: seconds): GPS_RAW_INT with no fix, and in the
ArduPilot dialect EKF_STATUS_REPORT in constant-position mode. Without its position, PX4 refuses
LAND and its AUTO modes, falls back to ALTCTL, and reports CRITICAL outside OFFBOARD, as PX4
v1.15 SIH did with its GPS cut. ArduCopter refuses the modes that need a position, and its EKF
failsafe fires once, 2 s into the loss: LAND, and CRITICAL, from a mode that needs one, and
nothing in one that does not (GUIDED_NOGPS flies attitude targets as GUIDED does).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import all as mavlink

from riskland.control.lander import Command
from riskland.emulation.dynamics import DynamicsConfig
from riskland.emulation.vehicle import EmulatedVehicle
from riskland.errors import RisklandError
from riskland.geometry import Pose
from riskland.telemetry import FlightMode
from riskland.vehicle.dialect import MODE_MESSAGE, Autopilot, decode_mode, encode_mode, mode_from_set_mode

HEARTBEAT, SYS_STATUS, ATTITUDE = mavlink.MAVLINK_MSG_ID_HEARTBEAT, mavlink.MAVLINK_MSG_ID_SYS_STATUS, mavlink.MAVLINK_MSG_ID_ATTITUDE
LOCAL_POSITION_NED, GLOBAL_POSITION_INT = mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
BATTERY_STATUS, AUTOPILOT_VERSION = mavlink.MAVLINK_MSG_ID_BATTERY_STATUS, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION
HOME_POSITION, EXTENDED_SYS_STATE = mavlink.MAVLINK_MSG_ID_HOME_POSITION, mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE
CURRENT_MODE = mavlink.MAVLINK_MSG_ID_CURRENT_MODE
GPS_RAW_INT, EKF_STATUS_REPORT = mavlink.MAVLINK_MSG_ID_GPS_RAW_INT, mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT
# ArduCopter's modes that need a position (`requires_GPS()`), and how long its EKF failsafe
# waits (`ekf_check.cpp`: the variance over FS_EKF_THRESH for a second, once it has grown;
# ArduCopter 4.7 SITL took some 13 s from its GPS cut in LOITER).
_COPTER_POSITION_MODES = frozenset({"GUIDED", "LOITER", "AUTO", "RTL", "BRAKE", "POSHOLD", "CIRCLE", "SMART_RTL", "FOLLOW", "ZIGZAG", "AUTO_RTL"})
_EKF_FAILSAFE_S = 2.0
_DEFAULT_RATES_HZ = {
    # PX4's onboard link streams these unasked; ArduPilot streams nothing but its HEARTBEAT.
    Autopilot.PX4: {HEARTBEAT: 1, ATTITUDE: 10, LOCAL_POSITION_NED: 10, GLOBAL_POSITION_INT: 10, EXTENDED_SYS_STATE: 1, SYS_STATUS: 1, BATTERY_STATUS: 0.5, CURRENT_MODE: 0.5, HOME_POSITION: 0.5,
                    GPS_RAW_INT: 1},
    Autopilot.ARDUPILOT: {HEARTBEAT: 1},
}
_HOLD_MODE = {Autopilot.PX4: "AUTO.LOITER", Autopilot.ARDUPILOT: "LOITER"}
_LAND_MODE = {Autopilot.PX4: "AUTO.LAND", Autopilot.ARDUPILOT: "LAND"}
_PARAMS = {Autopilot.PX4: {"MPC_THR_HOVER": 0.5, "MPC_Z_VEL_MAX_DN": 1.5, "COM_OF_LOSS_T": 1.0}, Autopilot.ARDUPILOT: {"WP_SPD_UP": 2.5, "WP_SPD_DN": 1.5, "GUID_TIMEOUT": 3.0}}
_HOME = (47.397742, 8.545594, 488.0)  # lat, lon (degrees), altitude AMSL (m)
_EARTH_RADIUS_M = 6_378_137.0
_SETPOINT_FRESH_S = 0.5
DROP_COMPANION_LINK = mavlink.MAV_CMD_USER_3
LOSE_POSITION = mavlink.MAV_CMD_USER_4  # param1: seconds without a position estimate
# EKF_STATUS_REPORT flags: a healthy EKF with GPS, and one that has lost it (constant-position mode)
_EKF_GOOD = 0x37F
_EKF_LOST = mavlink.EKF_ATTITUDE | mavlink.EKF_VELOCITY_VERT | mavlink.EKF_POS_VERT_ABS | mavlink.EKF_CONST_POS_MODE


@dataclass(frozen=True)
class SimEvent:
    """Something that happens to the flight at `t` seconds: `battery` (failsafe, LAND),
    `critical` (system status only), `mode` (a pilot selects `value`), `drop` (the companion
    link goes silent both ways for `value` seconds), `gps` (the position estimate is lost for
    `value` seconds: no GPS fix, and ArduPilot's EKF in constant-position mode)."""

    t: float
    kind: str
    value: str = ""

    KINDS = ("battery", "critical", "mode", "drop", "gps")

    @classmethod
    def parse(cls, spec: str) -> "SimEvent":
        """`T:KIND[=VALUE]`, e.g. `12:battery`, `20:mode=POSCTL`, `30:drop=3`."""
        at, _, what = spec.partition(":")
        kind, _, value = what.partition("=")
        try:
            t = float(at)
        except ValueError:
            raise RisklandError(f"--at: expected T:KIND[=VALUE], got {spec!r}") from None
        if kind not in cls.KINDS or (kind in ("mode", "drop", "gps") and not value):
            raise RisklandError(f"--at {spec!r}: the kind is one of battery, critical, mode=NAME, drop=SECONDS, gps=SECONDS")
        return cls(t, kind, value)


@dataclass
class _Target:
    t: float
    roll: float
    pitch: float
    yaw: float
    thrust: float


def _euler(q: list[float]) -> tuple[float, float, float]:
    w, x, y, z = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


@dataclass
class MavlinkVehicle:
    """The vehicle's state and its answers. `links` are pymavlink connections; `step` advances
    it by `dt` at time `t` (seconds since start), reading and writing them."""

    autopilot: Autopilot
    links: list[Any]
    start: Pose = field(default_factory=lambda: Pose.at(0.0, 0.0, 40.0))
    events: list[SimEvent] = field(default_factory=list)
    dynamics: DynamicsConfig = field(default_factory=DynamicsConfig)
    log: Callable[[str], None] = lambda line: None

    def __post_init__(self) -> None:
        for e in self.events:
            if e.kind == "mode":
                try:
                    encode_mode(self.autopilot, e.value)
                except ValueError as err:
                    raise RisklandError(f"--at {e.t:g}:mode={e.value}: {err}") from None
        self.vehicle = EmulatedVehicle(self.start, self.dynamics)
        self.mode = _HOLD_MODE[self.autopilot]
        self.armed = self.start.altitude_m > 0
        self.critical = False
        self.battery_critical = False
        self.target: _Target | None = None
        self.rates_hz = dict(_DEFAULT_RATES_HZ[self.autopilot])
        self._next_send: dict[int, float] = {}
        self.params = dict(_PARAMS[self.autopilot])
        self._takeoff_alt: float | None = None
        self._flown = self.armed  # in the air since it armed: only then does a touchdown disarm it
        self._landed_at: float | None = None
        self._held = True  # the autopilot's own hold or land is flying it, already commanded
        self._silent_until = -1.0
        self._no_position_until = -1.0
        self._lost_at = -1.0
        self._ekf_failsafe = False  # fired for this loss
        self._pending = sorted(self.events, key=lambda e: e.t)
        self._t = 0.0

    # -- what it reports ---------------------------------------------------------------------
    @property
    def custom_mode(self) -> int:
        return encode_mode(self.autopilot, self.mode)

    @property
    def landed_state(self) -> int:
        if self.vehicle.landed or not self.armed:
            return 1  # ON_GROUND
        return 4 if self.mode == _LAND_MODE[self.autopilot] else 2  # LANDING, IN_AIR

    def _send(self, msg_id: int) -> None:
        p, body = self.vehicle.pose, self.vehicle.body.state
        boot_ms = int(self._t * 1000) & 0xFFFFFFFF
        volts_mv, remaining = (11100, 15) if self.battery_critical else (12400, 80)
        for link in self._live_links():
            mav = link.mav
            if msg_id == HEARTBEAT:
                base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
                critical = self.critical or (self._px4_failsafe_position() and self.mode != "OFFBOARD") or (self._ekf_failsafe and self._position_lost())
                status = mavlink.MAV_STATE_CRITICAL if critical else mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY
                autopilot = mavlink.MAV_AUTOPILOT_PX4 if self.autopilot is Autopilot.PX4 else mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
                mav.heartbeat_send(mavlink.MAV_TYPE_QUADROTOR, autopilot, base, self.custom_mode, status)
            elif msg_id == ATTITUDE:
                mav.attitude_send(boot_ms, p.roll_rad, p.pitch_rad, p.yaw_rad, 0.0, 0.0, 0.0)
            elif msg_id == LOCAL_POSITION_NED:
                mav.local_position_ned_send(boot_ms, p.north_m, p.east_m, p.down_m, *map(float, body.velocity_ned))
            elif msg_id == GLOBAL_POSITION_INT:
                lat = _HOME[0] + math.degrees(p.north_m / _EARTH_RADIUS_M)
                lon = _HOME[1] + math.degrees(p.east_m / (_EARTH_RADIUS_M * math.cos(math.radians(_HOME[0]))))
                vn, ve, vd = (int(v * 100) for v in body.velocity_ned)
                heading = int(math.degrees(p.yaw_rad) % 360 * 100)
                mav.global_position_int_send(boot_ms, int(lat * 1e7), int(lon * 1e7), int((_HOME[2] + p.altitude_m) * 1000), int(p.altitude_m * 1000), vn, ve, vd, heading)
            elif msg_id == EXTENDED_SYS_STATE:
                mav.extended_sys_state_send(0, self.landed_state)
            elif msg_id == HOME_POSITION:
                mav.home_position_send(int(_HOME[0] * 1e7), int(_HOME[1] * 1e7), int(_HOME[2] * 1000), 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0)
            elif msg_id == SYS_STATUS:
                mav.sys_status_send(0, 0, 0, 500, volts_mv, -1, remaining, 0, 0, 0, 0, 0, 0)
            elif msg_id == BATTERY_STATUS:
                charge = mavlink.MAV_BATTERY_CHARGE_STATE_CRITICAL if self.battery_critical else mavlink.MAV_BATTERY_CHARGE_STATE_OK
                mav.battery_status_send(0, 0, 0, 32767, [volts_mv] + [65535] * 9, -1, -1, -1, remaining, 0, charge)
            elif msg_id == CURRENT_MODE:
                mav.current_mode_send(0, self.custom_mode, self.custom_mode)
            elif msg_id == GPS_RAW_INT:
                lost = self._position_lost()
                fix = mavlink.GPS_FIX_TYPE_NO_FIX if lost else mavlink.GPS_FIX_TYPE_3D_FIX
                mav.gps_raw_int_send(boot_ms * 1000, fix, int(_HOME[0] * 1e7), int(_HOME[1] * 1e7), int(_HOME[2] * 1000), 80, 120, 0, 0, 0 if lost else 12)
            elif msg_id == EKF_STATUS_REPORT:
                mav.ekf_status_report_send(_EKF_LOST if self._position_lost() else _EKF_GOOD, 0.1, 0.1, 0.1, 0.1, 0.0)
            elif msg_id == AUTOPILOT_VERSION:
                mav.autopilot_version_send(0xFFFF, 0, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0, [0] * 18)

    def _position_lost(self) -> bool:
        return self._t < self._no_position_until

    def _copter_refuses(self, mode: str) -> bool:
        return self.autopilot is Autopilot.ARDUPILOT and self._position_lost() and mode in _COPTER_POSITION_MODES

    def _ekf_check(self) -> None:
        """ArduCopter's EKF failsafe: once per loss, `_EKF_FAILSAFE_S` into it; LAND from a
        mode that needs a position."""
        if not self._position_lost():
            self._ekf_failsafe = False
        elif self.autopilot is Autopilot.ARDUPILOT and self.armed and not self._ekf_failsafe and self._t - self._lost_at >= _EKF_FAILSAFE_S:
            self._ekf_failsafe = True
            if self.mode in _COPTER_POSITION_MODES:
                self._set_mode("LAND", "EKF failsafe")

    def _px4_failsafe_position(self) -> bool:
        """PX4 flying without a position: its failsafe holds the system CRITICAL while it flies
        the vehicle, and its position modes (AUTO.*) are refused."""
        return self.autopilot is Autopilot.PX4 and self.armed and self._position_lost()

    def _live_links(self) -> list[Any]:
        """The links that carry messages now: the companion's (the first) drops out while silent."""
        return self.links[1:] if self._t < self._silent_until else self.links

    def _set_mode(self, mode: str, why: str) -> None:
        if mode == self.mode:
            return
        self.log(f"{self._t:7.2f} s  mode {self.mode} -> {mode} ({why})")
        self.mode = mode
        self._held = False  # the next step hands the airframe to this mode
        if self.autopilot is Autopilot.PX4:
            self._send(CURRENT_MODE)  # PX4 tells of each change at once

    # -- what it hears ------------------------------------------------------------------------
    def _receive(self) -> None:
        live = self._live_links()
        for link in self.links:
            for _ in range(1000):
                msg = link.recv_msg()
                if msg is None:
                    break
                if msg.get_type() == "BAD_DATA" or link not in live:
                    continue  # a silent link loses what reaches it
                self._route(msg, link)
                target = (getattr(msg, "target_system", 0), getattr(msg, "target_component", 0))
                if target[0] in (0, 1) and target[1] in (0, 1):
                    self._handle(msg, link)

    def _route(self, msg: Any, source: Any) -> None:
        """Relay to the other links whatever is not for this vehicle alone."""
        if (getattr(msg, "target_system", 0), getattr(msg, "target_component", 0)) == (1, 1):
            return
        for link in self._live_links():
            if link is not source:
                link.write(msg.get_msgbuf())

    def _ack(self, link: Any, msg: Any, result: int) -> None:
        link.mav.command_ack_send(msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent())

    def _handle(self, msg: Any, link: Any) -> None:
        kind = msg.get_type()
        if kind == "SET_ATTITUDE_TARGET":
            self.target = _Target(self._t, *_euler(list(msg.q)), msg.thrust)
        elif kind == "COMMAND_LONG":
            self._ack(link, msg, self._command(msg, link))
        elif kind in ("PARAM_REQUEST_READ", "PARAM_SET"):
            name = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode()
            if kind == "PARAM_SET" and math.isfinite(msg.param_value):
                self.params[name] = msg.param_value
            if name in self.params:
                link.mav.param_value_send(name.encode(), self.params[name], 9, len(self.params), list(self.params).index(name))

    def _command(self, msg: Any, link: Any) -> int:
        c, p = msg.command, (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        if c in (DROP_COMPANION_LINK, LOSE_POSITION):
            if link is self.links[0] or not p[0] > 0:
                return mavlink.MAV_RESULT_DENIED
            self._apply(SimEvent(self._t, "drop" if c == DROP_COMPANION_LINK else "gps", str(p[0])))
            return mavlink.MAV_RESULT_ACCEPTED
        if c == mavlink.MAV_CMD_DO_SET_MODE:
            try:
                mode = decode_mode(self.autopilot, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode_from_set_mode(self.autopilot, p[1], p[2]))
            except ValueError:
                return mavlink.MAV_RESULT_DENIED
            if mode.flight_mode is FlightMode.OFFBOARD and self.autopilot is Autopilot.PX4 and not self._fresh_target():
                return mavlink.MAV_RESULT_DENIED  # PX4 wants setpoints before the switch
            if mode.name.startswith(("MODE_", "MAIN_")) or "SUB_" in mode.name or (self._px4_failsafe_position() and mode.name.startswith("AUTO.")) or self._copter_refuses(mode.name):
                return mavlink.MAV_RESULT_DENIED
            self._set_mode(mode.name, "DO_SET_MODE")
            return mavlink.MAV_RESULT_ACCEPTED
        if c == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:  # on the ground only
            if self.armed != (p[0] >= 0.5) and not self.vehicle.landed:
                return mavlink.MAV_RESULT_DENIED
            self.armed = p[0] >= 0.5
            self._flown = False
            return mavlink.MAV_RESULT_ACCEPTED
        if c == mavlink.MAV_CMD_NAV_TAKEOFF:  # ArduCopter's altitude in param7, PX4's in MIS_TAKEOFF_ALT
            if not (self.armed and self.vehicle.landed):
                return mavlink.MAV_RESULT_TEMPORARILY_REJECTED
            altitude = p[6] if self.autopilot is Autopilot.ARDUPILOT and math.isfinite(p[6]) else self.params.get("MIS_TAKEOFF_ALT", 2.5)
            if self.autopilot is Autopilot.PX4:
                self._set_mode("AUTO.TAKEOFF", "NAV_TAKEOFF")
            pose = self.vehicle.pose
            self.vehicle.hold_at(pose.north_m, pose.east_m, altitude)
            # A takeoff flies itself: a companion's last attitude target, seconds old, must not
            # win over it (after a landing on vision riskland streams until its disarm).
            self._held, self._takeoff_alt, self.target = True, altitude, None
            return mavlink.MAV_RESULT_ACCEPTED
        if c == mavlink.MAV_CMD_NAV_LAND:
            if self._px4_failsafe_position():
                return mavlink.MAV_RESULT_DENIED
            self._set_mode(_LAND_MODE[self.autopilot], "NAV_LAND")
            return mavlink.MAV_RESULT_ACCEPTED
        if c == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            msg_id, interval_us = int(p[0]), p[1]
            if (msg_id == HEARTBEAT and self.autopilot is Autopilot.PX4) or (msg_id == CURRENT_MODE and self.autopilot is Autopilot.ARDUPILOT):
                return mavlink.MAV_RESULT_FAILED if self.autopilot is Autopilot.PX4 else mavlink.MAV_RESULT_UNSUPPORTED
            if interval_us < 0:
                self.rates_hz.pop(msg_id, None)
            elif interval_us > 0:
                self.rates_hz[msg_id] = 1e6 / interval_us
            return mavlink.MAV_RESULT_ACCEPTED
        if c == mavlink.MAV_CMD_REQUEST_MESSAGE:
            self._send(int(p[0]))
            return mavlink.MAV_RESULT_ACCEPTED
        if c == mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self._send(AUTOPILOT_VERSION)
            return mavlink.MAV_RESULT_ACCEPTED
        return mavlink.MAV_RESULT_UNSUPPORTED

    def _fresh_target(self) -> bool:
        return self.target is not None and self._t - self.target.t <= _SETPOINT_FRESH_S

    # -- flying -------------------------------------------------------------------------------
    def _apply_events(self) -> None:
        while self._pending and self._pending[0].t <= self._t:
            self._apply(self._pending.pop(0))

    def _apply(self, e: SimEvent) -> None:
        self.log(f"{self._t:7.2f} s  event {e.kind}{'=' + e.value if e.value else ''}")
        if e.kind == "battery":
            self.critical, self.battery_critical = True, True
            self._set_mode(_LAND_MODE[self.autopilot], "battery failsafe")
        elif e.kind == "critical":
            self.critical = True
        elif e.kind == "mode":
            self._set_mode(e.value, "pilot")
        elif e.kind == "drop":
            self._silent_until = self._t + float(e.value)
        elif e.kind == "gps":
            self._no_position_until = self._t + float(e.value)
            self._lost_at = self._t

    def _fly(self, dt: float) -> None:
        kind = decode_mode(self.autopilot, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, self.custom_mode).flight_mode
        target = self.target
        age = math.inf if target is None else self._t - target.t
        if kind is FlightMode.OFFBOARD and self.autopilot is Autopilot.PX4 and age > _PARAMS[Autopilot.PX4]["COM_OF_LOSS_T"]:
            self._set_mode("AUTO.LOITER", "offboard setpoints lost")  # COM_OBL_RC_ACT 5: Hold
            kind = FlightMode.OTHER
        self._ekf_check()
        if self._px4_failsafe_position() and self.mode.startswith("AUTO."):
            self._set_mode("ALTCTL", "position lost: the failsafe falls back to altitude control")
            kind = FlightMode.OTHER
        if not self.armed:
            return
        if kind is FlightMode.OFFBOARD and age <= _PARAMS[Autopilot.ARDUPILOT]["GUID_TIMEOUT"]:
            self._held = False
            body = self.vehicle.body
            if self.autopilot is Autopilot.PX4:
                body.step_thrust(target.roll, target.pitch, target.yaw, target.thrust, dt)
            else:
                speed = _PARAMS[Autopilot.ARDUPILOT]["WP_SPD_UP" if target.thrust >= 0.5 else "WP_SPD_DN"]
                body.step(target.roll, target.pitch, target.yaw, (target.thrust - 0.5) * 2 * speed, dt)
        else:
            if not self._held:  # GUIDED without setpoints levels and holds, as a hold mode does
                self.vehicle.command(Command.LAND if kind is FlightMode.LAND else Command.HOLD)
                self._held = True
            self.vehicle.step(None, dt)
        if self._takeoff_alt is not None and self.vehicle.pose.altitude_m >= self._takeoff_alt - 0.5:
            self._takeoff_alt = None
            if self.autopilot is Autopilot.PX4:
                self._set_mode("AUTO.LOITER", "takeoff done")
        self._flown = self._flown or (self.armed and not self.vehicle.landed)
        if self.vehicle.landed and self.armed and self._flown:
            self._landed_at = self._landed_at if self._landed_at is not None else self._t
            if self._t - self._landed_at >= 2.0:
                self.armed = False
                self.log(f"{self._t:7.2f} s  landed at ({self.vehicle.pose.north_m:.2f}, {self.vehicle.pose.east_m:.2f}) m; disarmed")
                if self.autopilot is Autopilot.PX4:
                    self._set_mode("AUTO.LOITER", "disarmed after landing")
        else:
            self._landed_at = None

    def step(self, t: float, dt: float) -> None:
        self._t = t
        self._receive()
        self._apply_events()
        self._fly(dt)
        if MODE_MESSAGE[self.autopilot] == HEARTBEAT and HEARTBEAT not in self.rates_hz:
            self.rates_hz[HEARTBEAT] = 1.0
        for msg_id, hz in self.rates_hz.items():
            if t >= self._next_send.get(msg_id, 0.0):
                self._send(msg_id)
                self._next_send[msg_id] = t + 1.0 / hz


def run_vehicle(vehicle: MavlinkVehicle, rate_hz: float = 100.0, until: Callable[[], bool] = lambda: False, duration_s: float | None = None) -> None:
    """Fly in real time until `until()` or `duration_s`."""
    t0 = time.monotonic()
    dt = 1.0 / rate_hz
    step = 0
    while not until():
        t = step * dt
        if duration_s is not None and t >= duration_s:
            return
        vehicle.step(t, dt)
        step += 1
        delay = t0 + step * dt - time.monotonic()
        if delay > 0:
            time.sleep(delay)
