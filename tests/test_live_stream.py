"""The live view for the ground station (`gcs.video_url`): the annotated camera view as H.264
over RTP on UDP, decoded on loopback by FFmpeg from the SDP that QGroundControl assumes (no SDP
comes from riskland), and checked against the overlay it should show."""

from __future__ import annotations

import dataclasses
import subprocess
import time
from pathlib import Path

import imageio_ffmpeg
import numpy as np
import pytest

from riskland.bench.e2e import free_udp_port
from riskland.config import Config
from riskland.control.lander import Command, LanderDecision, State
from riskland.emulation.label_segmenter import LabelSegmenter
from riskland.emulation.scene_camera import SceneCamera
from riskland.emulation.synthetic import generate_scene
from riskland.geometry import CameraModel, Pose
from riskland.records.overlay import STRIP_PX, annotate
from riskland.records.video import LiveStream, frame_size, pad_to_16, receiver_sdp
from riskland.risk.pipeline import FrameAssessment, Spot

CAMERA = CameraModel()
W, H = frame_size(CAMERA)


class Receiver:
    """FFmpeg decoding the stream on a loopback port into BGR frames, as a ground station would."""

    def __init__(self, folder: Path, port: int, frames: int) -> None:
        sdp = folder / "riskland.sdp"
        sdp.write_text(receiver_sdp("127.0.0.1", port))
        command = [imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-loglevel", "error", "-protocol_whitelist", "file,udp,rtp",
                   "-i", str(sdp), "-frames:v", str(frames), "-f", "rawvideo", "-pix_fmt", "bgr24", "-"]
        self.proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE)

    def frames(self, timeout_s: float) -> np.ndarray:
        try:
            out, _ = self.proc.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            out, _ = self.proc.communicate()
        return np.frombuffer(out[: len(out) // (W * H * 3) * W * H * 3], np.uint8).reshape(-1, H, W, 3)


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = np.mean((a.astype(float) - b.astype(float)) ** 2)
    return float(10 * np.log10(255**2 / max(mse, 1e-9)))


def view() -> tuple[np.ndarray, np.ndarray, LanderDecision, Pose]:
    """A frame 30 m over the built-in scene, its true risk, and a decision with a spot in it."""
    pose = Pose.at(0.0, 0.0, 30.0)
    rendered = SceneCamera(generate_scene(0), CAMERA).render(pose, 0.0)
    risk = LabelSegmenter().risk(rendered)
    spot = Spot(420.0, 120.0, 5.0, 8.0, 1.0, 0.0)
    assessment = FrameAssessment(0.0, True, spot=spot, mean_px=(400.0, 130.0), consistency=3)
    decision = LanderDecision(12.0, State.SEARCH, None, Command.NONE, None, (5.0, 8.0), 30.0, assessment)
    return rendered.image, risk, decision, pose


def test_the_stream_decodes_on_loopback_and_shows_the_overlay(tmp_path: Path) -> None:
    port = free_udp_port()
    receiver = Receiver(tmp_path, port, frames=5)
    time.sleep(0.5)  # bound before the first keyframe goes out
    image, risk, decision, pose = view()
    stream = LiveStream(f"udp://127.0.0.1:{port}", CAMERA, 1.5, fps=10.0, kbps=2000)
    deadline = time.monotonic() + 15
    while receiver.proc.poll() is None and time.monotonic() < deadline:
        stream.offer(image, risk, decision, pose, 12.0, time.monotonic())
        time.sleep(0.02)
    stream.close()
    frames = receiver.frames(5.0)
    assert len(frames) == 5, f"{len(frames)} frames decoded"
    annotated = pad_to_16(annotate(image, risk, decision, CAMERA, pose, 1.5, 12.0))
    plain = pad_to_16(np.vstack([image, np.zeros((STRIP_PX, image.shape[1], 3), np.uint8)]))
    last = frames[-1]
    assert psnr(last, annotated) > 30, psnr(last, annotated)  # H.264 at 2 Mbit/s keeps the picture
    assert psnr(last, annotated) > psnr(last, plain) + 5  # …and it is the annotated one: tint, spots, strip
    strip = last[CAMERA.height_px : CAMERA.height_px + STRIP_PX]
    assert (strip.max(axis=2) > 200).mean() > 0.01  # the status line's text


def test_offers_faster_than_the_rate_are_not_taken(tmp_path: Path) -> None:
    image, risk, decision, pose = view()
    stream = LiveStream(f"udp://127.0.0.1:{free_udp_port()}", CAMERA, 1.5, fps=4.0, kbps=500)
    taken = [stream.offer(image, risk, decision, pose, 0.0, k * 0.125) for k in range(16)]  # 8 Hz offered, times exact in binary
    stream.close()
    assert taken == [True, False] * 8


@pytest.mark.parametrize("url", ["rtp://127.0.0.1:5600", "udp://127.0.0.1", "127.0.0.1:5600"])
def test_a_video_url_that_is_not_udp_host_port_is_a_named_error(url: str) -> None:
    from riskland.config import config_from_dict
    from riskland.errors import ConfigError

    with pytest.raises(ConfigError, match="gcs.video_url"):
        config_from_dict({"gcs": {"video_url": url}})


def test_the_daemon_streams_what_it_sees_during_a_landing(tmp_path: Path) -> None:
    """The real daemon with `gcs.video_url` on loopback lands the test vehicle; the decoded
    stream shows the vehicle's view with the status strip, in STANDBY's warm frames and after."""
    from inprocess import land_once

    port = free_udp_port()
    receiver = Receiver(tmp_path, port, frames=40)
    config = Config()
    config = dataclasses.replace(config, gcs=dataclasses.replace(config.gcs, video_url=f"udp://127.0.0.1:{port}"))
    landing, _ = land_once(tmp_path / "logs", config)
    frames = receiver.frames(5.0)
    assert landing["landed"] and landing["success"], landing
    assert len(frames) == 40, f"{len(frames)} frames decoded"
    strips = frames[:, CAMERA.height_px : CAMERA.height_px + STRIP_PX]
    assert ((strips.max(axis=3) > 200).mean(axis=(1, 2)) > 0.005).all()  # every frame has its status line
    assert (frames[:, : CAMERA.height_px].std(axis=(1, 2, 3)) > 10).all()  # and a picture above it
