"""`riskland replay`: a flight log of the daemon becomes the annotated video the live run wrote
(`log.video`), frame for frame; and a file that is no flight log is a clear error."""

from __future__ import annotations

import dataclasses
import gc
import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from riskland.config import Config
from riskland.errors import RisklandError
from riskland.records.replay import replay


def frames(path: Path) -> list[np.ndarray]:
    capture = cv2.VideoCapture(str(path))
    out = []
    while True:
        ok, frame = capture.read()
        if not ok:
            break
        out.append(frame)
    capture.release()
    return out


def test_the_replayed_video_is_the_live_one(tmp_path: Path) -> None:
    from inprocess import land_once

    config = Config()
    config = dataclasses.replace(config, log=dataclasses.replace(config.log, video=True))
    gc.collect()  # what earlier tests left for the collector is no heap the daemon will hold
    heap = len(gc.get_objects())

    async def frozen(daemon: object) -> int:
        return gc.get_freeze_count()

    landing, frozen_objects = land_once(tmp_path / "logs", config, after=frozen)
    assert landing["landed"] and landing["video"]["dropped_frames"] == 0, landing
    # The heap at startup (here the test runner's too) is out of the collector's sight: a full
    # collection during a landing, over all of it, stalled the control loop past the watchdog.
    assert frozen_objects >= heap, (frozen_objects, heap)
    live = Path(landing["video"]["path"])
    (flight_log,) = (tmp_path / "logs").glob("flight-*.jsonl")
    out = subprocess.run([sys.executable, "-m", "riskland.cli", "replay", str(flight_log), "--out", str(tmp_path / "replay")], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    replayed = tmp_path / "replay" / live.name
    assert f"wrote {replayed}" in out.stdout
    live_frames, replayed_frames = frames(live), frames(replayed)
    decisions = [json.loads(line) for line in flight_log.read_text().splitlines() if '"kind":"decision"' in line]
    assert len(live_frames) == sum(d["frame"] is not None for d in decisions) > 100
    assert len(replayed_frames) == len(live_frames)
    # The same pixels went into the same encoder: the files decode alike (H.264 is lossy, but
    # deterministic for equal input).
    worst = max(float(np.abs(a.astype(int) - b.astype(int)).mean()) for a, b in zip(live_frames, replayed_frames))
    assert worst < 0.5, worst


def test_a_file_that_is_not_a_flight_log_is_an_error_naming_it(tmp_path: Path) -> None:
    path = tmp_path / "notes.jsonl"
    path.write_text("not json\n")
    with pytest.raises(RisklandError, match=r"notes.jsonl:1: not a riskland flight-log record"):
        replay(path, tmp_path / "out")
    path.write_text('{"kind": "telemetry", "t": 1.0}\n')
    with pytest.raises(RisklandError, match="no configuration or ready event"):
        replay(path, tmp_path / "out")


def test_a_log_without_an_emergency_has_nothing_to_replay(tmp_path: Path) -> None:
    from riskland.config import redacted

    path = tmp_path / "flight.jsonl"
    events = [{"kind": "event", "t": 0.0, "what": "config", "config": redacted(Config())}, {"kind": "event", "t": 0.1, "what": "ready", "camera": "scene", "scene_t0": 0.0}]
    path.write_text("".join(json.dumps(e) + "\n" for e in events))
    with pytest.raises(RisklandError, match="no emergency in this log"):
        replay(path, tmp_path / "out")
    assert not (tmp_path / "out").exists()
