"""The perception worker (`daemon/perception_worker.py`) and the newest-frame slot it fills.

Pinned because the lander trusts what it is handed: a frame must carry the pose and time of
its capture (not of the request), a stale pose must give no frame at all rather than a frame
placed where the vehicle no longer is, and the warm memory may be filled in STANDBY only while
a takeover could actually happen. The slot holds only the newest frame, so the control task
never steps on an old one."""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Iterator
from dataclasses import replace

import numpy as np
import pytest

from riskland.camera_view import CameraView
from riskland.config import Config
from riskland.control.lander import RiskFrame, State
from riskland.daemon.perception_worker import NewestFrame, PerceptionWorker
from riskland.geometry import Pose
from riskland.telemetry import Telemetry

NOW = 100.0
IMAGE = np.full((4, 6, 3), 7, np.uint8)
RISK = np.full((4, 6), 2, np.uint8)


class Triggers:
    def __init__(self) -> None:
        self.failsafe: object | None = None
        self.refusal: str | None = None

    def takeover_refusal(self, now: float) -> str | None:
        return self.refusal


class History:
    def pose_at(self, t: float) -> Pose | None:
        return Pose.at(1.0, 2.0, 30.0)


class Tracker:
    def __init__(self, telemetry: Telemetry | None) -> None:
        self.telemetry = telemetry

    def latest(self) -> Telemetry | None:
        return self.telemetry

    def history(self) -> History:
        return History()


class Source:
    """A camera whose frame was captured a little before it was asked for, at its own pose."""

    def __init__(self, view: CameraView | None) -> None:
        self.view = view
        self.grabs: list[tuple[float, Callable[[float], Pose | None]]] = []

    def grab(self, t: float, pose_at: Callable[[float], Pose | None]) -> CameraView | None:
        self.grabs.append((t, pose_at))
        return self.view


class Segmenter:
    name = "fake"

    def __init__(self) -> None:
        self.seen: list[CameraView] = []

    def risk(self, view: CameraView) -> np.ndarray:
        self.seen.append(view)
        return RISK


VIEW = CameraView(IMAGE, None, Pose.at(3.0, 4.0, 25.0, yaw_rad=0.5), NOW - 0.04)


class Setup:
    def __init__(self, state: State = State.STANDBY, telemetry: Telemetry | None = None, view: CameraView | None = VIEW, warm_rate_hz: float = 2.0) -> None:
        config = Config()
        self.config = replace(config, service=replace(config.service, warm_rate_hz=warm_rate_hz))
        self.state = state
        self.triggers, self.source, self.segmenter, self.frames = Triggers(), Source(view), Segmenter(), NewestFrame()
        self.tracker = Tracker(telemetry if telemetry is not None else Telemetry(0.0, 0.0, -30.0, t=NOW - 0.1))
        self.worker = PerceptionWorker(self.config, self.tracker, self.triggers, self.source, self.segmenter,  # type: ignore[arg-type]
                                       lambda: self.state, self.frames, lambda: NOW)


@pytest.fixture
def setup() -> Iterator[Setup]:
    s = Setup()
    yield s
    s.worker.close()


def seen(tag: float) -> tuple[RiskFrame, np.ndarray]:
    return RiskFrame(tag, RISK, Pose.at(0.0, 0.0, 10.0)), IMAGE


def test_the_slot_wakes_the_control_task_and_gives_the_newest_frame_once() -> None:
    frames = NewestFrame()
    assert not frames.ready.is_set() and frames.take() is None
    frames.put(seen(1.0))
    frames.put(seen(2.0))
    assert frames.ready.is_set()
    taken = frames.take()
    assert taken is not None and taken[0].t == 2.0
    assert frames.take() is None


def test_standby_warms_while_the_vehicle_could_be_taken_over(setup: Setup) -> None:
    assert setup.worker.warm(NOW)


@pytest.mark.parametrize(
    ("warm_rate_hz", "state", "pending", "refusal"),
    [
        (0.0, State.STANDBY, None, None),  # warming off: each emergency starts cold
        (2.0, State.SEARCH, None, None),  # in control it runs at the perception rate, not the warm one
        (2.0, State.LANDED, None, None),
        (2.0, State.STANDBY, object(), None),  # a failsafe is pending: the emergency's frame comes next
        (2.0, State.STANDBY, None, "the vehicle is on the ground"),
    ],
)
def test_standby_does_not_warm_otherwise(warm_rate_hz: float, state: State, pending: object | None, refusal: str | None) -> None:
    s = Setup(state, warm_rate_hz=warm_rate_hz)
    s.triggers.failsafe, s.triggers.refusal = pending, refusal
    try:
        assert not s.worker.warm(NOW)
    finally:
        s.worker.close()


