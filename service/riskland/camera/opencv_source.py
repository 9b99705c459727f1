"""Real frame sources through OpenCV: a V4L2 device, a video file, an RTSP stream, or a
GStreamer pipeline (PX4 Gazebo's camera, for one, streams H.264 over UDP 5600).

A reader thread keeps only the newest frame and stamps it with the time it was grabbed, so the
daemon pairs it with the pose of that moment and never works on a backlog. A file plays at its
own frame rate. A source that gives no frame at start is an error that names it; one that stops
later simply stops, and the lander's frame timeout decides what follows.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from riskland.config import CameraConfig
from riskland.camera_view import CameraView
from riskland.errors import RisklandError
from riskland.geometry import Pose


class CameraError(RisklandError):
    """A camera source cannot be opened, or gives frames riskland cannot use."""


@dataclass(frozen=True)
class Frame:
    t: float  # when it was grabbed, on the daemon's clock
    image: np.ndarray  # BGR, at the camera model's size


def _capture(config: CameraConfig) -> cv2.VideoCapture:
    uri = config.uri
    if config.source == "gstreamer" and "GStreamer:                   YES" not in cv2.getBuildInformation():
        raise CameraError("camera.source 'gstreamer': this OpenCV build has no GStreamer (see cv2.getBuildInformation()); use one that has")
    if config.source == "file" and not Path(uri).is_file():
        raise CameraError(f"camera.uri: no such video file {uri!r}")
    if config.source == "device":
        return cv2.VideoCapture(int(uri) if uri.isdigit() else uri, cv2.CAP_V4L2)
    backend = {"file": cv2.CAP_ANY, "rtsp": cv2.CAP_FFMPEG, "gstreamer": cv2.CAP_GSTREAMER}[config.source]
    return cv2.VideoCapture(uri, backend)


class OpenCVSource:
    def __init__(self, config: CameraConfig, size: tuple[int, int], clock: Callable[[], float] = time.monotonic) -> None:
        self.config = config
        self.size = size  # (width, height) of the camera model
        self._clock = clock
        self._lock = threading.Lock()
        self._latest: Frame | None = None
        self._served_t = -1.0
        self._stop = threading.Event()
        self.ended = False
        self._capture = _capture(config)
        if not self._capture.isOpened():
            raise CameraError(f"camera.uri: cannot open {config.uri!r} as a {config.source} source")
        ok, image = self._capture.read()
        if not ok:
            raise CameraError(f"camera.uri: {config.uri!r} opened but gave no frame")
        self._check_shape(image)
        fps = self._capture.get(cv2.CAP_PROP_FPS) if config.source == "file" else 0.0
        self._period = 1.0 / fps if fps and fps > 0 else 0.0
        self._store(image)
        self.started_t = self._latest.t  # type: ignore[union-attr]
        self._thread = threading.Thread(target=self._read, name="riskland-camera", daemon=True)
        self._thread.start()

    def _check_shape(self, image: np.ndarray) -> None:
        h, w = image.shape[:2]
        width, height = self.size
        if abs(w / h - width / height) > 0.01 * width / height:
            raise CameraError(f"camera.width_px/height_px: the model is {width}×{height}, but {self.config.uri!r} gives {w}×{h} frames, another shape")

    def _store(self, image: np.ndarray) -> None:
        if image.shape[1::-1] != self.size:
            image = cv2.resize(image, self.size, interpolation=cv2.INTER_AREA)
        frame = Frame(self._clock(), image)
        with self._lock:
            self._latest = frame

    def _read(self) -> None:
        start, n = self._clock(), 1
        while not self._stop.is_set():
            if self._period:  # a file plays at its own rate, not as fast as it decodes
                delay = start + n * self._period - self._clock()
                if delay > 0 and self._stop.wait(delay):
                    return
            ok, image = self._capture.read()
            if not ok and self.config.loop and self.config.source == "file":
                self._capture.set(cv2.CAP_PROP_POS_FRAMES, 0)
                ok, image = self._capture.read()
            if not ok:
                self.ended = True
                return
            self._store(image)
            n += 1

    def latest(self) -> Frame | None:
        with self._lock:
            return self._latest

    def grab(self, now: float, pose_at: Callable[[float], Pose | None]) -> CameraView | None:
        """The newest frame not yet handed out, with the pose at its capture time."""
        frame = self.latest()
        if frame is None or frame.t <= self._served_t:
            return None
        pose = pose_at(frame.t)
        if pose is None:
            return None
        self._served_t = frame.t
        return CameraView(frame.image, None, pose, frame.t)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._capture.release()
