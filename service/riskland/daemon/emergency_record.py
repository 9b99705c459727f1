"""Crash-only resumption: an emergency outlives the process that flew it.

At takeover the recorder writes a small emergency record, `emergency.json`, to the service's
state directory, atomically and fsynced, and refreshes it every second; it removes it when the
emergency ends on purpose (touchdown, a hand-back, an abort, a stop). So a record left behind
means the process died in an emergency: the OOM killer, a segfault in a native wheel, systemd's
watchdog. systemd restarts the service (`Restart=on-failure`), and the new process, once
connected, reads the record. If it is fresh (younger than `service.resume_within_s`) and the
vehicle is still armed, in the air and above `triggers.min_altitude_m`, it takes over again at
once and lands, whatever the first trigger was; otherwise it says why not and removes the record.

The state directory is `$STATE_DIRECTORY` where systemd sets it (the unit's
`StateDirectory=riskland`), else `service.state_dir`, else `state/` inside `log.dir`.
"""

from __future__ import annotations

import json
import logging
import os
from dataclasses import asdict, dataclass
from pathlib import Path

from riskland.config import Config

log = logging.getLogger("riskland")

RECORD_NAME = "emergency.json"


def state_dir(config: Config, environ: dict[str, str] | os._Environ[str] = os.environ) -> Path:
    """Where the emergency record lives; systemd's StateDirectory= wins."""
    if environ.get("STATE_DIRECTORY"):
        return Path(environ["STATE_DIRECTORY"].split(":")[0])  # systemd lists one path per StateDirectory= entry
    return Path(config.service.state_dir) if config.service.state_dir else Path(config.log.dir) / "state"


@dataclass(frozen=True)
class EmergencyRecord:
    trigger: dict[str, object]  # kind, source, detail: the first trigger, whatever resumed it since
    trigger_utc: float  # when it fired, in UTC seconds
    updated_utc: float  # the last refresh: a restart's gap is counted from here
    autopilot: str
    home_down_m: float | None  # the home position's local z, which the ground plane is taken from
    pid: int
    landing_record: str  # the landing record's name the first process chose

    def age_s(self, now_utc: float) -> float:
        return now_utc - self.updated_utc


class EmergencyFile:
    """The record on disk: written whole or not at all, and read back with a clear word when
    it is not a record."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.path = folder / RECORD_NAME

    def open(self) -> bool:
        """Make the folder; whether resumption can work (a folder it cannot write turns it off)."""
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            probe = self.folder / ".riskland-write-test"
            probe.write_bytes(b"")
            probe.unlink()
        except OSError as err:
            log.warning("crash-only resumption is off: cannot write the state directory %s (%s)", self.folder, err.strerror)
            return False
        return True

    def write(self, record: EmergencyRecord) -> None:
        """Atomically: to a temporary file, fsynced, renamed over the record, and the folder
        fsynced, so that a crash leaves the old record or the new one, never half of one."""
        tmp = self.path.with_suffix(".tmp")
        with tmp.open("w", encoding="utf-8") as f:
            json.dump(asdict(record), f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, self.path)
        fd = os.open(self.folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)

    def read(self) -> EmergencyRecord | None:
        try:
            data = json.loads(self.path.read_text(encoding="utf-8"))
            return EmergencyRecord(**data)
        except FileNotFoundError:
            return None
        except (OSError, ValueError, TypeError) as err:
            log.warning("%s is not an emergency record (%s): removed, nothing to resume", self.path, err)
            self.remove()
            return None

    def remove(self) -> None:
        try:
            self.path.unlink()
        except FileNotFoundError:
            pass


def resume_refusal(record: EmergencyRecord, now_utc: float, within_s: float, takeover_refusal: str | None) -> str | None:
    """Why an emergency left behind is not to be resumed now, or None to resume it."""
    age = record.age_s(now_utc)
    if age > within_s:
        return f"it is {age:.0f} s old, beyond service.resume_within_s ({within_s:g} s)"
    if age < -5.0:
        return f"its time is {-age:.0f} s in the future: the clock changed"
    return takeover_refusal

