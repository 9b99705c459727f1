"""Which messages start the emergency landing, which cancel it, and which are ignored."""

from __future__ import annotations

from dataclasses import replace

import pytest

from mavlink_messages import Sender, command, heartbeat
from riskland.config import TriggerConfig
from riskland.vehicle.triggers import Action, TriggerMonitor

AUTOPILOT, GCS = Sender(1, 1), Sender(255, 190)
KEY = bytes(range(32))


def monitor(**config: object) -> TriggerMonitor:
    return TriggerMonitor(replace(TriggerConfig(), **config), 1, 191, 1)


def test_the_trigger_command_to_the_companion_starts_the_landing() -> None:
    trigger = monitor().feed(command(GCS, 31010), 3.0)
    assert (trigger.action, trigger.kind, trigger.source, trigger.command, trigger.t) == (Action.FAILSAFE, "command", (255, 190), 31010, 3.0)


def test_the_cancel_command_cancels() -> None:
    assert monitor().feed(command(GCS, 31011), 0.0).action is Action.CANCEL


def test_commands_for_another_component_or_of_another_kind_are_not_triggers() -> None:
    m = monitor()
    assert m.feed(command(GCS, 31010, target=(1, 1)), 0.0) is None  # the autopilot's
    assert m.feed(command(GCS, 31010, target=(2, 191)), 0.0) is None  # another vehicle's companion
    assert m.feed(command(GCS, 400), 0.0) is None


def test_the_autopilot_may_send_the_trigger_and_others_need_accepting() -> None:
    assert monitor().feed(command(Sender(1, 1), 31010), 0.0).action is Action.FAILSAFE
    foreign = monitor().feed(command(Sender(77, 190), 31010), 0.0)
    assert foreign.action is Action.REFUSE and "77" in foreign.detail and foreign.command == 31010
    assert monitor(accept_system_ids=(77,)).feed(command(Sender(77, 190), 31010), 0.0).action is Action.FAILSAFE
    assert monitor(accept_system_ids=(77,)).feed(command(GCS, 31010), 0.0).action is Action.REFUSE


def test_with_a_signing_key_only_commands_signed_with_it_count() -> None:
    m = monitor(signing_key=KEY.hex())
    assert m.feed(command(Sender(255, 190, KEY), 31010), 0.0).action is Action.FAILSAFE
    assert m.feed(command(Sender(255, 190).verify_with(KEY), 31010), 0.0).action is Action.REFUSE  # unsigned
    wrong = Sender(255, 190, bytes(32)).verify_with(KEY)  # signed, with another key
    assert m.feed(command(wrong, 31010), 0.0).action is Action.REFUSE


def test_a_critical_heartbeat_fires_once_after_the_debounce_and_again_only_after_clearing() -> None:
    m = monitor(debounce_samples=2)
    critical = heartbeat(AUTOPILOT, system_status=5)
    fired = [m.feed(critical, t) for t in (0.0, 0.1, 0.2, 0.3)]
    assert [f is not None for f in fired] == [False, True, False, False]
    assert fired[1].kind == "heartbeat" and "CRITICAL" in fired[1].detail
    assert m.feed(heartbeat(AUTOPILOT, system_status=4), 0.4) is None
    assert m.feed(heartbeat(AUTOPILOT, system_status=6), 0.5) is None
    assert "EMERGENCY" in m.feed(heartbeat(AUTOPILOT, system_status=6), 0.6).detail


def test_one_calm_heartbeat_between_critical_ones_resets_the_debounce() -> None:
    m = monitor(debounce_samples=2)
    states = [5, 4, 5, 4, 5]
    assert all(m.feed(heartbeat(AUTOPILOT, system_status=s), i) is None for i, s in enumerate(states))


def test_passive_triggers_come_only_from_the_autopilot() -> None:
    m = monitor(debounce_samples=1)
    assert m.feed(heartbeat(Sender(1, 100), system_status=5), 0.0) is None
    assert m.feed(heartbeat(Sender(255, 190), system_status=5), 0.0) is None


def test_each_passive_trigger_can_be_switched_off() -> None:
    m = monitor(debounce_samples=1, heartbeat_critical=False, battery_critical=False, statustext=False)
    assert m.feed(heartbeat(AUTOPILOT, system_status=5), 0.0) is None
    assert m.feed(battery(3, 50), 0.0) is None
    assert m.feed(text(0, "Crash: Disarming"), 0.0) is None


def battery(charge_state: int, remaining: int):
    return AUTOPILOT("battery_status", id=0, battery_function=0, type=0, temperature=0, voltages=[10000] + [65535] * 9, current_battery=-1,
                     current_consumed=-1, energy_consumed=-1, battery_remaining=remaining, time_remaining=0, charge_state=charge_state)


def text(severity: int, message: str):
    return AUTOPILOT("statustext", severity=severity, text=message.encode(), id=0, chunk_seq=0)


@pytest.mark.parametrize("state, fires", [(1, False), (2, False), (3, True), (4, True)])
def test_a_critical_battery_fires_after_the_debounce(state: int, fires: bool) -> None:
    m = monitor(debounce_samples=2)
    assert m.feed(battery(state, 50), 0.0) is None
    assert (m.feed(battery(state, 50), 0.5) is not None) is fires


def test_a_remaining_charge_threshold_fires_when_set() -> None:
    assert monitor(debounce_samples=1).feed(battery(1, 12), 0.0) is None  # 0 disables the threshold
    trigger = monitor(debounce_samples=1, battery_remaining_pct=15).feed(battery(1, 12), 0.0)
    assert trigger.kind == "battery" and "12%" in trigger.detail
    assert monitor(debounce_samples=1, battery_remaining_pct=15).feed(battery(1, -1), 0.0) is None  # -1: unknown


@pytest.mark.parametrize("severity, fires", [(0, True), (1, True), (2, True), (3, False), (4, False)])
def test_statustext_of_critical_severity_or_worse_fires_at_once(severity: int, fires: bool) -> None:
    assert (monitor().feed(text(severity, "EKF variance"), 0.0) is not None) is fires


def test_a_statustext_regex_narrows_which_texts_fire() -> None:
    m = monitor(statustext_regex=r"^Crash|EKF")
    assert m.feed(text(2, "PreArm: Gyros inconsistent"), 0.0) is None
    assert "EKF variance" in m.feed(text(2, "EKF variance"), 0.0).detail


def test_entering_land_or_rtl_fires_when_asked_for() -> None:
    assert monitor().feed(heartbeat(AUTOPILOT, custom_mode=0x05040000), 0.0) is None  # off by default
    m = monitor(land_or_rtl=True)
    assert m.feed(heartbeat(AUTOPILOT, custom_mode=0x03040000), 0.0) is None
    rtl = m.feed(heartbeat(AUTOPILOT, custom_mode=0x05040000), 0.1)
    assert rtl.kind == "mode" and "AUTO.RTL" in rtl.detail
    assert m.feed(heartbeat(AUTOPILOT, custom_mode=0x05040000), 0.2) is None  # once, on entering
    ardupilot = Sender(1, 1)
    assert "LAND" in monitor(land_or_rtl=True).feed(heartbeat(ardupilot, autopilot=3, custom_mode=9), 0.0).detail
