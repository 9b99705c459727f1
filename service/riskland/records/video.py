"""Annotated landing videos: H.264 files that browsers play, written by `riskland demo`, by the
daemon during an emergency (`log.video`) and by `riskland replay`, and the live stream to the
ground station (`gcs.video_url`), all through `annotate`, so a replayed flight gives the frames
the live one did."""

from __future__ import annotations

import logging
import math
import queue
import threading
from pathlib import Path

import cv2
import imageio_ffmpeg
import numpy as np

from riskland.control.lander import LanderDecision
from riskland.geometry import CameraModel, Pose
from riskland.records.overlay import STRIP_PX, annotate

log = logging.getLogger("riskland")


# H.264 in yuv420p with the moov atom first: what browsers and READMEs play.
FILE_PARAMS = ("-preset", "veryfast", "-crf", "23", "-movflags", "+faststart")


def rtp_params(fps: float, kbps: int, sdp: Path | None = None) -> tuple[str, ...]:
    """H.264 over RTP for a ground station that joins at any time: a keyframe every second with
    the parameter sets in it (QGroundControl reads no SDP), a capped bit rate, and no lookahead."""
    keyint = str(max(1, round(fps)))
    params = ("-preset", "ultrafast", "-tune", "zerolatency", "-b:v", f"{kbps}k", "-maxrate", f"{kbps}k", "-bufsize", f"{2 * kbps}k",
              "-g", keyint, "-x264-params", "repeat-headers=1", "-f", "rtp")
    return params + (("-sdp_file", str(sdp)) if sdp is not None else ())


def receiver_sdp(host: str, port: int) -> str:
    """The SDP a player needs for the live stream (`ffplay -protocol_whitelist file,udp,rtp -i
    riskland.sdp`): what QGroundControl assumes for "UDP h.264 Video Stream" without one."""
    return "\n".join(["v=0", f"o=- 0 0 IN IP4 {host}", "s=riskland", f"c=IN IP4 {host}", "t=0 0", f"m=video {port} RTP/AVP 96",
                      "a=rtpmap:96 H264/90000", "a=fmtp:96 packetization-mode=1", ""])


class VideoWriter:
    """H.264 through the FFmpeg that imageio-ffmpeg ships (OpenCV's bundled FFmpeg writes only
    MPEG-4 Part 2): to a file, or with `rtp_params` to an rtp:// URL."""

    def __init__(self, target: Path | str, size: tuple[int, int], fps: float, output_params: tuple[str, ...] = FILE_PARAMS) -> None:
        if size[0] % 16 or size[1] % 16:
            raise ValueError(f"video frames must be multiples of 16 px, got {size}")
        self._writer = imageio_ffmpeg.write_frames(
            str(target),
            size,
            fps=fps,
            codec="libx264",
            pix_fmt_in="bgr24",
            pix_fmt_out="yuv420p",
            quality=None,
            output_params=list(output_params),
            macro_block_size=16,
            ffmpeg_log_level="error",
        )
        self._writer.send(None)
        self.frames = 0

    def write(self, frame_bgr: np.ndarray) -> None:
        self._writer.send(np.ascontiguousarray(frame_bgr).tobytes())
        self.frames += 1

    def close(self) -> None:
        self._writer.close()


def pad_to_16(frame: np.ndarray) -> np.ndarray:
    h, w = frame.shape[:2]
    return cv2.copyMakeBorder(frame, 0, -h % 16, 0, -w % 16, cv2.BORDER_CONSTANT, value=(0, 0, 0))


def frame_size(camera: CameraModel) -> tuple[int, int]:
    """(width, height) of an annotated frame, padded for H.264."""
    return pad_to_16(np.zeros((camera.height_px + STRIP_PX, camera.width_px, 3), np.uint8)).shape[1::-1]


class LandingVideo:
    """One emergency's annotated video. `add` only queues the frame: drawing and encoding run in
    a thread of their own, so the control loop never waits on them. With `block` False a full
    queue drops the frame (and counts it) rather than hold the caller up."""

    def __init__(self, path: Path | str, camera: CameraModel, tau_m: float, fps: float, block: bool = False, queue_frames: int = 60,
                 output_params: tuple[str, ...] = FILE_PARAMS) -> None:
        self.path = path
        self.dropped = 0
        self._camera, self._tau_m, self._block = camera, tau_m, block
        self._writer = VideoWriter(path, frame_size(camera), fps, output_params)
        self._queue: queue.Queue = queue.Queue(maxsize=queue_frames)
        self._thread = threading.Thread(target=self._run, name="riskland-video", daemon=True)
        self._thread.start()

    def add(self, image: np.ndarray, risk: np.ndarray | None, decision: LanderDecision, pose: Pose, elapsed_s: float) -> None:
        try:
            self._queue.put((image, risk, decision, pose, elapsed_s), block=self._block)
        except queue.Full:
            self.dropped += 1

    def _run(self) -> None:
        failed = False
        while (item := self._queue.get()) is not None:
            if failed:
                continue  # drain, so close() never waits on a full queue
            image, risk, decision, pose, elapsed_s = item
            try:
                self._writer.write(pad_to_16(annotate(image, risk, decision, self._camera, pose, self._tau_m, elapsed_s)))
            except Exception:  # a failing encoder loses the video, never the landing
                log.exception("could not write %s; no more frames go to it", self.path)
                failed = True

    def close(self) -> int:
        """Finish the file; the number of frames written."""
        self._queue.put(None)
        self._thread.join()
        self._writer.close()
        return self._writer.frames


class LiveStream:
    """The annotated camera view for the ground station (`gcs.video_url`): H.264 over RTP on
    UDP, at most `fps` frames a second. Drawing and encoding run in their own thread behind a
    queue of two, so a frame the encoder has no time for is dropped, never waited for. The
    encoder starts with the first frame: a service that segments nothing streams nothing."""

    def __init__(self, url: str, camera: CameraModel, tau_m: float, fps: float, kbps: int, sdp: Path | None = None) -> None:
        self.url, self.period_s = url, 1.0 / fps
        self._open = lambda: LandingVideo("rtp://" + url.removeprefix("udp://"), camera, tau_m, fps, queue_frames=2, output_params=rtp_params(fps, kbps, sdp))
        self._video: LandingVideo | None = None
        self._last_t = -math.inf
        self.offered = 0

    @property
    def dropped(self) -> int:
        return self._video.dropped if self._video is not None else 0

    def offer(self, image: np.ndarray, risk: np.ndarray | None, decision: LanderDecision, pose: Pose, elapsed_s: float, now: float) -> bool:
        """Queue this frame unless one went less than a period ago; whether it was taken."""
        if now - self._last_t < self.period_s:
            return False
        self._last_t = now
        if self._video is None:
            self._video = self._open()
        self.offered += 1
        self._video.add(image, risk, decision, pose, elapsed_s)
        return True

    def close(self) -> int:
        return self._video.close() if self._video is not None else 0