def test_a_frame_carries_the_segmenters_risk_and_the_views_pose_and_time(setup: Setup) -> None:
    history = History()
    result = setup.worker.perceive(NOW, setup.tracker.latest(), history)  # type: ignore[arg-type]
    assert result is not None
    frame, image = result
    assert frame.risk is RISK and image is IMAGE
    assert frame.pose == VIEW.pose and frame.t == VIEW.t  # the capture's, not the request's
    assert setup.segmenter.seen == [VIEW]
    assert setup.source.grabs == [(NOW, history.pose_at)]  # the pose is looked up in the copied history


def test_no_frame_without_telemetry(setup: Setup) -> None:
    assert setup.worker.perceive(NOW, None, History()) is None  # type: ignore[arg-type]
    assert setup.source.grabs == []


def test_no_frame_when_the_telemetry_is_older_than_the_landers_timeout(setup: Setup) -> None:
    timeout = setup.config.lander.telemetry_timeout_s
    stale = Telemetry(0.0, 0.0, -30.0, t=NOW - timeout - 0.1)
    fresh = Telemetry(0.0, 0.0, -30.0, t=NOW - timeout + 0.1)
    assert setup.worker.perceive(NOW, stale, History()) is None  # type: ignore[arg-type]
    assert setup.source.grabs == []
    assert setup.worker.perceive(NOW, fresh, History()) is not None  # type: ignore[arg-type]


def test_no_frame_when_the_source_has_none() -> None:
    s = Setup(view=None)
    try:
        assert s.worker.perceive(NOW, s.tracker.latest(), History()) is None  # type: ignore[arg-type]
        assert s.segmenter.seen == []
    finally:
        s.worker.close()


async def test_in_control_the_worker_delivers_frames_and_stops_on_cancel() -> None:
    s = Setup(State.DESCEND)
    task = asyncio.create_task(s.worker.run())
    try:
        await asyncio.wait_for(s.frames.ready.wait(), 5.0)
        taken = s.frames.take()
        assert taken is not None and taken[0].pose == VIEW.pose
    finally:
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await asyncio.wait_for(task, 5.0)
        s.worker.close()


async def test_in_standby_without_warming_the_worker_grabs_nothing() -> None:
    s = Setup(State.STANDBY, warm_rate_hz=0.0)
    task = asyncio.create_task(s.worker.run())
    await asyncio.sleep(0.2)  # three periods at the perception rate it falls back to
    task.cancel()
    with pytest.raises(asyncio.CancelledError):
        await task
    s.worker.close()
    assert s.source.grabs == [] and not s.frames.ready.is_set()


def test_with_the_height_cue_what_stands_up_in_the_frames_parallax_is_high_risk() -> None:
    from scenes25d import box_scene

    from riskland.config import HeightConfig
    from riskland.emulation.scene_camera import SceneCamera
    from riskland.geometry import CameraModel
    from riskland.perception.classes import Cls

    scene = box_scene(half_ne_m=(4.0, 5.0))
    camera = SceneCamera(scene, CameraModel())
    s = Setup()
    s.config = replace(s.config, height=HeightConfig(enabled=True))
    s.worker.close()
    s.worker = PerceptionWorker(s.config, s.tracker, s.triggers, s.source, s.segmenter, lambda: s.state, s.frames, lambda: NOW)  # type: ignore[arg-type]
    try:
        results = []
        for i, north in enumerate((-1.5, 1.5)):  # 3 m apart, 30 m up: the box's roof stands 5 m
            pose = Pose.at(north, 1.0, 30.0, 0.3)
            view = camera.render(pose, NOW - 1.0 + i * 0.5)
            s.source.view = view
            s.segmenter.risk = lambda v: np.zeros(v.image.shape[:2], np.uint8)  # type: ignore[method-assign]
            results.append(s.worker.perceive(NOW, s.tracker.latest(), History()))  # type: ignore[arg-type]
        first, second = (r[0].risk for r in results)  # type: ignore[index]
        assert (first == 0).all()  # one frame has no parallax: the network's risk stands
        roof = view.labels == Cls.BUILDING
        assert (second[roof] == s.config.risk.high_level).mean() > 0.6
        assert (second[~roof] == 0).mean() > 0.9
    finally:
        s.worker.close()
