"""Camera poses from a plain table, POSES.csv: one row per frame with its centre and attitude in a
local east-north-up frame and its intrinsics, as a survey's reconstruction gives them.

Columns, by name (others, such as yaw_deg or tilt_deg, are ignored): `image` (the frame's file
name), `east_m,north_m,up_m` (the camera's centre; up above the ground the heights are measured
from), `qw,qx,qy,qz` (the quaternion rotating camera vectors, x right, y down, z along the optical
axis, into east-north-up) and `focal_px,cx_px,cy_px` (the intrinsics at the frame's own size).

It may import the foundations only, like the rest of camera/ (docs/architecture.md): a
`PoseRecord` therefore gives K, R and the centre as arrays, and its user builds the perception
record from them (`PinholeView(r.K, r.R_world_from_camera, r.centre_m)`).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path, PurePath

import numpy as np

from riskland.errors import RisklandError

REQUIRED_COLUMNS = ("image", "east_m", "north_m", "up_m", "qw", "qx", "qy", "qz", "focal_px", "cx_px", "cy_px")
# Six decimals in a table leave a quaternion's norm within ~1e-5 of 1; further than this off is
# not rounding but a wrong column or a wrong convention, and normalising would hide it.
QUATERNION_NORM_TOLERANCE = 0.01


class PoseTableError(RisklandError):
    """A pose table cannot be read or used; the message names the file, row and column."""


@dataclass(frozen=True)
class PoseRecord:
    image: str
    east_m: float
    north_m: float
    up_m: float
    quaternion_wxyz: tuple[float, float, float, float]  # unit length
    focal_px: float
    cx_px: float
    cy_px: float
    row: int  # the line of the file it came from, for messages

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.focal_px, 0.0, self.cx_px], [0.0, self.focal_px, self.cy_px], [0.0, 0.0, 1.0]])

    @property
    def R_world_from_camera(self) -> np.ndarray:
        w, x, y, z = self.quaternion_wxyz
        return np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
            ]
        )

    @property
    def centre_m(self) -> np.ndarray:
        return np.array([self.east_m, self.north_m, self.up_m])


@dataclass(frozen=True)
class PoseTable:
    path: Path
    records: tuple[PoseRecord, ...]

    def record(self, image: str | PurePath) -> PoseRecord:
        """The row of a frame, matched by file name (any folder; the case of the name only
        where the exact name is absent, as cameras write .JPG and copies .jpg)."""
        name = PurePath(image).name
        for match in (lambda r: r.image == name, lambda r: r.image.lower() == name.lower()):
            found = [r for r in self.records if match(r)]
            if len(found) == 1:
                return found[0]
            if len(found) > 1:
                raise PoseTableError(f"{self.path}: rows {', '.join(str(r.row) for r in found)} all name image {name!r}")
        listed = ", ".join(r.image for r in self.records[:5]) + (", ..." if len(self.records) > 5 else "")
        raise PoseTableError(f"{self.path}: no row for image {name!r} (the table has {listed or 'no rows'})")


def read_pose_table(path: str | Path) -> PoseTable:
    path = Path(path)
    try:
        with path.open(newline="", encoding="utf-8") as f:
            reader = csv.DictReader(f)
            missing = [c for c in REQUIRED_COLUMNS if c not in (reader.fieldnames or ())]
            if missing:
                raise PoseTableError(f"{path}: missing column{'s' * (len(missing) > 1)} {', '.join(missing)} (needs {','.join(REQUIRED_COLUMNS)})")
            records = tuple(_record(path, reader.line_num, row) for row in reader)
    except OSError as err:
        raise PoseTableError(f"{path}: cannot read pose table ({err.strerror or err})") from None
    except UnicodeDecodeError:
        raise PoseTableError(f"{path}: not a UTF-8 text table") from None
    if not records:
        raise PoseTableError(f"{path}: no rows")
    return PoseTable(path, records)


def _record(path: Path, line: int, row: dict[str, str | None]) -> PoseRecord:
    def number(column: str) -> float:
        text = (row.get(column) or "").strip()
        try:
            value = float(text)
        except ValueError:
            raise PoseTableError(f"{path}: line {line}, column {column}: {text!r} is not a number") from None
        if not math.isfinite(value):
            raise PoseTableError(f"{path}: line {line}, column {column}: {text!r} is not finite")
        return value

    image = (row.get("image") or "").strip()
    if not image:
        raise PoseTableError(f"{path}: line {line}, column image: empty")
    q = np.array([number(c) for c in ("qw", "qx", "qy", "qz")])
    norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
        raise PoseTableError(f"{path}: line {line}, columns qw,qx,qy,qz: the quaternion's norm is {norm:.4f}, not 1")
    focal = number("focal_px")
    if focal <= 0:
        raise PoseTableError(f"{path}: line {line}, column focal_px: must be > 0, got {focal:g}")
    w, x, y, z = (float(v) for v in q / norm)
    return PoseRecord(image, number("east_m"), number("north_m"), number("up_m"), (w, x, y, z), focal, number("cx_px"), number("cy_px"), line)
