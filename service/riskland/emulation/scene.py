"""A Scene: nadir aerial ground truth for the emulator (the format DESIGN.md describes).

A scene has a background (an image, or a video played in time), its scale, optional per-pixel
labels, optional heights (2.5D: a uint16 PNG of centimetres above the local ground on the
background's grid) and optional moving agents. Labels are riskland's class ids, or a dataset's own, mapped at
load when `labels_encoding` names the dataset (`ynet` for the Stanford campus maps). The world origin is the centre of the
background, north up and east right, so a scene is a GroundGrid of `metres_per_pixel`.

The scale is either `metres_per_pixel`, or VIVA-SAFELAND's convention: the altitude the video
was shot from (`altitude_m`, or the first `rel_alt` of a DJI `.SRT`) with the camera's HFOV.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from riskland.config import read_toml
from riskland.emulation.agents import AgentBoxes, AgentTracks
from riskland.emulation.ground_detail import CONTRAST
from riskland.errors import RisklandError
from riskland.perception.classes import Cls
from riskland.perception.encodings import ENCODINGS, IGNORE, RISKLAND, ColourEncoding
from riskland.geometry import GroundGrid

DEFAULT_HFOV_DEG = 82.1
_VIDEO_SUFFIXES = {".mp4", ".mov", ".avi", ".mkv", ".m4v", ".webm"}
_MANIFEST_KEYS = {"name", "background", "metres_per_pixel", "altitude_m", "srt", "hfov_deg", "labels", "labels_encoding", "agents", "agents_fps", "heights", "detail_contrast"}
HEIGHT_UNIT_M = 0.01  # a heights PNG holds centimetres


class SceneError(RisklandError):
    """A scene cannot be loaded; the message names the file or key at fault."""


class VideoBackground:
    """Frames of a video by time; reads forward and seeks only when time goes back."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._capture = cv2.VideoCapture(str(path))
        ok, frame = self._capture.read() if self._capture.isOpened() else (False, None)
        if not ok:
            raise SceneError(f"{path}: cannot read video (missing, corrupt or an unknown codec)")
        self.fps = self._capture.get(cv2.CAP_PROP_FPS) or 30.0
        self.first = frame
        self._index, self._frame = 0, frame

    @property
    def shape(self) -> tuple[int, ...]:
        return self.first.shape

    def frame(self, t: float) -> np.ndarray:
        index = max(0, int(t * self.fps))
        if index < self._index:
            self._capture.set(cv2.CAP_PROP_POS_FRAMES, index)
            self._index = index - 1
        while self._index < index:
            ok, frame = self._capture.read()
            if not ok:  # past the end: the last frame stays
                break
            self._index, self._frame = self._index + 1, frame
        return self._frame


