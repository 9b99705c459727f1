"""The OpenCV frame sources: a video file plays at its own rate, only the newest frame is kept,
and a source that cannot give frames is an error at start that names it."""

from __future__ import annotations

import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from riskland.camera.opencv_source import CameraError, OpenCVSource
from riskland.config import CameraConfig
from riskland.geometry import Pose

POSE = Pose.at(0.0, 0.0, 30.0)


def write_video(path: Path, frames: int, fps: float, size: tuple[int, int] = (320, 180)) -> Path:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, size)
    for i in range(frames):
        writer.write(np.full((size[1], size[0], 3), (i * 10) % 256, np.uint8))
    writer.release()
    return path


def source(uri: Path | str, kind: str = "file", **config: object) -> OpenCVSource:
    return OpenCVSource(CameraConfig(source=kind, uri=str(uri), **config), (640, 360))


def collect(src: OpenCVSource, seconds: float) -> list[float]:
    """The capture times of the frames handed out while polling for `seconds`."""
    times, deadline = [], time.monotonic() + seconds
    while time.monotonic() < deadline:
        view = src.grab(time.monotonic(), lambda t: POSE)
        if view is not None:
            times.append(view.t)
            assert view.image.shape == (360, 640, 3) and view.labels is None and view.pose == POSE
        time.sleep(0.005)
    return times


def test_a_file_plays_at_its_own_frame_rate_then_ends(tmp_path: Path) -> None:
    src = source(write_video(tmp_path / "clip.avi", 12, 10.0))
    try:
        times = collect(src, 2.0)
    finally:
        src.close()
    assert 11 <= len(times) <= 12 and src.ended  # every frame, each handed out once
    assert np.median(np.diff(times)) == pytest.approx(0.1, abs=0.02)
    assert times[-1] - times[0] == pytest.approx(1.1, abs=0.15)


def test_a_looping_file_goes_on_after_its_end(tmp_path: Path) -> None:
    src = source(write_video(tmp_path / "clip.avi", 5, 20.0), loop=True)
    try:
        times = collect(src, 0.8)
    finally:
        src.close()
    assert len(times) >= 12 and not src.ended


def test_no_frame_is_handed_out_without_a_pose_for_its_time(tmp_path: Path) -> None:
    src = source(write_video(tmp_path / "clip.avi", 3, 10.0))
    try:
        assert src.grab(time.monotonic(), lambda t: None) is None
        assert src.grab(time.monotonic(), lambda t: POSE) is not None  # still the newest, now it has a pose
        assert src.grab(time.monotonic(), lambda t: POSE) is None  # not twice
    finally:
        src.close()


@pytest.mark.parametrize(
    "make, kind, words",
    [
        (lambda d: d / "missing.avi", "file", "no such video file"),
        (lambda d: (d / "notes.txt").write_text("not a video") and d / "notes.txt", "file", "notes.txt"),
        (lambda d: "/dev/video97", "device", "cannot open '/dev/video97' as a device source"),
    ],
)
def test_a_dead_source_is_an_error_at_start_naming_it(tmp_path: Path, make, kind: str, words: str) -> None:
    with pytest.raises(CameraError, match=words):
        source(make(tmp_path), kind)


@pytest.mark.skipif("GStreamer:                   YES" in cv2.getBuildInformation(), reason="this OpenCV build has GStreamer")
def test_gstreamer_without_it_in_opencv_says_so() -> None:
    with pytest.raises(CameraError, match="this OpenCV build has no GStreamer"):
        source("videotestsrc ! appsink", "gstreamer")


def test_frames_of_another_shape_than_the_camera_model_are_refused(tmp_path: Path) -> None:
    with pytest.raises(CameraError, match="camera.width_px/height_px: the model is 640×360, but .* gives 320×320"):
        source(write_video(tmp_path / "square.avi", 3, 10.0, (320, 320)))


def test_the_scene_source_renders_the_scene_at_its_own_time_and_stamps_the_daemons() -> None:
    """A frame of the scene source is stamped like a real camera's (the daemon's clock) and
    shows the scene at scene time `now - t0`, seen from the local pose shifted by the origin."""
    from riskland.camera.scene_source import SceneSource
    from riskland.emulation.agents import AgentTracks
    from riskland.emulation.scene import Scene
    from riskland.geometry import CameraModel
    from riskland.perception.classes import Cls

    labels = np.full((400, 400), int(Cls.GRASS), np.uint8)
    frames = np.arange(30)  # the person is there for the first second of scene time
    agents = AgentTracks(frames, np.tile([190, 190, 210, 210], (30, 1)), np.full(30, int(Cls.PERSON)), np.zeros(30), 30.0)
    scene = Scene("lawn", np.zeros((400, 400, 3), np.uint8), 0.1, labels, agents)
    src = SceneSource(scene, CameraModel(), origin_ne_m=(100.0, -50.0), t0=1000.0)
    over = Pose.at(100.0, -50.0, 30.0)  # over the scene's centre, in local NED
    early, late = src.grab(1000.5, lambda t: over), src.grab(1002.0, lambda t: over)
    assert early.t == 1000.5 and early.pose == over
    assert (early.labels == Cls.PERSON).any() and not (late.labels == Cls.PERSON).any()
    assert src.to_scene(100.0, -50.0) == (0.0, 0.0) and src.covers(100.0, -50.0) and not src.covers(0.0, 0.0)


def test_over_sitl_a_frame_is_taken_when_the_truth_was_and_paired_with_the_estimate_of_that_moment() -> None:
    """At "now" the simulator's truth and the autopilot's estimate each stand at their own
    newest sample, stale by different amounts; in a turn that is a degree between the attitude
    a frame is seen from and the one it is paired with. So the frame is taken at the truth's
    newest sample, once, and paired with the estimate interpolated to it."""
    from riskland.camera.scene_source import SceneSource
    from riskland.emulation.synthetic import generate_scene
    from riskland.geometry import CameraModel

    class Truth:
        newest = 1000.40

        def newest_t(self) -> float:
            return self.newest

        def pose_at(self, t: float, fresh_s: float = 0.5) -> Pose | None:
            return Pose.at(0.0, 0.0, 30.0) if t - self.newest <= fresh_s else None

    asked = []

    def estimate_at(t: float) -> Pose:
        asked.append(t)
        return Pose(0.0, 0.0, -30.0, 0.01 * (t - 1000.0), 0.0, 0.0)  # rolling

    truth = Truth()
    src = SceneSource(generate_scene(0), CameraModel(), origin_ne_m=(0.0, 0.0), t0=1000.0, truth=truth)
    view = src.grab(1000.43, estimate_at)
    assert view.t == 1000.40 and asked == [1000.40] and view.pose == estimate_at(1000.40)
    assert src.grab(1000.46, estimate_at) is None  # no new truth: no new frame
    truth.newest = 1000.45
    assert src.grab(1000.47, estimate_at).t == 1000.45
    truth.newest = 999.0  # the simulator gone quiet: the frame is now's, at the estimate
    assert src.grab(1000.60, estimate_at).t == 1000.60
