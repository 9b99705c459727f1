"""The emergency record behind crash-only resumption (`daemon/emergency_record.py`), and how
the recorder keeps it: written at takeover, refreshed, and gone when the emergency ends on
purpose, so that only a killed process leaves one."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from riskland.camera.scene_source import SceneSource, open_scene
from riskland.config import Config, LogConfig
from riskland.control.lander import Command, Event, LanderDecision, State
from riskland.daemon.emergency_record import RECORD_NAME, EmergencyFile, EmergencyRecord, resume_refusal, state_dir
from riskland.daemon.recorder import FlightRecorder, open_flight_logs
from riskland.geometry import CameraModel
from riskland.vehicle.triggers import Action, Trigger

WALL = 1_700_000_000.0
RECORD = EmergencyRecord({"kind": "command", "source": [255, 190], "detail": "trigger command 31010"}, WALL, WALL + 12.0, "PX4", -1.4, 4242, "landing-x.json")


def test_the_record_reads_back_as_written_and_leaves_no_temporary_file(tmp_path: Path) -> None:
    file = EmergencyFile(tmp_path / "state")
    assert file.open()
    file.write(RECORD)
    assert file.read() == RECORD
    assert sorted(p.name for p in file.folder.iterdir()) == [RECORD_NAME]
    file.write(replace(RECORD, updated_utc=WALL + 13.0))  # over the old one
    assert file.read().updated_utc == WALL + 13.0  # type: ignore[union-attr]
    file.remove()
    assert file.read() is None
    file.remove()  # removing nothing is no error


def test_a_damaged_record_is_removed_and_resumes_nothing(tmp_path: Path) -> None:
    file = EmergencyFile(tmp_path)
    file.path.write_text('{"trigger": {"kind": "command"}, "trig')  # what a crash mid-write cannot leave, but a disk can
    assert file.read() is None and not file.path.exists()
    file.path.write_text(json.dumps({"something": "else"}))
    assert file.read() is None and not file.path.exists()


def test_a_state_folder_that_cannot_be_written_turns_resumption_off(tmp_path: Path) -> None:
    (tmp_path / "a-file").write_text("")
    assert not EmergencyFile(tmp_path / "a-file" / "state").open()


def test_systemds_state_directory_wins_then_the_key_then_the_log_folder() -> None:
    config = Config(log=LogConfig(dir="/srv/logs"))
    assert state_dir(config, {"STATE_DIRECTORY": "/var/lib/riskland"}) == Path("/var/lib/riskland")
    assert state_dir(config, {"STATE_DIRECTORY": "/var/lib/a:/var/lib/b"}) == Path("/var/lib/a")
    keyed = replace(config, service=replace(config.service, state_dir="/data/riskland"))
    assert state_dir(keyed, {}) == Path("/data/riskland")
    assert state_dir(config, {}) == Path("/srv/logs/state")


@given(age=st.floats(-100.0, 1000.0), refusal=st.sampled_from([None, "the vehicle is on the ground"]))
def test_only_a_fresh_record_over_a_takeable_vehicle_is_resumed(age: float, refusal: str | None) -> None:
    why = resume_refusal(RECORD, RECORD.updated_utc + age, 120.0, refusal)
    if -5.0 <= age <= 120.0:
        assert why == refusal
    else:
        assert why is not None and ("old" in why or "future" in why)


# -- the recorder keeps it --------------------------------------------------------------------
@pytest.fixture(scope="module")
def source() -> SceneSource:
    config = Config()
    return SceneSource(open_scene(config.camera), CameraModel.from_config(config.camera), config.camera.origin_ne_m, 0.0)


def recorder(tmp_path: Path, source: SceneSource, **service: object) -> FlightRecorder:
    config = Config(log=LogConfig(dir=str(tmp_path / "logs")))
    config = replace(config, service=replace(config.service, **service))
    return FlightRecorder(config, CameraModel.from_config(config.camera), open_flight_logs(config, lambda: WALL), source, "oracle", lambda: 10.0, lambda: WALL)


TRIGGER = Trigger(10.0, Action.FAILSAFE, "battery", (1, 1), "charge_state CRITICAL")


def end(t: float, state: State, event: Event) -> LanderDecision:
    return LanderDecision(t, state, event, Command.NONE, None, None, None, None)


@pytest.mark.parametrize("state, event", [(State.LANDED, Event.TOUCHED_DOWN), (State.HANDBACK, Event.CANCEL), (State.ABORT, Event.FRAME_TIMEOUT)])
def test_a_takeover_writes_the_record_and_its_end_removes_it(tmp_path: Path, source: SceneSource, state: State, event: Event) -> None:
    r = recorder(tmp_path, source)
    r.begin(10.0, TRIGGER, "ArduPilot", None, None, home_down_m=-0.3)
    record = r.emergency_file.read()
    assert record is not None and record.trigger["kind"] == "battery" and record.trigger_utc == WALL and record.home_down_m == -0.3
    assert record.landing_record.startswith("landing-") and record.pid > 0
    r.observe(end(20.0, state, event), None, None)
    r.finish()
    assert r.emergency_file.read() is None
    r.close()


def test_a_stop_in_an_emergency_removes_it_too(tmp_path: Path, source: SceneSource) -> None:
    r = recorder(tmp_path, source)
    r.begin(10.0, TRIGGER, "PX4", None, None)
    r.finish(final_state="HANDBACK", reason="SIGTERM")
    assert not r.emergency_file.path.exists()
    r.close()


def test_a_resumed_emergency_keeps_the_first_trigger_and_its_record_says_it_resumed(tmp_path: Path, source: SceneSource) -> None:
    r = recorder(tmp_path, source)
    r.resumed_from = {"trigger": RECORD.trigger, "trigger_utc": RECORD.trigger_utc, "gap_s": 2.4, "pid": 4242, "landing_record": "landing-x.json"}
    resume = Trigger(10.0, Action.FAILSAFE, "resume", (1, 191), "resuming the command emergency that process 4242 left 2.4 s ago")
    r.begin(10.0, resume, "PX4", None, None)
    record = r.emergency_file.read()
    assert record is not None and record.trigger == RECORD.trigger and record.trigger_utc == RECORD.trigger_utc  # a second crash resumes the first emergency
    r.observe(end(20.0, State.LANDED, Event.TOUCHED_DOWN), None, None)
    r.finish()
    [landing] = sorted(r.log_dir.glob("landing-*.json"))
    summary = json.loads(landing.read_text())
    assert summary["resumed_from"]["gap_s"] == 2.4 and summary["trigger"]["kind"] == "resume" and r.resumed_from is None
    r.close()


def test_resumption_off_writes_no_record(tmp_path: Path, source: SceneSource) -> None:
    r = recorder(tmp_path, source, resume_within_s=0.0)
    r.begin(10.0, TRIGGER, "PX4", None, None)
    assert not r.emergency_file.path.exists()
    r.finish()
    r.close()