@dataclass
class Scene:
    name: str
    background: np.ndarray | VideoBackground
    metres_per_pixel: float
    labels: np.ndarray | None = None
    agents: AgentTracks = field(default_factory=AgentTracks.empty)
    dynamic: bool = True
    heights_m: np.ndarray | None = None  # float32 metres above the local ground; None: flat
    # The ground's texture below the background's resolution, each octave's share of the
    # brightness (emulation/ground_detail.py); 0 for a surface plain at every scale.
    detail_contrast: float = CONTRAST

    def __post_init__(self) -> None:
        if not (math.isfinite(self.metres_per_pixel) and self.metres_per_pixel > 0):
            raise SceneError(f"scene {self.name!r}: metres_per_pixel must be > 0, got {self.metres_per_pixel!r}")
        if self.labels is not None and self.labels.shape != self.shape_px:
            raise SceneError(f"scene {self.name!r}: labels are {self.labels.shape[::-1]} px, background {self.shape_px[::-1]} px")
        if self.heights_m is not None and self.heights_m.shape != self.shape_px:
            raise SceneError(f"scene {self.name!r}: heights are {self.heights_m.shape[::-1]} px, background {self.shape_px[::-1]} px")
        if not 0.0 <= self.detail_contrast <= 0.3:
            raise SceneError(f"scene {self.name!r}: detail_contrast must be within 0..0.3 (a share of the brightness), got {self.detail_contrast!r}")

    def surface_height_m(self, north_m: float, east_m: float) -> float:
        """The height of the surface at a ground point (0 where the scene is flat or ends)."""
        if self.heights_m is None:
            return 0.0
        col, row = np.rint(self.grid.to_cell(np.array([north_m, east_m]))).astype(int)
        h, w = self.shape_px
        return float(self.heights_m[row, col]) if 0 <= row < h and 0 <= col < w else 0.0

    @property
    def shape_px(self) -> tuple[int, int]:
        """(height, width) of the background."""
        return tuple(self.background.shape[:2])  # type: ignore[return-value]

    @property
    def grid(self) -> GroundGrid:
        h, w = self.shape_px
        r = self.metres_per_pixel
        return GroundGrid((h - 1) / 2 * r, -(w - 1) / 2 * r, r)

    @property
    def extent_m(self) -> tuple[float, float]:
        """(north-south, east-west) size of the scene on the ground."""
        h, w = self.shape_px
        return h * self.metres_per_pixel, w * self.metres_per_pixel

    def static(self) -> "Scene":
        """The same scene frozen at t = 0: first frame, agents where they are then."""
        return dataclasses.replace(self, dynamic=False)

    def _time(self, t: float) -> float:
        return t if self.dynamic else 0.0

    def image_at(self, t: float) -> np.ndarray:
        if isinstance(self.background, VideoBackground):
            return self.background.frame(self._time(t))
        return self.background

    def agents_at(self, t: float) -> AgentBoxes:
        return self.agents.at(self._time(t))

    def save(self, folder: str | Path) -> Path:
        """Write an image scene as a folder (background.png, labels.png, agents.txt, scene.toml)."""
        if isinstance(self.background, VideoBackground):
            raise SceneError("only image scenes can be saved; a video scene already lives in files")
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        lines = [f'name = "{self.name}"', 'background = "background.png"', f"metres_per_pixel = {self.metres_per_pixel!r}"]
        cv2.imwrite(str(folder / "background.png"), self.background)
        if self.labels is not None:
            cv2.imwrite(str(folder / "labels.png"), self.labels)
            lines.append('labels = "labels.png"')
        if self.heights_m is not None:
            cv2.imwrite(str(folder / "heights.png"), heights_to_png(self.heights_m))
            lines.append('heights = "heights.png"')
        if len(self.agents):
            self.agents.write_sdd(folder / "agents.txt")
            lines += ['agents = "agents.txt"', f"agents_fps = {self.agents.fps!r}"]
        if self.detail_contrast != CONTRAST:
            lines.append(f"detail_contrast = {self.detail_contrast!r}")
        (folder / "scene.toml").write_text("\n".join(lines) + "\n", encoding="utf-8")
        return folder / "scene.toml"


def heights_to_png(heights_m: np.ndarray) -> np.ndarray:
    """Metres as the manifest's uint16 centimetres (clipped to 0..655.35 m)."""
    return np.clip(np.rint(heights_m / HEIGHT_UNIT_M), 0, 65535).astype(np.uint16)


def read_heights(path: Path, shape_px: tuple[int, int], source: Path | str) -> np.ndarray:
    """A heights PNG as float32 metres; a named error for anything but a single-channel uint16
    image of the background's size."""
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise SceneError(f"{source}: heights: cannot read {path} (not an image, or corrupt)")
    if image.dtype != np.uint16 or image.ndim != 2:
        got = f"{image.dtype}, {1 if image.ndim == 2 else image.shape[2]} channel(s)"
        raise SceneError(f"{source}: heights: {path} must be a single-channel 16-bit PNG of centimetres, got {got}")
    if image.shape != shape_px:
        raise SceneError(f"{source}: heights: {path} is {image.shape[1]}×{image.shape[0]} px, the background {shape_px[1]}×{shape_px[0]} px")
    return image.astype(np.float32) * HEIGHT_UNIT_M


def srt_altitude_m(path: Path) -> float:
    """The first `rel_alt` of a DJI .SRT subtitle file (the drone's height above take-off)."""
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as err:
        raise SceneError(f"{path}: cannot read SRT ({err.strerror})") from None
    match = re.search(r"rel_alt\s*[:=]\s*(-?[0-9.]+)", text)
    if not match:
        raise SceneError(f"{path}: no rel_alt in this SRT file")
    return float(match.group(1))


def metres_per_pixel_from_altitude(altitude_m: float, width_px: int, hfov_deg: float) -> float:
    """VIVA-SAFELAND's scale: a nadir frame `width_px` wide shot at `altitude_m` with `hfov_deg`."""
    return 2.0 * altitude_m * math.tan(math.radians(hfov_deg) / 2.0) / width_px


def _file(base: Path, data: dict[str, Any], key: str, source: Path) -> Path:
    value = data[key]
    if not isinstance(value, str):
        raise SceneError(f"{source}: {key}: expected a file name, got {value!r}")
    path = (base / value).resolve()
    if not path.is_file():
        raise SceneError(f"{source}: {key}: no such file {path}")
    return path


