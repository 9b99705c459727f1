"""Every MAVLink message the link hands over, and what the triggers make of it. A failsafe in
STANDBY is accepted only while the vehicle may be taken over (armed, in the air, high enough,
with fresh telemetry); a cancel counts while riskland is in control or touching down. Each
trigger is written to the flight log, a command gets its COMMAND_ACK, and a refusal is told to
the ground station in a STATUSTEXT. What is accepted
waits here for the control task's next step."""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import all as mavlink

from riskland.config import Config
from riskland.control.lander import CONTROLLING, State
from riskland.daemon.retake_guard import RetakeGuard
from riskland.vehicle import statustext
from riskland.vehicle.link import AutopilotLink
from riskland.vehicle.statustext import GcsText
from riskland.vehicle.telemetry import TelemetryTracker
from riskland.vehicle.triggers import Action, Trigger, TriggerMonitor

log = logging.getLogger("riskland")


class TriggerHandler:
    def __init__(self, config: Config, tracker: TelemetryTracker, link: AutopilotLink, state: Callable[[], State], event: Callable[..., None],
                 tell: Callable[[GcsText], object] = lambda text: None) -> None:
        self.config, self.tracker, self.link = config, tracker, link
        self._state, self._event, self._tell = state, event, tell
        ids = config.link
        self.monitor = TriggerMonitor(config.triggers, ids.system_id, ids.component_id, ids.autopilot_system_id)
        self.failsafe: Trigger | None = None  # accepted, not yet taken by the control task
        self.cancel = False
        self._position_lost: str | None = None
        self.guard = RetakeGuard()

    def take(self) -> tuple[Trigger | None, bool]:
        """The failsafe and the cancel that came since the last call."""
        taken = self.failsafe, self.cancel
        self.failsafe, self.cancel = None, False
        return taken

    def resume(self, trigger: Trigger) -> None:
        """A failsafe of riskland's own making: the emergency a killed process left, which the
        caller has checked may be resumed."""
        log.warning("failsafe: %s", trigger.describe())
        self.failsafe = trigger
        self._logged(trigger, self._state(), None)

    def _logged(self, trigger: Trigger, state: State, result: int | None) -> None:
        self._event("trigger", action=trigger.action.value, trigger_kind=trigger.kind, source=list(trigger.source), detail=trigger.detail, state=state.value, result=result)

    def takeover_refusal(self, now: float, trigger: Trigger | None = None) -> str | None:
        """Why the vehicle may not be taken at `now` (by `trigger`; None: a resumption), or None."""
        refusal = self.tracker.takeover_refusal(now, self.config.triggers.min_altitude_m, self.config.lander.telemetry_timeout_s)
        return refusal or self.guard.refusal(trigger, self.tracker.position_lost)

    def on_message(self, msg: Any, t: float) -> None:
        problem = self.tracker.feed(msg, t)
        status = self.tracker.status
        if status is not None and not status.in_air:
            self.guard.on_ground()
        if problem and str(self.tracker.rejected).rstrip("0") == "1":  # the 1st, 10th, 100th…: a flood stays readable
            log.warning("refused telemetry (%d so far): %s", self.tracker.rejected, problem)
        if msg.get_type() == "STATUSTEXT" and self.tracker.from_autopilot(msg):
            log.info("autopilot says: %s", msg.text)
        trigger = self.monitor.feed(msg, t) or self._position_trigger(msg, t)
        if trigger is not None:
            self.on_trigger(trigger)

    def _position_trigger(self, msg: Any, t: float) -> Trigger | None:
        """`triggers.position_lost`: a trigger as the estimate is lost, once per loss."""
        if not self.config.triggers.position_lost:
            return None
        lost, was = self.tracker.position_lost, self._position_lost
        self._position_lost = lost
        if lost is None or was is not None:
            return None
        return Trigger(t, Action.FAILSAFE, "position", (msg.get_srcSystem(), msg.get_srcComponent()), lost)

    def on_trigger(self, trigger: Trigger) -> None:
        state = self._state()
        result = mavlink.MAV_RESULT_ACCEPTED
        if trigger.action is Action.REFUSE:
            result = mavlink.MAV_RESULT_DENIED
            log.warning("ignored: %s", trigger.describe())
            self._tell(statustext.refused(trigger.detail))
        elif trigger.action is Action.CANCEL:
            if state in CONTROLLING or state is State.TOUCHDOWN:
                self.cancel = True
                log.warning("cancel: %s", trigger.describe())
            else:
                log.info("cancel with nothing to cancel (%s): %s", state.value, trigger.describe())
        elif state is State.STANDBY and self.failsafe is None:
            refusal = self.takeover_refusal(trigger.t, trigger)
            if refusal:
                result = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
                log.warning("no takeover (%s): %s", refusal, trigger.describe())
                self._tell(statustext.refused(refusal))
            else:
                self.failsafe = trigger
                log.warning("failsafe: %s", trigger.describe())
        self._logged(trigger, state, result)
        if trigger.command is not None:
            self.link.send_ack(trigger.command, result, trigger.source)
