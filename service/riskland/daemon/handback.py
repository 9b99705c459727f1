"""Giving control back to the autopilot when riskland must let go outside the lander's own
decisions: at a shutdown while in control (SIGTERM, SIGINT, a failed task), and from the
watchdog's thread when the control loop stalls in control. Either way the autopilot gets
`lander.abort_mode`, and the landing record and the ground station's texts say so."""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable

from riskland.config import Config
from riskland.control.lander import CONTROLLING, MODE_COMMAND, State
from riskland.daemon.recorder import FlightRecorder
from riskland.vehicle import statustext
from riskland.vehicle.offboard import OffboardCommander
from riskland.vehicle.statustext import GcsText

log = logging.getLogger("riskland")

_ANSWER_S = 5.0  # how long a shutdown waits for the autopilot to take the mode


class HandBack:
    def __init__(self, config: Config, recorder: FlightRecorder, tell: Callable[[GcsText], object] = lambda text: None) -> None:
        self.config, self.recorder, self.tell = config, recorder, tell
        self.commander: OffboardCommander | None = None  # once connected

    async def at_shutdown(self, state: State, why: str) -> None:
        """Hand back if in control, and close the emergency's record either way."""
        why = why or "stop"
        if state in CONTROLLING and self.commander is not None:
            command = MODE_COMMAND[self.config.lander.abort_mode]
            log.warning("%s during %s: handing back to the autopilot (%s) before exit", why, state.value, command.value)
            self.tell(statustext.shutdown_handback(why, command))
            try:
                error = await asyncio.wait_for(self.commander.execute(command), _ANSWER_S)
            except asyncio.TimeoutError:
                error = f"no answer within {_ANSWER_S:g} s"
            self.recorder.event("handback", state=state.value, command=command.value, why=why, error=error)
            self.recorder.note(f"handed back to {command.value} on {why}")
            self.recorder.finish(final_state=State.HANDBACK.value, reason=why)
        elif self.recorder.episode is not None:
            self.recorder.note(f"service stopped ({why}) in {state.value}")
            self.recorder.finish(final_state=state.value, reason=why)

    def on_stall(self, age_s: float) -> None:
        """From the watchdog thread: the loop is stuck while in control, so hand back from here."""
        assert self.commander is not None
        command = MODE_COMMAND[self.config.lander.abort_mode]
        log.error("control loop silent for %.2f s while in control: handing back (%s) from the watchdog", age_s, command.value)
        error = self.commander.hand_back_blocking(command)
        self.tell(statustext.shutdown_handback("control loop stalled", command))
        self.recorder.note(f"watchdog: control loop silent {age_s:.2f} s, handed back to {command.value}" + (f" ({error})" if error else ""))
