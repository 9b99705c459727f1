"""The daemon's trigger handling (`daemon/standby.py`): what each trigger makes of riskland's
state, and what its sender is told.

Pinned here because these are the rules a ground station and the autopilot see: a failsafe is
taken only in STANDBY and only while the vehicle may be taken over, a refusal says why in its
COMMAND_ACK (TEMPORARILY_REJECTED, so the sender may try again; DENIED for a sender that does
not count), a cancel counts only while there is something to cancel, and every trigger leaves a
line in the flight log whatever came of it."""

from __future__ import annotations

from dataclasses import replace

import pytest
from pymavlink.dialects.v20 import all as mavlink

from riskland.config import Config
from riskland.control.lander import CONTROLLING, State
from riskland.daemon.standby import TriggerHandler
from riskland.vehicle.triggers import Action, Trigger

GCS = (255, 190)


class Tracker:
    """Only what the handler asks of the telemetry tracker: whether the vehicle may be taken."""

    def __init__(self, refusal: str | None = None) -> None:
        self.refusal = refusal
        self.asked: list[tuple[float, float, float]] = []
        self.position_lost: str | None = None
        self.status = None

    def takeover_refusal(self, now: float, min_altitude_m: float, fresh_s: float) -> str | None:
        self.asked.append((now, min_altitude_m, fresh_s))
        return self.refusal


class Link:
    def __init__(self) -> None:
        self.acks: list[tuple[int, int, tuple[int, int]]] = []

    def send_ack(self, command: int, result: int, target: tuple[int, int]) -> None:
        self.acks.append((command, result, target))


class Setup:
    def __init__(self, state: State = State.STANDBY, refusal: str | None = None, config: Config | None = None) -> None:
        self.state = state
        self.tracker, self.link = Tracker(refusal), Link()
        self.events: list[tuple[str, dict[str, object]]] = []
        self.handler = TriggerHandler(config or Config(), self.tracker, self.link, lambda: self.state, self.event)  # type: ignore[arg-type]

    def event(self, what: str, **fields: object) -> None:
        self.events.append((what, fields))


def failsafe(t: float = 10.0, command: int | None = 31010, detail: str = "trigger command 31010") -> Trigger:
    return Trigger(t, Action.FAILSAFE, "command" if command is not None else "heartbeat", GCS, detail, command)


def cancel(t: float = 11.0) -> Trigger:
    return Trigger(t, Action.CANCEL, "command", GCS, "cancel command 31011", 31011)


def test_a_failsafe_in_standby_with_the_vehicle_takeable_is_held_once_and_accepted() -> None:
    s = Setup()
    trigger = failsafe()
    s.handler.on_trigger(trigger)
    assert s.link.acks == [(31010, mavlink.MAV_RESULT_ACCEPTED, GCS)]
    assert s.handler.take() == (trigger, False)
    assert s.handler.take() == (None, False)  # taken: the next step does not start a second emergency


def test_the_takeover_check_is_asked_at_the_triggers_time_with_the_configured_limits() -> None:
    config = Config()
    config = replace(config, triggers=replace(config.triggers, min_altitude_m=7.5), lander=replace(config.lander, telemetry_timeout_s=0.8))
    s = Setup(config=config)
    s.handler.on_trigger(failsafe(t=42.0))
    assert s.tracker.asked == [(42.0, 7.5, 0.8)]


def test_a_refused_takeover_is_temporarily_rejected_and_nothing_is_held() -> None:
    s = Setup(refusal="the vehicle is not armed")
    s.handler.on_trigger(failsafe())
    assert s.link.acks == [(31010, mavlink.MAV_RESULT_TEMPORARILY_REJECTED, GCS)]
    assert s.handler.take() == (None, False)


