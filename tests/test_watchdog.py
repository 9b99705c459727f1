"""The watchdog fires once when the control loop goes silent while in control."""

from __future__ import annotations

import time

from riskland.daemon.watchdog import ControlWatchdog
from fake_clock import Clock


def test_silence_in_control_fires_once_and_a_beat_out_of_control_rearms() -> None:
    clock, stalls = Clock(), []
    dog = ControlWatchdog(0.5, stalls.append, clock)
    dog.beat(in_control=True)
    clock.t = 0.4
    assert not dog.check()
    clock.t = 0.6
    assert dog.check() and stalls == [0.6]
    clock.t = 5.0
    assert not dog.check() and dog.fired  # once
    dog.beat(in_control=True)  # the loop is back, still in control: it stays fired
    clock.t = 6.0
    assert not dog.check()
    dog.beat(in_control=False)
    assert not dog.fired
    clock.t = 9.0
    assert not dog.check()  # out of control, silence is no stall


def test_the_thread_notices_a_stall_on_its_own() -> None:
    stalls: list[float] = []
    dog = ControlWatchdog(0.05, stalls.append)
    dog.start()
    try:
        dog.beat(in_control=True)
        deadline = time.monotonic() + 2.0
        while not stalls and time.monotonic() < deadline:
            time.sleep(0.01)
    finally:
        dog.stop()
    assert len(stalls) == 1 and stalls[0] > 0.05
