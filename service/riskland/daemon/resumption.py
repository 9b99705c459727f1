"""Crash-only resumption at start: the emergency a killed process left (`emergency_record`),
resumed at once when the vehicle is still armed, in the air and above `triggers.min_altitude_m`,
and let go with a reason otherwise."""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable
from dataclasses import asdict

from riskland.config import Config
from riskland.daemon.emergency_record import resume_refusal
from riskland.daemon.recorder import FlightRecorder
from riskland.daemon.standby import TriggerHandler
from riskland.vehicle.triggers import Action, Trigger

log = logging.getLogger("riskland")


class Resumption:
    """At start, once connected: the emergency a killed process left, resumed or let go."""

    def __init__(self, config: Config, recorder: FlightRecorder, triggers: TriggerHandler, clock: Callable[[], float], wall: Callable[[], float]) -> None:
        self.config, self.recorder, self.triggers = config, recorder, triggers
        self.clock, self.wall = clock, wall

    async def check(self, wait_s: float = 3.0) -> bool:
        """Resume the emergency left behind if it may be; whether it was. It waits up to
        `wait_s` for the vehicle's state and position, which a fresh connection may not have yet."""
        file = self.recorder.emergency_file
        record = file.read() if self.recorder.resumable else None
        if record is None:
            return False
        deadline = self.clock() + wait_s
        while self.clock() < deadline and self.triggers.takeover_refusal(self.clock()) is not None:
            await asyncio.sleep(0.05)
        now = self.wall()
        refusal = resume_refusal(record, now, self.config.service.resume_within_s, self.triggers.takeover_refusal(self.clock()))
        first = f"the {record.trigger.get('kind')} emergency that process {record.pid} left {record.age_s(now):.1f} s ago"
        if refusal is not None:
            log.warning("not resuming %s: %s", first, refusal)
            self.recorder.event("resume", resumed=False, why=refusal, record=asdict(record))
            file.remove()
            return False
        self.recorder.resumed_from = {
            "trigger": record.trigger, "trigger_utc": record.trigger_utc, "gap_s": round(record.age_s(now), 2),
            "pid": record.pid, "landing_record": record.landing_record,
        }
        ids = self.config.link
        self.triggers.resume(Trigger(self.clock(), Action.FAILSAFE, "resume", (ids.system_id, ids.component_id), f"resuming {first}"))
        return True