def test_a_command_from_a_sender_that_does_not_count_is_denied_and_changes_nothing() -> None:
    s = Setup()  # the vehicle could be taken: only the sender is wrong
    s.handler.on_trigger(Trigger(10.0, Action.REFUSE, "command", (42, 1), "trigger command 31010 from system 42, which is not an accepted sender", 31010))
    assert s.link.acks == [(31010, mavlink.MAV_RESULT_DENIED, (42, 1))]
    assert s.handler.take() == (None, False)
    assert s.tracker.asked == []


@pytest.mark.parametrize("state", [*sorted(CONTROLLING), State.TOUCHDOWN])
def test_a_cancel_counts_in_control_and_in_touchdown(state: State) -> None:
    s = Setup(state)
    s.handler.on_trigger(cancel())
    assert s.handler.take() == (None, True)
    assert s.handler.take() == (None, False)
    assert s.link.acks == [(31011, mavlink.MAV_RESULT_ACCEPTED, GCS)]


@pytest.mark.parametrize("state", [State.STANDBY, State.LANDED, State.HANDBACK, State.ABORT])
def test_a_cancel_with_nothing_to_cancel_does_not_count(state: State) -> None:
    s = Setup(state)
    s.handler.on_trigger(cancel())
    assert s.handler.take() == (None, False)  # else it would cancel the next emergency at its start


def test_a_second_failsafe_while_one_is_pending_does_not_replace_the_first() -> None:
    s = Setup()
    first, second = failsafe(t=10.0), failsafe(t=10.5, detail="the second one")
    s.handler.on_trigger(first)
    s.handler.on_trigger(second)
    assert s.handler.take() == (first, False)


def test_a_failsafe_outside_standby_is_not_held() -> None:
    s = Setup(State.SEARCH)
    s.handler.on_trigger(failsafe())
    assert s.handler.take() == (None, False)
    assert s.tracker.asked == []  # no takeover check: riskland is in control already


def test_a_passive_trigger_is_held_but_gets_no_ack() -> None:
    s = Setup()
    trigger = failsafe(command=None, detail="system_status CRITICAL (mode AUTO.LOITER)")
    s.handler.on_trigger(trigger)
    assert s.link.acks == []
    assert s.handler.take() == (trigger, False)


def test_every_trigger_is_written_as_an_event_with_its_action_kind_and_result() -> None:
    s = Setup(refusal="the vehicle is on the ground")
    s.handler.on_trigger(failsafe())
    s.state = State.DESCEND
    s.handler.on_trigger(cancel())
    s.handler.on_trigger(failsafe(command=None, detail="battery CRITICAL"))
    assert [what for what, _ in s.events] == ["trigger"] * 3
    fields = [f for _, f in s.events]
    assert [(f["action"], f["trigger_kind"], f["state"], f["result"]) for f in fields] == [
        ("failsafe", "command", "STANDBY", mavlink.MAV_RESULT_TEMPORARILY_REJECTED),
        ("cancel", "command", "DESCEND", mavlink.MAV_RESULT_ACCEPTED),
        ("failsafe", "heartbeat", "DESCEND", mavlink.MAV_RESULT_ACCEPTED),
    ]
    assert fields[0]["source"] == list(GCS) and fields[2]["detail"] == "battery CRITICAL"