def _number(data: dict[str, Any], key: str, source: Path) -> float:
    value = data[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise SceneError(f"{source}: {key}: must be a number > 0, got {value!r}")
    return float(value)


def _labels(base: Path, data: dict[str, Any], manifest: Path, shape_px: tuple[int, int]) -> np.ndarray:
    """The labels image in riskland's class ids: read as it is, then mapped from the dataset's
    own ids when `labels_encoding` names one. Ground a dataset leaves unlabelled is UNKNOWN."""
    labels_path = _file(base, data, "labels", manifest)
    encoding_name = data.get("labels_encoding", "riskland")
    encoding = ENCODINGS.get(encoding_name) if isinstance(encoding_name, str) else None
    if encoding is None:
        raise SceneError(f"{manifest}: labels_encoding: unknown encoding {encoding_name!r} (known: {', '.join(sorted(ENCODINGS))})")
    colour = isinstance(encoding, ColourEncoding)
    labels = cv2.imread(str(labels_path), cv2.IMREAD_COLOR if colour else cv2.IMREAD_UNCHANGED)
    if labels is None or labels.dtype != np.uint8 or labels.ndim != (3 if colour else 2):
        what = "an 8-bit colour image" if colour else "a single-channel 8-bit image of class ids"
        raise SceneError(f"{manifest}: labels: {labels_path} must be {what} ({encoding.name})")
    if labels.shape[:2] != shape_px:
        raise SceneError(f"{manifest}: labels: {labels_path} is {labels.shape[1]}×{labels.shape[0]} px, the background {shape_px[1]}×{shape_px[0]} px")
    if encoding is RISKLAND:
        return labels
    mapped = encoding.to_internal(labels[..., ::-1] if colour else labels)  # OpenCV reads BGR
    mapped[mapped == IGNORE] = Cls.UNKNOWN
    return mapped


def load_scene(path: str | Path) -> Scene:
    """Load a scene from a TOML manifest, or from a folder holding `scene.toml`."""
    path = Path(path)
    manifest = path / "scene.toml" if path.is_dir() else path
    if not manifest.is_file():
        what = "folder has no scene.toml" if path.is_dir() else "no such scene manifest"
        raise SceneError(f"{path}: {what}")
    data = read_toml(manifest, "scene manifest", SceneError)
    unknown = sorted(set(data) - _MANIFEST_KEYS)
    if unknown:
        raise SceneError(f"{manifest}: {unknown[0]}: unknown key (known: {', '.join(sorted(_MANIFEST_KEYS))})")
    if "background" not in data:
        raise SceneError(f"{manifest}: background: missing (an image or a video)")
    base = manifest.parent
    background_path = _file(base, data, "background", manifest)
    background: np.ndarray | VideoBackground
    if background_path.suffix.lower() in _VIDEO_SUFFIXES:
        background = VideoBackground(background_path)
    else:
        image = cv2.imread(str(background_path), cv2.IMREAD_COLOR)
        if image is None:
            raise SceneError(f"{manifest}: background: cannot read image {background_path}")
        background = image
    width = background.shape[1]

    hfov = _number(data, "hfov_deg", manifest) if "hfov_deg" in data else DEFAULT_HFOV_DEG
    given = [k for k in ("metres_per_pixel", "altitude_m", "srt") if k in data]
    if len(given) != 1:
        problem = "missing" if not given else f"given {len(given)} ways ({', '.join(given)})"
        raise SceneError(f"{manifest}: scale {problem}: give exactly one of metres_per_pixel, altitude_m (with hfov_deg) or srt")
    if given[0] == "metres_per_pixel":
        mpp = _number(data, "metres_per_pixel", manifest)
    elif given[0] == "altitude_m":
        mpp = metres_per_pixel_from_altitude(_number(data, "altitude_m", manifest), width, hfov)
    else:
        mpp = metres_per_pixel_from_altitude(srt_altitude_m(_file(base, data, "srt", manifest)), width, hfov)

    labels = _labels(base, data, manifest, background.shape[:2]) if "labels" in data else None
    if "labels_encoding" in data and labels is None:
        raise SceneError(f"{manifest}: labels_encoding: given without labels")
    heights = read_heights(_file(base, data, "heights", manifest), background.shape[:2], manifest) if "heights" in data else None
    agents = AgentTracks.empty()
    if "agents" in data:
        fps = _number(data, "agents_fps", manifest) if "agents_fps" in data else 30.0
        agents = AgentTracks.read_sdd(_file(base, data, "agents", manifest), fps)
    name = data.get("name", manifest.parent.name if manifest.name == "scene.toml" else manifest.stem)
    detail = _number(data, "detail_contrast", manifest) if "detail_contrast" in data else CONTRAST
    try:
        return Scene(str(name), background, mpp, labels, agents, heights_m=heights, detail_contrast=detail)
    except SceneError as err:
        raise SceneError(f"{manifest}: {err}") from None
