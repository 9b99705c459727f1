"""The flight recorder (`daemon/recorder.py`): what reaches the flight log and when, and the
landing record each emergency leaves, written into a real log folder over the built-in scene.

Pinned because the flight log is what an incident is investigated from, and its size is what a
companion's card can hold: in STANDBY only the decisions that did something and 1 Hz telemetry,
in an emergency every step; and because an emergency must end in exactly one landing record
that says what triggered it and how it ended. A log folder that cannot be written is an error
at start that names the setting, before anything flies."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from riskland.camera.scene_source import SceneSource, open_scene
from riskland.config import Config, LogConfig
from riskland.control.lander import Command, Event, LanderDecision, State
from riskland.daemon.recorder import FlightRecorder, open_flight_logs
from riskland.errors import RisklandError
from riskland.geometry import CameraModel
from riskland.telemetry import Telemetry
from riskland.vehicle.triggers import Action, Trigger
from fake_clock import Clock

WALL = 1_700_000_000.0
TRIGGER = Trigger(10.0, Action.FAILSAFE, "battery", (1, 1), "charge_state CRITICAL")


@pytest.fixture(scope="module")
def source() -> SceneSource:
    config = Config()
    return SceneSource(open_scene(config.camera), CameraModel.from_config(config.camera), config.camera.origin_ne_m, 0.0)


def recorder(tmp_path: Path, source: SceneSource) -> FlightRecorder:
    config = Config(log=LogConfig(dir=str(tmp_path / "logs")))
    camera = CameraModel.from_config(config.camera)
    return FlightRecorder(config, camera, open_flight_logs(config, lambda: WALL), source, "oracle", Clock(10.0), lambda: WALL)


def decision(t: float, state: State = State.STANDBY, event: Event | None = None) -> LanderDecision:
    return LanderDecision(t, state, event, Command.NONE, None, None, None, None)


def telemetry(t: float, north_m: float = 0.0, landed: bool = False) -> Telemetry:
    return Telemetry(north_m, 0.0, -0.0 if landed else -30.0, t=t, landed=landed)


def log_records(r: FlightRecorder) -> list[dict]:
    return [json.loads(line) for line in r.logs.current.path.read_text().splitlines()]


def landing_records(r: FlightRecorder) -> list[Path]:
    return sorted(r.log_dir.glob("landing-*.json"))


def test_a_log_folder_that_cannot_be_made_is_an_error_naming_the_setting(tmp_path: Path) -> None:
    (tmp_path / "a-file").write_text("")
    config = Config(log=LogConfig(dir=str(tmp_path / "a-file" / "logs")))
    with pytest.raises(RisklandError, match=r"^log\.dir: .*a-file"):
        open_flight_logs(config, lambda: WALL)


def test_a_missing_log_folder_is_made_with_a_flight_log_in_it(tmp_path: Path) -> None:
    config = Config(log=LogConfig(dir=str(tmp_path / "new" / "logs")))
    logs = open_flight_logs(config, lambda: WALL)
    assert logs.current.path.parent == tmp_path / "new" / "logs" and logs.current.path.name.startswith("flight-")
    logs.close()


def test_standby_logs_only_the_decisions_with_an_event(tmp_path: Path, source: SceneSource) -> None:
    r = recorder(tmp_path, source)
    r.record(decision(10.0), None, 10.0, None, None)
    r.record(decision(10.1, State.TAKEOVER, Event.FAILSAFE), None, 10.1, None, None)
    assert [(x["kind"], x["state"]) for x in log_records(r)] == [("decision", "TAKEOVER")]


def test_an_emergency_logs_every_decision_and_every_telemetry_sample(tmp_path: Path, source: SceneSource) -> None:
    r = recorder(tmp_path, source)
    r.begin(10.0, TRIGGER, "PX4", telemetry(10.0), None)
    for i in range(3):
        t = 10.0 + 0.1 * i
        r.record(decision(t, State.TAKEOVER), telemetry(t), t, t + 0.01, None)
    kinds = [x["kind"] for x in log_records(r)]
    assert kinds == ["decision", "telemetry"] * 3
    assert [x["sent_t"] for x in log_records(r) if x["kind"] == "decision"] == pytest.approx([10.01, 10.11, 10.21])


def test_standby_logs_telemetry_at_most_once_a_second(tmp_path: Path, source: SceneSource) -> None:
    r = recorder(tmp_path, source)
    for now in (0.0, 0.5, 0.99, 1.0, 1.5, 2.2):
        r.record(decision(now), telemetry(now), now, None, None)
    assert [x["t_now"] for x in log_records(r) if x["kind"] == "telemetry"] == [0.0, 1.0, 2.2]


async def test_an_emergency_leaves_one_landing_record_and_ends(tmp_path: Path, source: SceneSource) -> None:
    r = recorder(tmp_path, source)
    r.begin(10.0, TRIGGER, "ArduPilot", telemetry(10.0), {"frames": 4, "seen_m2": 1.0, "high_m2": 0.0})
    r.observe(decision(10.0, State.TAKEOVER, Event.FAILSAFE), None, None)
    r.note("a line for the record")
    r.finish(final_state="HANDBACK", reason="SIGTERM")
    assert r.episode is None
    [path] = landing_records(r)
    record = json.loads(path.read_text())
    assert record["trigger"] == {"kind": "battery", "source": [1, 1], "detail": "charge_state CRITICAL"}
    assert record["final_state"] == "HANDBACK" and record["reason"] == "SIGTERM"
    assert record["autopilot"] == "ArduPilot" and record["segmenter"] == "oracle" and record["scene"] == source.scene.name
    assert record["steps"] == 1 and record["notes"] == ["a line for the record"] and record["warm_memory"]["frames"] == 4
    landing = [x for x in log_records(r) if x.get("what") == "landing"]
    assert len(landing) == 1 and landing[0]["path"] == str(path)
    r.record(decision(11.0), None, 11.0, None, None)  # STANDBY again: a quiet step is not logged
    assert not any(x["kind"] == "decision" for x in log_records(r))


async def test_a_touchdown_is_judged_against_the_scenes_labels(tmp_path: Path, source: SceneSource) -> None:
    r = recorder(tmp_path, source)
    r.begin(10.0, TRIGGER, "PX4", telemetry(10.0), None)
    r.observe(decision(40.0, State.LANDED, Event.TOUCHED_DOWN), telemetry(40.0, north_m=1.0, landed=True), None)
    r.finish()
    record = json.loads(landing_records(r)[0].read_text())
    assert record["landed"] and record["final_state"] == "LANDED" and record["touchdown_xy_m"] == [1.0, 0.0]
    assert record["success"] in (True, False) and record["touchdown_level"] is not None  # judged, not None


async def test_finish_without_an_emergency_writes_nothing(tmp_path: Path, source: SceneSource) -> None:
    r = recorder(tmp_path, source)
    r.finish(final_state="HANDBACK", reason="SIGTERM")
    assert landing_records(r) == [] and log_records(r) == []


def test_a_vehicle_outside_the_scene_is_noted_at_the_trigger(tmp_path: Path, source: SceneSource) -> None:
    r = recorder(tmp_path, source)
    half_ns = source.scene.extent_m[0] / 2
    r.begin(10.0, TRIGGER, "PX4", telemetry(10.0, north_m=half_ns + 50.0), None)
    assert r.episode is not None and any("outside the camera's scene" in note for note in r.episode.notes)
    inside = recorder(tmp_path / "inside", source)
    inside.begin(10.0, TRIGGER, "PX4", telemetry(10.0), None)
    assert inside.episode is not None and inside.episode.notes == []


def test_with_odometry_what_the_position_rests_on_is_logged_beside_the_telemetry(tmp_path: Path, source: SceneSource) -> None:
    """How far vision drifted from the GPS before an emergency, and what it read after the loss:
    what a user checks to trust it over this ground. An unreadable step's σ is null, not Infinity."""
    from riskland.perception.visual_odometry import OdometryStep
    from riskland.perception.visual_position import PositionState

    r = recorder(tmp_path, source)
    blind = OdometryStep(0.0, 1.0, 2.0, (0.0, 0.0), float("inf"), 3, 0, False, "3 corners tracked", 0.8)
    for now, position in ((0.0, PositionState("gps", 0.0, 0.42, None)), (0.5, PositionState("gps", 0.0, 0.5, None)), (1.0, PositionState("coast", 4.0, None, blind))):
        r.record(decision(now), telemetry(now), now, None, None, position)
    logged = [x for x in log_records(r) if x["kind"] == "position"]
    assert [x["t_now"] for x in logged] == [0.0, 1.0]  # at the telemetry's 1 Hz in STANDBY
    assert logged[0]["source"] == "gps" and logged[0]["drift_m"] == 0.42 and logged[0]["odometry"] is None
    assert logged[1]["odometry"] == {"north_m": 1.0, "east_m": 2.0, "ok": False, "reason": "3 corners tracked", "inliers": 0, "sigma_m": None, "height_bias_m": 0.8}
    r.logs.current.sync()
    assert "Infinity" not in r.logs.current.path.read_text()