def test_a_lost_position_estimate_is_a_trigger_once_as_it_sets_in_when_turned_on() -> None:
    from mavlink_messages import Sender, heartbeat
    from riskland.vehicle.telemetry import TelemetryTracker

    autopilot = Sender(1, 1)
    armed = heartbeat(autopilot)  # PX4, armed
    flying = [armed, autopilot("local_position_ned", time_boot_ms=0, x=0.0, y=0.0, z=-40.0, vx=0.0, vy=0.0, vz=0.0),
              autopilot("attitude", time_boot_ms=0, roll=0.0, pitch=0.0, yaw=0.0, rollspeed=0, pitchspeed=0, yawspeed=0)]

    def gps(fix: int):
        return autopilot("gps_raw_int", time_usec=0, fix_type=fix, lat=0, lon=0, alt=0, eph=80, epv=120, vel=0, cog=0, satellites_visible=10)

    for on in (True, False):
        config = replace(Config(), triggers=replace(Config().triggers, position_lost=on))
        link, events = Link(), []
        handler = TriggerHandler(config, TelemetryTracker(1), link, lambda: State.STANDBY, lambda what, **f: events.append(f))  # type: ignore[arg-type]
        for t, msg in enumerate([*flying, gps(3), *flying, gps(0)]):
            handler.on_message(msg, 10.0 + 0.01 * t)
        failsafe, _ = handler.take()
        if not on:
            assert failsafe is None and events == []
            continue
        # Without vision riskland cannot land with the position lost: the trigger is logged, and refused.
        assert failsafe is None
        assert [(e["trigger_kind"], e["detail"], e["result"]) for e in events] == [("position", "GPS fix lost (fix type 0)", mavlink.MAV_RESULT_TEMPORARILY_REJECTED)]
        handler.on_message(gps(0), 10.5)
        handler.on_message(gps(1), 10.6)
        assert len(events) == 1  # still lost: no second trigger
        assert link.acks == []  # a passive trigger has nobody to answer


def test_no_trigger_takes_the_vehicle_while_its_position_is_lost() -> None:
    s = Setup()
    s.tracker.position_lost = "GPS fix lost (fix type 0)"
    s.handler.on_trigger(failsafe())
    assert s.link.acks == [(31010, mavlink.MAV_RESULT_TEMPORARILY_REJECTED, GCS)]
    assert s.handler.take() == (None, False)
    assert "cannot land without one (GPS fix lost" in s.handler.takeover_refusal(10.0)  # a resumption neither
    s.tracker.position_lost = None
    s.handler.on_trigger(failsafe(t=12.0))
    assert s.handler.take()[0] is not None


def test_once_let_go_in_the_air_only_an_operators_command_takes_the_vehicle_again_until_it_lands() -> None:
    """What PX4 did with its GPS cut: a system_status toggling CRITICAL after riskland's abort
    re-took the vehicle every 3 s. Riskland must not fight the autopilot it handed over to."""
    from mavlink_messages import Sender, heartbeat
    from riskland.vehicle.telemetry import TelemetryTracker

    autopilot = Sender(1, 1)
    tracker = TelemetryTracker(1)
    link, events = Link(), []
    handler = TriggerHandler(Config(), tracker, link, lambda: State.STANDBY, lambda what, **f: events.append(f))  # type: ignore[arg-type]
    flying = [autopilot("local_position_ned", time_boot_ms=0, x=0.0, y=0.0, z=-30.0, vx=0.0, vy=0.0, vz=0.0),
              autopilot("attitude", time_boot_ms=0, roll=0.0, pitch=0.0, yaw=0.0, rollspeed=0, pitchspeed=0, yawspeed=0)]

    def feed(t: float, *msgs) -> None:
        for msg in [*flying, *msgs]:
            handler.on_message(msg, t)

    handler.guard.let_go("ABORT on position_lost")
    for t in range(6):  # CRITICAL, ACTIVE, CRITICAL, ...: each set-in is a trigger
        feed(20.0 + t, heartbeat(autopilot, system_status=mavlink.MAV_STATE_CRITICAL), heartbeat(autopilot, system_status=mavlink.MAV_STATE_CRITICAL))
        feed(20.5 + t, heartbeat(autopilot))
    assert handler.take() == (None, False)
    assert len(events) == 6 and all(e["result"] == mavlink.MAV_RESULT_TEMPORARILY_REJECTED for e in events)
    feed(26.0)
    handler.on_trigger(failsafe(t=26.0))  # the operator's own trigger
    assert handler.take()[0] is not None
    feed(30.0, autopilot("extended_sys_state", vtol_state=0, landed_state=mavlink.MAV_LANDED_STATE_ON_GROUND))
    assert handler.guard.released is None  # on the ground: the next flight starts clean
