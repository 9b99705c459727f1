"""Moving people and vehicles, in the Stanford Drone Dataset annotation format.

One line per box and frame, space separated:
`track_id xmin ymin xmax ymax frame lost occluded generated "label"`, in pixels of the scene's
background, at `fps` frames per second. Boxes marked lost are out of view and are not drawn.
"""

from __future__ import annotations

import shlex
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from riskland.errors import RisklandError
from riskland.perception.classes import Cls

SDD_LABELS: dict[str, Cls] = {
    "Pedestrian": Cls.PERSON,
    "Biker": Cls.BIKE,
    "Skater": Cls.PERSON,
    "Cart": Cls.VEHICLE,
    "Car": Cls.VEHICLE,
    "Bus": Cls.VEHICLE,
}
_LABEL_OF_CLASS = {Cls.PERSON: "Pedestrian", Cls.BIKE: "Biker", Cls.VEHICLE: "Car"}


@dataclass(frozen=True)
class AgentBoxes:
    """The boxes visible at one instant: (n, 4) xmin, ymin, xmax, ymax in scene pixels."""

    boxes: np.ndarray
    classes: np.ndarray  # (n,) Cls ids
    track_ids: np.ndarray  # (n,)


class AgentTracks:
    """All boxes of all tracks, sorted by frame so one instant is a slice."""

    def __init__(self, frames: np.ndarray, boxes: np.ndarray, classes: np.ndarray, track_ids: np.ndarray, fps: float = 30.0) -> None:
        order = np.argsort(frames, kind="stable")
        self.frames = np.asarray(frames, np.int64)[order]
        self.boxes = np.asarray(boxes, np.float64).reshape(-1, 4)[order]
        self.classes = np.asarray(classes, np.uint8)[order]
        self.track_ids = np.asarray(track_ids, np.int64)[order]
        self.fps = fps

    def __len__(self) -> int:
        return len(self.frames)

    @property
    def first_frame(self) -> int:
        return int(self.frames[0]) if len(self) else 0

    def frame_at(self, t: float) -> int:
        """The annotation frame shown at scene time t (t = 0 is the first annotated frame)."""
        return self.first_frame + int(round(t * self.fps))

    def at_frame(self, frame: int) -> AgentBoxes:
        lo, hi = np.searchsorted(self.frames, [frame, frame + 1])
        return AgentBoxes(self.boxes[lo:hi], self.classes[lo:hi], self.track_ids[lo:hi])

    def at(self, t: float) -> AgentBoxes:
        return self.at_frame(self.frame_at(t))

    @classmethod
    def read_sdd(cls, path: str | Path, fps: float = 30.0) -> "AgentTracks":
        """Read an SDD annotation file; errors name the file and the line."""
        path = Path(path)
        rows: list[tuple[int, float, float, float, float, int, int]] = []
        try:
            lines = path.read_text(encoding="utf-8").splitlines()
        except OSError as err:
            raise RisklandError(f"{path}: cannot read agent tracks ({err.strerror})") from None
        for number, line in enumerate(lines, start=1):
            if not line.strip():
                continue
            try:
                parts = shlex.split(line)
                track, x0, y0, x1, y1, frame, lost = (int(parts[0]), *map(float, parts[1:5]), int(parts[5]), int(parts[6]))
                label = SDD_LABELS[parts[9]]
            except (ValueError, IndexError) as err:
                raise RisklandError(f"{path}:{number}: not an SDD annotation line ({err})") from None
            except KeyError:
                raise RisklandError(f"{path}:{number}: unknown agent label {parts[9]!r} (known: {', '.join(SDD_LABELS)})") from None
            if not lost:
                rows.append((track, x0, y0, x1, y1, frame, int(label)))
        if not rows:
            return cls.empty(fps)
        data = np.array(rows, dtype=np.float64)
        return cls(data[:, 5].astype(np.int64), data[:, 1:5], data[:, 6].astype(np.uint8), data[:, 0].astype(np.int64), fps)

    @classmethod
    def empty(cls, fps: float = 30.0) -> "AgentTracks":
        return cls(np.zeros(0, np.int64), np.zeros((0, 4)), np.zeros(0, np.uint8), np.zeros(0, np.int64), fps)

    def write_sdd(self, path: str | Path) -> None:
        """Write the tracks as an SDD annotation file (all boxes visible: lost = 0)."""
        with Path(path).open("w", encoding="utf-8") as f:
            for frame, (x0, y0, x1, y1), c, track in zip(self.frames, self.boxes, self.classes, self.track_ids):
                f.write(f'{track} {x0:.0f} {y0:.0f} {x1:.0f} {y1:.0f} {frame} 0 0 0 "{_LABEL_OF_CLASS[Cls(int(c))]}"\n')
