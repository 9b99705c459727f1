"""The link to the autopilot and what is set up on it: the first HEARTBEAT, the message rates
the core and the triggers need (asked again when telemetry stops, for an autopilot that
rebooted has forgotten them), the autopilot's own parameters the commander and the descent keep
to, and the companion's HEARTBEAT at 1 Hz."""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

from pymavlink.dialects.v20 import all as mavlink

from riskland.config import Config
from riskland.control.descent import within_autopilot_limit
from riskland.daemon.sd_notify import Notifier
from riskland.errors import RisklandError
from riskland.vehicle.dialect import AUTOPILOT_PARAMS, MODE_MESSAGE, Autopilot, climb_thrust, descent_limit_m_s
from riskland.vehicle.link import AutopilotLink
from riskland.vehicle.offboard import OffboardCommander
from riskland.vehicle.telemetry import TelemetryTracker

log = logging.getLogger("riskland")

# SYS_STATUS, BATTERY_STATUS, EXTENDED_SYS_STATE, HOME_POSITION and GPS_RAW_INT as the core and
# the triggers need them; the mode (MODE_MESSAGE) fast enough to see a pilot's change within a few
# control steps.
_MESSAGE_RATES_HZ = {
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: 2.0,
    mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: 2.0,
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0,
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: 1.0,
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: 2.0,  # the fix, for a lost position estimate
}
_EKF_RATES_HZ = {Autopilot.ARDUPILOT: {mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT: 2.0}}  # ArduPilot's estimator flags; PX4 has no such message
_MODE_RATE_HZ = 10.0
STALE_S = 2.0  # telemetry this old is taken to have stopped
_REASK_S = 5.0  # …and the rates are asked for again at most this often


@dataclass(frozen=True)
class Connection:
    commander: OffboardCommander
    config: Config  # the configuration, within the autopilot's own limits


class TelemetryRates:
    def __init__(self, link: AutopilotLink, tracker: TelemetryTracker, telemetry_rate_hz: float, clock: Callable[[], float],
                 extra_rates_hz: Callable[[Autopilot], dict[int, float]] = lambda autopilot: {}) -> None:
        self.link, self.tracker, self.rate_hz, self.clock = link, tracker, telemetry_rate_hz, clock
        self._extra = extra_rates_hz  # what else the shell reads, by autopilot (the simulator's truth)
        self.last_request = -1e9

    def request(self) -> None:
        assert self.tracker.status is not None
        mode = MODE_MESSAGE[self.tracker.status.autopilot]
        hz = self.rate_hz
        ekf = _EKF_RATES_HZ.get(self.tracker.status.autopilot, {})
        extra = self._extra(self.tracker.status.autopilot)
        self.link.request_message_rates({**_MESSAGE_RATES_HZ, **ekf, mode: _MODE_RATE_HZ, mavlink.MAVLINK_MSG_ID_ATTITUDE: hz, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: hz,
                                        # The height above home, for when LOCAL_POSITION_NED stops without a GPS.
                                        mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: hz, **extra})
        self.last_request = self.clock()

    def reask_if_stopped(self) -> bool:
        """Ask again when telemetry has stopped; whether it did."""
        now, telemetry = self.clock(), self.tracker.latest()
        if (telemetry is None or now - telemetry.t > STALE_S) and now - self.last_request > _REASK_S:
            self.request()
            return True
        return False

    async def run(self) -> None:
        while True:
            await asyncio.sleep(1.0)
            self.reask_if_stopped()


async def connect(link: AutopilotLink, on_message: Callable[[Any, float], None], tracker: TelemetryTracker, rates: TelemetryRates,
                  config: Config, notifier: Notifier, clock: Callable[[], float]) -> Connection:
    """Open the link, wait for the autopilot's HEARTBEAT, ask for the rates, and read the
    parameters the commander and the descent keep to."""
    log.info("connecting to the autopilot on %s", link.url)
    notifier.status(f"waiting for the autopilot on {link.url}")
    await link.open(on_message, clock)
    status = tracker.status
    deadline = clock() + 5.0
    while status is None and clock() < deadline:
        await asyncio.sleep(0.05)
        status = tracker.status
    if status is None:
        raise RisklandError(f"{link.url}: MAVSDK saw the autopilot, but no HEARTBEAT of a PX4 or ArduPilot autopilot reached riskland")
    rates.request()
    action, params = link.plugins()
    values = await read_params(params, AUTOPILOT_PARAMS[status.autopilot])
    thrust = climb_thrust(status.autopilot, config.vehicle, values)
    if status.autopilot is Autopilot.ARDUPILOT:
        commander = OffboardCommander(link.offboard, action, thrust, lambda: link.set_mode(Autopilot.ARDUPILOT, "GUIDED_NOGPS"), frozenset({"GUIDED"}))
    else:
        commander = OffboardCommander(link.offboard, action, thrust)  # OFFBOARD flies attitude setpoints without a position
    limit = descent_limit_m_s(status.autopilot, values)
    if limit is not None and limit < config.descent.fast_rate_m_s:
        config = replace(config, descent=within_autopilot_limit(config.descent, limit))
        log.info("descent: at most %.1f m/s high up, within the autopilot's own descent limit of %.1f m/s", config.descent.fast_rate_m_s, limit)
    log.info("connected: %s, system %d, mode %s; climb→thrust from %s", status.autopilot.value, config.link.autopilot_system_id, status.mode.name, values or "the configuration")
    return Connection(commander, config)


async def read_params(params: Any, groups: tuple[tuple[str, ...], ...]) -> dict[str, float]:
    """The first group of parameter names the autopilot knows, one at a time (MAVSDK's
    parameter client mixes up concurrent answers); {} when it knows none of them."""
    for names in groups:
        values: dict[str, float] = {}
        for name in names:
            try:
                values[name] = await asyncio.wait_for(asyncio.to_thread(params.get_param_float, name), 5.0)
            except Exception:  # absent in this autopilot version, or no answer in time
                break
        if len(values) == len(names):
            return values
    return {}


async def heartbeat_loop(link: AutopilotLink, system_status: Callable[[], int]) -> None:
    """The companion's HEARTBEAT at 1 Hz, with the system_status it is given (ACTIVE while it
    flies or lands the vehicle, STANDBY while it waits, CRITICAL when it could not land)."""
    while True:
        link.send_heartbeat(system_status())
        await asyncio.sleep(1.0)
