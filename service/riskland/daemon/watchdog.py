"""A thread that notices when the control loop stops stepping while riskland is in control.

MAVSDK repeats the last setpoint at 20 Hz from its own threads, even while the event loop is
stuck, so a hung pipeline would otherwise hold an old attitude for ever. The watchdog runs
outside the event loop and, once the loop has been silent for `timeout_s`, calls `on_stall`
once (the daemon hands back to the autopilot from there). It re-arms when the loop beats again.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable


class ControlWatchdog:
    def __init__(self, timeout_s: float, on_stall: Callable[[float], None], clock: Callable[[], float] = time.monotonic) -> None:
        self.timeout_s = timeout_s
        self._on_stall = on_stall
        self._clock = clock
        self._last = clock()
        self._armed = False
        self._fired = False
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="riskland-watchdog", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def beat(self, in_control: bool) -> None:
        """The control loop stepped; `in_control`: riskland holds (or is taking) control."""
        self._last = self._clock()
        self._armed = in_control
        if not in_control:
            self._fired = False

    def check(self) -> bool:
        """Fire if the loop has been silent too long while in control; True if it fired now."""
        age = self._clock() - self._last
        if self._armed and not self._fired and age > self.timeout_s:
            self._fired = True
            self._on_stall(age)
            return True
        return False

    @property
    def fired(self) -> bool:
        return self._fired

    def _run(self) -> None:
        while not self._stop.wait(self.timeout_s / 5):
            self.check()

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
