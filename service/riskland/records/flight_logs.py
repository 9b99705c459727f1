"""The daemon's flight logs in `log.dir`: one `flight-<UTC time>.jsonl` at a time, a new one when
it grows past `log.rotate_mb`, and the oldest deleted once they pass `log.keep_mb` together.

A STANDBY that lasts all day still writes 1 Hz telemetry (about 35 MB a day), so a service
left running for weeks would fill a small companion's card. Rotation happens only when the
daemon says so (in STANDBY), so an emergency always lies whole in one file, and each new file
starts with the header records (the configuration, the ready event) that `riskland replay`
needs. Landing records, pictures and videos are never deleted.
"""

from __future__ import annotations

from collections.abc import Callable
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from riskland.records.decision_log import DecisionLog

_MB = 1_000_000


def utc_stamp(wall: float) -> str:
    return datetime.fromtimestamp(wall, timezone.utc).strftime("%Y%m%dT%H%M%S.%fZ")[:-4] + "Z"


def unused_path(folder: Path, stem: str, suffix: str) -> Path:
    path, n = folder / f"{stem}{suffix}", 1
    while path.exists():
        n += 1
        path = folder / f"{stem}-{n}{suffix}"
    return path


class FlightLogs:
    def __init__(self, folder: Path, wall: Callable[[], float], rotate_mb: float, keep_mb: float) -> None:
        self.folder = folder
        self._wall = wall
        self.rotate_bytes, self.keep_bytes = rotate_mb * _MB, keep_mb * _MB
        self.header: list[dict[str, Any]] = []
        self.current = self._open()

    def _open(self) -> DecisionLog:
        log = DecisionLog(unused_path(self.folder, f"flight-{utc_stamp(self._wall())}", ".jsonl"))
        for record in self.header:
            log.write_record(record)
        return log

    def write_header(self, record: dict[str, Any]) -> None:
        """A record every flight log of this run starts with."""
        self.header.append(record)
        self.current.write_record(record)

    def rotate_if_due(self) -> Path | None:
        """A new file when the current one is past `rotate_mb`; its path, or None."""
        if self.rotate_bytes <= 0 or self.current.path.stat().st_size < self.rotate_bytes:
            return None
        self.current.sync()
        self.current.close()
        self.current = self._open()
        return self.current.path

    def prune(self) -> list[Path]:
        """Delete the oldest flight logs, never the current one, until they fit `keep_mb`;
        what was deleted."""
        if self.keep_bytes <= 0:
            return []
        logs = sorted(p for p in self.folder.glob("flight-*.jsonl") if p != self.current.path)
        total = sum(p.stat().st_size for p in logs) + self.current.path.stat().st_size
        deleted = []
        for path in logs:
            if total <= self.keep_bytes:
                break
            total -= path.stat().st_size
            path.unlink()
            deleted.append(path)
        return deleted

    def close(self) -> None:
        self.current.sync()
        self.current.close()
