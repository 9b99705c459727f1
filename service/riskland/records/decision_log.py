"""Decision records as JSON lines: one line per lander step, readable back into records.

A flight log may hold other records between them (telemetry, the daemon's events), each with
its own `kind`; `read_decisions` replays only the decisions. This is shell code (it writes
files); the core only returns the records.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
from collections.abc import Iterator
from enum import Enum
from pathlib import Path
from typing import IO, Any

import numpy as np

from riskland.control.lander import Command, Event, LanderDecision, State
from riskland.control.setpoint import Setpoint
from riskland.errors import RisklandError
from riskland.risk.pipeline import FrameAssessment, Spot
from riskland.risk.surface import HeightSummary

SCHEMA_VERSION = 1
SHELL_FIELDS = ("sent_t", "frame_pose")
"""Keys the daemon adds to a decision's line, beside the lander's own: `sent_t`, when the step's
setpoint went to the autopilot (null when none did); `frame_pose`, the pose the step's frame was
seen from (what `riskland replay` renders it at)."""


def plain(value: Any) -> Any:
    """A record (dataclasses, enums, numpy scalars) as JSON-ready values."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, Enum):
        return value.value
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def decision_to_dict(decision: LanderDecision) -> dict[str, Any]:
    return {"schema": SCHEMA_VERSION, "kind": "decision", **plain(decision)}


def _tuple_or_none(value: Any) -> tuple | None:
    return None if value is None else tuple(value)


def _frame_from_dict(data: dict[str, Any] | None) -> FrameAssessment | None:
    if data is None:
        return None
    spot = Spot(**data["spot"]) if data["spot"] is not None else None
    return FrameAssessment(
        **{
            **data,
            "spot": spot,
            "alternatives": tuple(Spot(**s) for s in data["alternatives"]),
            "mean_ne": _tuple_or_none(data["mean_ne"]),
            "mean_px": _tuple_or_none(data["mean_px"]),
        }
    )


def decision_from_dict(data: dict[str, Any]) -> LanderDecision:
    fields = {k: v for k, v in data.items() if k not in ("schema", "kind", *SHELL_FIELDS)}
    return LanderDecision(
        **{
            **fields,
            "state": State(fields["state"]),
            "event": Event(fields["event"]) if fields["event"] is not None else None,
            "command": Command(fields["command"]),
            "setpoint": Setpoint(**fields["setpoint"]) if fields["setpoint"] is not None else None,
            "target_ne": _tuple_or_none(fields["target_ne"]),
            "frame": _frame_from_dict(fields["frame"]),
            "rejected": tuple(fields["rejected"]),
            "heights": HeightSummary(**fields["heights"]) if fields.get("heights") is not None else None,
        }
    )


class DecisionLog:
    """Appends decisions (and other records) to a JSON-lines file, flushing each line so a crash
    of the process loses nothing; `sync` also gets them past a power cut."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file: IO[str] = self.path.open("a", encoding="utf-8")

    def write(self, decision: LanderDecision, **shell: object) -> None:
        """One decision, with any of the daemon's `SHELL_FIELDS`."""
        self.write_record({**decision_to_dict(decision), **shell})

    def write_record(self, record: dict[str, Any]) -> None:
        """One line; a record other than a decision carries its own `kind`."""
        self._file.write(json.dumps(record, separators=(",", ":"), default=plain) + "\n")
        self._file.flush()

    def sync(self) -> None:
        os.fsync(self._file.fileno())

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> "DecisionLog":
        return self

    def __exit__(self, *_: object) -> None:
        self.close()


def json_lines(path: Path, what: str) -> Iterator[tuple[int, Any]]:
    """The records of a JSON-lines log with their line numbers. A last line with no newline
    that does not parse is the line a killed process was writing: it is left out with a warning,
    so a log is whole up to its last complete record. Any other malformed line is an error
    naming the file, the line and `what` it should have been."""
    try:
        lines = path.read_text(encoding="utf-8", errors="replace").split("\n")
    except OSError as err:
        raise RisklandError(f"{path}: cannot read the {what} ({err.strerror})") from None
    for number, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            yield number, json.loads(line)
        except ValueError as err:
            if number == len(lines):  # split() leaves "" after a final newline, so this line had none
                logging.getLogger("riskland").warning("%s:%d: left out the torn last line (%d bytes), the one being written when the log ended", path, number, len(line))
                return
            raise RisklandError(f"{path}:{number}: not a riskland {what} ({err})") from None


def read_decisions(path: str | Path) -> Iterator[LanderDecision]:
    """Replay a log: its decisions, up to a torn last line. A malformed line elsewhere is an
    error naming the file and the line."""
    path = Path(path)
    for number, data in json_lines(path, "decision record"):
        try:
            if data.get("kind", "decision") != "decision":
                continue
            if data.get("schema") != SCHEMA_VERSION:
                raise ValueError(f"schema {data.get('schema')!r}, expected {SCHEMA_VERSION}")
            yield decision_from_dict(data)
        except (ValueError, KeyError, TypeError, AttributeError) as err:
            raise RisklandError(f"{path}:{number}: not a riskland decision record ({err})") from None
