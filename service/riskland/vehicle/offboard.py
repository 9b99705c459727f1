"""The lander's setpoints and commands, carried out through MAVSDK's offboard and action plugins.

- Setpoints: roll, pitch and yaw as given; the climb rate becomes thrust by the autopilot's
  dialect (`vehicle/dialect.py`). `set_attitude` only packs and sends, so it runs on the event
  loop; MAVSDK then repeats the last one at 20 Hz on its own.
- START_OFFBOARD: the first setpoint goes out before `start()`, as PX4 requires. MAVSDK maps
  start to PX4 OFFBOARD and to ArduCopter GUIDED.
- Without a position (flying on visual odometry): PX4's OFFBOARD takes attitude setpoints with
  no position (`offboardCheck.cpp` asks only for what the setpoint's fields need), but
  ArduCopter's GUIDED needs one, and its EKF failsafe would land it blind. There riskland asks
  for GUIDED_NOGPS (mode 20), which reads the same attitude targets and thrust, and which the
  EKF failsafe leaves alone (`ekf_check.cpp`: it acts only in modes that require a position).
- DISARM, after riskland's own touchdown on vision: MAVSDK's disarm, and its forced disarm
  (`kill`) where the autopilot refuses (PX4 wants its own land detector's word).
- LAND and HOLD hand control to the autopilot's land and hold modes (PX4 AUTO.LAND and
  AUTO.LOITER; ArduCopter LAND and BRAKE). RELEASE, after a pilot takeover, sends nothing: the
  pilot's mode stands. In each case the offboard plugin is then destroyed: that is the one way
  to stop MAVSDK repeating the last setpoint without a mode change of its own (`stop()` also
  switches to Hold), and PX4 otherwise returns to OFFBOARD after the landing's disarm.

Every MAVSDK error is logged and returned; the lander's own timeouts and mode checks then
decide the transition (a refused start ends in ABORT by `lander.takeover_timeout_s`).
"""

from __future__ import annotations

import asyncio
import logging
import math
from collections.abc import Callable
from typing import Any

from riskland.control.lander import Command
from riskland.control.setpoint import Setpoint
from riskland.telemetry import Telemetry
from riskland.vehicle.dialect import ClimbThrust

log = logging.getLogger("riskland.offboard")


class OffboardCommander:
    def __init__(self, make_offboard: Callable[[], Any], action: Any, thrust: ClimbThrust,
                 position_free_mode: Callable[[], None] | None = None, needs_position: frozenset[str] = frozenset()) -> None:
        """`position_free_mode` asks the autopilot for the mode that follows attitude setpoints
        without a position, where the offboard mode (one of `needs_position`) needs one."""
        self._make_offboard = make_offboard
        self.offboard: Any = None
        self.action = action
        self.thrust = thrust
        self.errors: list[str] = []
        self._position_free_mode = position_free_mode
        self._needs_position = needs_position
        self.without_position = False  # flying on vision: the autopilot has no position to hold
        self._t_asked = -math.inf

    def keep_position_free(self, mode: str, now: float, every_s: float = 1.0) -> None:
        """Without a position, out of an offboard mode that needs one: ask again at most every
        `every_s` until the autopilot reports the one that does not."""
        if self.without_position and self._position_free_mode is not None and mode in self._needs_position and now - self._t_asked >= every_s:
            self._t_asked = now
            log.warning("position lost in %s, which needs one: asking for the position-free attitude mode", mode)
            self._position_free_mode()

    def stream(self, setpoint: Setpoint, telemetry: Telemetry, t: float) -> None:
        """Send one attitude setpoint now (non-blocking)."""
        from mavsdk.plugins.offboard import Attitude

        if self.offboard is None:
            self.offboard = self._make_offboard()
        thrust = self.thrust.thrust(setpoint.climb_m_s, telemetry.climb_m_s, telemetry.roll_rad, telemetry.pitch_rad, t)
        attitude = Attitude(setpoint.roll_deg, setpoint.pitch_deg, math.degrees(math.remainder(setpoint.yaw_rad, 2 * math.pi)), thrust)
        try:
            self.offboard.set_attitude(attitude)
        except Exception as err:
            self._failed("set_attitude", err)

    async def execute(self, command: Command) -> str | None:
        """Carry out a lander command; returns the error, if any, after logging it."""
        if command is Command.NONE:
            return None
        if command is Command.START_OFFBOARD:
            self.thrust.reset()
            if self.offboard is None:
                return self._failed(command.value, RuntimeError("no setpoint was streamed first"))
            if self.without_position and self._position_free_mode is not None:
                return await self._call(command, self._position_free_mode)  # MAVSDK's start would ask for GUIDED
            return await self._call(command, self.offboard.start)
        if command is Command.RELEASE:
            log.info("released control: riskland commands nothing more")
            error = None
        elif command is Command.DISARM:
            error = await self._call(command, self.action.disarm)
            if error is not None:
                # PX4 refuses it until its land detector has seen the landing, which without a
                # position it may never see; the lander has seen the vehicle stop on the ground.
                error = await self._call(command, self.action.kill)
        else:
            error = await self._call(command, self.action.land if command is Command.LAND else self.action.hold)
        self._stop_repeating()
        return error

    async def _call(self, command: Command, call: Callable[[], Any]) -> str | None:
        try:
            await asyncio.to_thread(call)
        except Exception as err:
            return self._failed(command.value, err)
        log.info("%s: accepted by the autopilot", command.value)
        return None

    def _stop_repeating(self) -> None:
        offboard, self.offboard = self.offboard, None
        if offboard is not None:
            offboard.destroy()

    def hand_back_blocking(self, command: Command) -> str | None:
        """LAND or HOLD from any thread: the watchdog's way out while the event loop stands still."""
        try:
            (self.action.land if command is Command.LAND else self.action.hold)()
        except Exception as err:
            return self._failed(command.value, err)
        finally:
            self._stop_repeating()
        return None

    def _failed(self, what: str, err: Exception) -> str:
        message = f"{what} failed: {err}"
        self.errors.append(message)
        log.error("MAVSDK %s", message)
        return message
