"""The status lines: one per state change, and one every `service.status_interval_s` in
STANDBY, to the journal and to systemd's STATUS=; and each step's decision to the ground
station's texts (`gcs_texts`)."""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable

from riskland.control.lander import LanderDecision, State
from riskland.daemon.gcs_texts import GcsTexts
from riskland.daemon.sd_notify import Notifier
from riskland.telemetry import Telemetry
from riskland.vehicle.telemetry import TelemetryTracker

log = logging.getLogger("riskland")


class StatusLines:
    def __init__(self, tracker: TelemetryTracker, notifier: Notifier, clock: Callable[[], float], texts: GcsTexts | None = None) -> None:
        self.tracker, self.notifier, self.clock, self.texts = tracker, notifier, clock, texts

    def decision(self, decision: LanderDecision, telemetry: Telemetry | None, trigger_kind: str | None) -> None:
        """Every control step: the ground station hears of its state changes and progress;
        `trigger_kind` names the trigger the step took (command, battery…)."""
        if self.texts is None:
            return
        if trigger_kind is not None:
            self.texts.narrator.trigger(trigger_kind)
        self.texts.decision(decision, telemetry)

    def line(self, state: State, event: str, telemetry: Telemetry | None) -> str:
        """Say where the service stands: the state, the autopilot, the battery and the position."""
        status = self.tracker.status
        parts = [state.value + (f" ({event})" if event else "")]
        if status is not None:
            parts.append(f"{status.autopilot.value} {status.mode.name}{', armed' if status.armed else ''}")
            if status.battery_remaining_pct is not None:
                parts.append(f"battery {status.battery_remaining_pct}%")
        if telemetry is not None:
            age = self.clock() - telemetry.t
            parts.append(f"at ({telemetry.north_m:.1f}, {telemetry.east_m:.1f}) m, {telemetry.altitude_m:.1f} m up" + (f", telemetry {age:.1f} s old" if age > 1.0 else ""))
        else:
            parts.append("no position yet")
        text = "; ".join(parts)
        log.info("%s", text)
        self.notifier.status(text)
        return text

    async def run(self, state: Callable[[], State], interval_s: float) -> None:
        """A line every `interval_s` while in STANDBY; the control task says the rest."""
        last = self.clock()
        while True:
            await asyncio.sleep(1.0)
            now = self.clock()
            if state() is State.STANDBY and now - last >= interval_s:
                self.line(State.STANDBY, "", self.tracker.latest())
                last = now
