"""Autopilot messages folded into the core's Telemetry records, and the pose at any recent time.

The tracker takes each decoded MAVLink message with the time it arrived and keeps:
- the latest position and velocity (LOCAL_POSITION_NED) and attitude (ATTITUDE), each in a
  short ring buffer, so that a camera frame can be paired with the pose at its capture time;
- the slow state: flight mode, armed, system status (HEARTBEAT, and CURRENT_MODE between
  them), landed state
  (EXTENDED_SYS_STATE) and battery (BATTERY_STATUS);
- whether the autopilot still knows where the vehicle is: the GPS fix (GPS_RAW_INT, both
  autopilots) and ArduPilot's EKF flags (EKF_STATUS_REPORT). Each counts as lost only after it
  has once been good, so a vehicle that flies without GPS is not taken to have lost it. PX4 stops
  sending LOCAL_POSITION_NED while its estimate is invalid, which shows as stale telemetry
  unless GLOBAL_POSITION_INT's height above home goes on (ArduCopter's does), which then
  stands in for it;
- the ground: the core's ground plane z = 0 is the home position's altitude (HOME_POSITION,
  set where the vehicle armed), not the EKF origin's, which can sit metres off it (1.4 m above
  the ground in PX4's SIH). North and east stay the EKF's.

A sample holding NaN or inf is refused, named and counted, and never reaches a record. A
record's time is that of its older half, so a stream that stops shows as stale telemetry to
the lander's timeout instead of being papered over by the other stream.

Pure: messages and times in, records out. Only the autopilot's own messages (its system id,
component 1) are read.
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from dataclasses import dataclass

from pymavlink.dialects.v20 import all as mavlink

from riskland.geometry import Pose
from riskland.telemetry import FlightMode, Telemetry
from riskland.vehicle.dialect import Autopilot, Mode, decode_mode

UNKNOWN_MODE = Mode("UNKNOWN", FlightMode.OTHER)
LOCAL_STOPPED_S = 0.5
"""LOCAL_POSITION_NED this much older than a GLOBAL_POSITION_INT has stopped."""


@dataclass(frozen=True)
class VehicleStatus:
    """The slow state of the vehicle, as of its latest HEARTBEAT."""

    t: float
    autopilot: Autopilot
    mode: Mode
    armed: bool
    system_status: int  # MAV_STATE
    landed_state: int = 0  # MAV_LANDED_STATE; 0 until EXTENDED_SYS_STATE arrives
    battery_remaining_pct: int | None = None
    battery_charge_state: int | None = None  # MAV_BATTERY_CHARGE_STATE

    @property
    def in_air(self) -> bool:
        """Armed and not on the ground. Without EXTENDED_SYS_STATE, armed is taken as flying."""
        return self.armed and self.landed_state != mavlink.MAV_LANDED_STATE_ON_GROUND


@dataclass(frozen=True)
class Sample:
    t: float
    values: tuple[float, ...]


def push_sample(buffer: deque[Sample], sample: Sample, history_s: float) -> None:
    """Append to a ring buffer kept sorted by time and no longer than `history_s`."""
    if buffer and sample.t < buffer[-1].t:
        return  # out of order: the buffer stays sorted
    buffer.append(sample)
    while buffer and buffer[0].t < sample.t - history_s:
        buffer.popleft()


def _finite(values: tuple[float, ...]) -> bool:
    return all(isinstance(v, (int, float)) and math.isfinite(v) for v in values)


def _interpolate(buffer: tuple[Sample, ...], t: float, angles: bool) -> tuple[float, ...] | None:
    """Linear interpolation in a ring buffer (angles the short way round); the newest sample
    stands for anything after it, and nothing is invented before the oldest."""
    if not buffer or t < buffer[0].t:
        return None
    i = bisect.bisect_right(buffer, t, key=lambda s: s.t)
    if i >= len(buffer):
        return buffer[-1].values
    a, b = buffer[i - 1], buffer[i]
    w = (t - a.t) / (b.t - a.t) if b.t > a.t else 1.0
    if angles:
        return tuple(x + w * math.remainder(y - x, 2 * math.pi) for x, y in zip(a.values, b.values))
    return tuple(x + w * (y - x) for x, y in zip(a.values, b.values))


def _on_ground(position: tuple[float, ...], home_down_m: float) -> tuple[float, ...]:
    """A sample with its down on the core's ground plane. The buffers keep the EKF's own z, so
    a new home moves every sample alike."""
    north, east, down, *velocity = position
    return (north, east, down - home_down_m, *velocity)


@dataclass(frozen=True)
class PoseHistory:
    """A copy of the tracker's ring buffers: the inference thread reads poses from it while the
    event loop goes on filling the buffers."""

    position: tuple[Sample, ...]
    attitude: tuple[Sample, ...]
    home_down_m: float

    def pose_at(self, t: float) -> Pose | None:
        """The pose at time t, interpolated between samples; None before the history starts."""
        position = _interpolate(self.position, t, angles=False)
        attitude = _interpolate(self.attitude, t, angles=True)
        if position is None or attitude is None:
            return None
        return Pose(*_on_ground(position, self.home_down_m)[:3], *attitude)


class TelemetryTracker:
    def __init__(self, autopilot_system_id: int, history_s: float = 2.0) -> None:
        self.autopilot_system_id = autopilot_system_id
        self.history_s = history_s
        self.status: VehicleStatus | None = None
        self.rejected = 0
        self.last_rejection = ""
        self._position: deque[Sample] = deque()
        self._attitude: deque[Sample] = deque()
        self._t_local = -math.inf  # when LOCAL_POSITION_NED last came
        self.home_down_m: float | None = None  # local z of the home position; None until it is known
        self._estimate: dict[str, str | None] = {}  # source (gps, ekf): why it is lost now, None while good; absent until good once

    def from_autopilot(self, msg) -> bool:
        return msg.get_srcSystem() == self.autopilot_system_id and msg.get_srcComponent() == mavlink.MAV_COMP_ID_AUTOPILOT1

    # -- input --------------------------------------------------------------------------------
    def feed(self, msg, t: float) -> str | None:
        """Fold in one message received at `t`. Returns why it was refused, or None."""
        if not self.from_autopilot(msg):
            return None
        handler = getattr(self, f"_on_{msg.get_type().lower()}", None)
        problem = handler(msg, t) if handler is not None else None
        if problem:
            self.rejected += 1
            self.last_rejection = problem
        return problem

    def _push(self, buffer: deque[Sample], sample: Sample) -> None:
        push_sample(buffer, sample, self.history_s)

    def _on_local_position_ned(self, msg, t: float) -> str | None:
        values = (msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz)
        if not _finite(values):
            return f"LOCAL_POSITION_NED holds a non-finite value: {values}"
        self._push(self._position, Sample(t, values))
        self._t_local = t
        return None

    def _on_global_position_int(self, msg, t: float) -> str | None:
        """While the position is lost, the height above home and the climb rate it still
        reports stand in for a LOCAL_POSITION_NED that has stopped (ArduCopter stops it some
        15 s after its GPS goes; its barometric altitude goes on here). North and east stay
        where they last were: visual odometry, where it serves, replaces them."""
        values = (msg.relative_alt / 1000, msg.vz / 100)
        if not _finite(values):
            return f"GLOBAL_POSITION_INT holds a non-finite value: {values}"
        if self.position_lost is not None and t - self._t_local > LOCAL_STOPPED_S and self._position:
            north, east, *_ = self._position[-1].values
            up, climb_down = values
            self._push(self._position, Sample(t, (north, east, (self.home_down_m or 0.0) - up, 0.0, 0.0, climb_down)))
        return None

    def _on_home_position(self, msg, t: float) -> str | None:
        if not _finite((msg.z,)):
            return f"HOME_POSITION holds a non-finite z: {msg.z}"
        self.home_down_m = msg.z
        return None

    def _on_attitude(self, msg, t: float) -> str | None:
        values = (msg.roll, msg.pitch, msg.yaw)
        if not _finite(values):
            return f"ATTITUDE holds a non-finite value: {values}"
        self._push(self._attitude, Sample(t, values))
        return None

    def _on_heartbeat(self, msg, t: float) -> str | None:
        autopilot = Autopilot.from_heartbeat(msg.autopilot)
        if autopilot is None:
            return f"HEARTBEAT from an autopilot riskland does not fly (MAV_AUTOPILOT {msg.autopilot})"
        previous = self.status
        self.status = VehicleStatus(
            t=t,
            autopilot=autopilot,
            mode=decode_mode(autopilot, msg.base_mode, msg.custom_mode),
            armed=bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED),
            system_status=msg.system_status,
            landed_state=previous.landed_state if previous else 0,
            battery_remaining_pct=previous.battery_remaining_pct if previous else None,
            battery_charge_state=previous.battery_charge_state if previous else None,
        )
        return None

    def _on_current_mode(self, msg, t: float) -> str | None:
        """CURRENT_MODE (PX4 sends it on every change): the mode without waiting for the next
        HEARTBEAT, which PX4 sends only once a second."""
        if self.status is not None:
            self._replace_status(mode=decode_mode(self.status.autopilot, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, msg.custom_mode))
        return None

    def _replace_status(self, **changes: object) -> None:
        if self.status is not None:
            self.status = VehicleStatus(**{**self.status.__dict__, **changes})

    def _on_extended_sys_state(self, msg, t: float) -> str | None:
        self._replace_status(landed_state=msg.landed_state)
        return None

    def _lost(self, source: str, why: str | None) -> None:
        if why is None or source in self._estimate:
            self._estimate[source] = why

    def _on_gps_raw_int(self, msg, t: float) -> str | None:
        fix = msg.fix_type
        self._lost("gps", None if fix >= mavlink.GPS_FIX_TYPE_3D_FIX else f"GPS fix lost (fix type {fix})")
        return None

    def _on_ekf_status_report(self, msg, t: float) -> str | None:
        flags = msg.flags
        good = bool(flags & mavlink.EKF_POS_HORIZ_ABS) and not flags & mavlink.EKF_CONST_POS_MODE
        self._lost("ekf", None if good else f"the EKF has no absolute horizontal position (flags 0x{flags:x})")
        return None

    @property
    def position_lost(self) -> str | None:
        """Why the autopilot's position estimate cannot be trusted now, or None while it can."""
        return next((why for why in self._estimate.values() if why is not None), None)

    def _on_battery_status(self, msg, t: float) -> str | None:
        remaining = msg.battery_remaining if msg.battery_remaining >= 0 else None  # -1: not known
        self._replace_status(battery_remaining_pct=remaining, battery_charge_state=getattr(msg, "charge_state", None) or None)
        return None

    # -- output -------------------------------------------------------------------------------
    def _record(self, t: float, position: tuple[float, ...], attitude: tuple[float, ...]) -> Telemetry:
        status = self.status
        mode = status.mode.flight_mode if status else FlightMode.OTHER
        landed = status is not None and (status.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND or not status.armed)
        north, east, down, vn, ve, vd = position
        roll, pitch, yaw = attitude
        return Telemetry(north, east, down, roll, pitch, yaw, t=t, mode=mode, landed=landed, velocity_ned_m_s=(vn, ve, vd))

    def latest(self) -> Telemetry | None:
        """The newest position and attitude as one record, stamped with the older of the two."""
        if not self._position or not self._attitude:
            return None
        p, a = self._position[-1], self._attitude[-1]
        return self._record(min(p.t, a.t), _on_ground(p.values, self.home_down_m or 0.0), a.values)

    def history(self) -> PoseHistory:
        return PoseHistory(tuple(self._position), tuple(self._attitude), self.home_down_m or 0.0)

    def pose_at(self, t: float) -> Pose | None:
        """The pose at time t, interpolated between samples; None before the history starts."""
        return self.history().pose_at(t)

    def takeover_refusal(self, now: float, min_altitude_m: float, fresh_s: float) -> str | None:
        """Why the vehicle may not be taken over at `now`, or None: it must be armed, in the
        air, above the minimum altitude, and its telemetry no older than `fresh_s`."""
        status, telemetry = self.status, self.latest()
        if status is None:
            return "no HEARTBEAT from the autopilot yet"
        if not status.armed:
            return "the vehicle is not armed"
        if not status.in_air:
            return "the vehicle is on the ground"
        if telemetry is None:
            return "no position and attitude from the autopilot yet"
        if now - telemetry.t > fresh_s:
            return f"the autopilot's position and attitude are {now - telemetry.t:.1f} s old"
        if telemetry.altitude_m < min_altitude_m:
            return f"the vehicle is {telemetry.altitude_m:.1f} m up, below the {min_altitude_m:g} m minimum"
        return None
