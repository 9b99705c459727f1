"""The landing record an emergency leaves, from the lander's decisions."""

from __future__ import annotations

import json

from riskland.control.lander import Command, Event, LanderDecision, State
from riskland.emulation.truth import TouchdownTruth
from riskland.daemon.episode import Episode
from riskland.telemetry import Telemetry

DEMO_SUMMARY_KEYS = {"landed", "touchdown_xy_m", "time_s", "frames", "success", "nearest_hazard_m", "touchdown_level", "final_state", "wall_s", "steps"}


def decision(t: float, state: State, event: Event | None = None, reason: str = "") -> LanderDecision:
    return LanderDecision(t, state, event, Command.NONE, None, None, None, None, reason=reason)


def episode() -> Episode:
    return Episode(10.0, {"kind": "command", "source": [255, 190], "detail": "trigger command 31010"}, "PX4", Telemetry(1.0, 2.0, -40.0, t=10.0))


def test_a_landing_records_where_when_and_how_fast_the_takeover_was() -> None:
    e = episode()
    e.observe(decision(10.0, State.TAKEOVER, Event.FAILSAFE), None)
    e.observe(decision(10.4, State.SEARCH, Event.OFFBOARD_CONFIRMED), None)
    e.observe(decision(12.0, State.DESCEND, Event.SPOT_CONSISTENT), None)
    assert e.final is None
    e.observe(decision(40.5, State.LANDED, Event.TOUCHED_DOWN, "touched_down"), Telemetry(-3.456, 7.0, 0.0, t=40.5, landed=True))
    assert e.final is not None
    record = e.summary(TouchdownTruth(True, 2.345, 0), judged=True)
    assert DEMO_SUMMARY_KEYS <= record.keys()
    assert record["landed"] and record["success"] is True and record["final_state"] == "LANDED" and record["reason"] == "touched_down"
    assert record["touchdown_xy_m"] == [-3.46, 7.0] and record["nearest_hazard_m"] == 2.35
    assert record["time_s"] == 30.5 and record["takeover_latency_s"] == 0.4 and record["steps"] == 4
    assert record["autopilot"] == "PX4" and record["trigger"]["kind"] == "command"
    assert record["start_m"] == {"north": 1.0, "east": 2.0, "altitude": 40.0}
    json.dumps(record)


def test_a_handback_has_not_landed_and_fails_where_there_are_labels_to_judge_by() -> None:
    e = episode()
    e.observe(decision(10.0, State.TAKEOVER, Event.FAILSAFE), None)
    e.observe(decision(11.0, State.HANDBACK, Event.CANCEL, "operator_cancel"), None)
    record = e.summary(None, judged=True)
    assert not record["landed"] and record["success"] is False and record["touchdown_xy_m"] is None and record["time_s"] is None
    assert record["takeover_latency_s"] is None and record["final_state"] == "HANDBACK"
    assert e.summary(None, judged=False)["success"] is None
