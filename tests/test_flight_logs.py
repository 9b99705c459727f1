"""Flight-log rotation and pruning: a new file past log.rotate_mb that starts with the header
records, the oldest deleted past log.keep_mb, never the current one."""

from __future__ import annotations

import json
from pathlib import Path

from riskland.records.flight_logs import FlightLogs


class Wall:
    def __init__(self) -> None:
        self.t = 1_800_000_000.0

    def __call__(self) -> float:
        self.t += 60.0  # each new file a minute later, so names sort by age
        return self.t


def lines(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def fill(logs: FlightLogs, nbytes: int) -> None:
    while logs.current.path.stat().st_size < nbytes:
        logs.current.write_record({"kind": "telemetry", "pad": "x" * 200})


def test_a_full_log_rotates_to_a_new_file_that_starts_with_the_header(tmp_path: Path) -> None:
    logs = FlightLogs(tmp_path, Wall(), rotate_mb=0.01, keep_mb=0)
    logs.write_header({"kind": "event", "what": "config"})
    logs.write_header({"kind": "event", "what": "ready"})
    first = logs.current.path
    assert logs.rotate_if_due() is None  # not full yet
    fill(logs, 10_000)
    second = logs.rotate_if_due()
    assert second is not None and second != first and logs.current.path == second
    assert [r["what"] for r in lines(second)] == ["config", "ready"]
    assert lines(first)[-1]["kind"] == "telemetry"  # the old file is complete and closed
    logs.close()


def test_rotation_off_never_rotates(tmp_path: Path) -> None:
    logs = FlightLogs(tmp_path, Wall(), rotate_mb=0, keep_mb=0)
    fill(logs, 20_000)
    assert logs.rotate_if_due() is None and len(list(tmp_path.glob("flight-*.jsonl"))) == 1
    logs.close()


def test_the_oldest_logs_go_first_and_the_current_one_and_landings_stay(tmp_path: Path) -> None:
    (tmp_path / "landing-20270101T000000.00Z.json").write_text("{}")
    logs = FlightLogs(tmp_path, Wall(), rotate_mb=0.01, keep_mb=0.025)
    made = [logs.current.path]
    for _ in range(4):
        fill(logs, 10_000)
        made.append(logs.rotate_if_due())
    deleted = logs.prune()
    remaining = sorted(tmp_path.glob("flight-*.jsonl"))
    assert deleted == made[: len(deleted)] and deleted  # oldest first
    assert logs.current.path in remaining and sum(p.stat().st_size for p in remaining) <= 25_000
    assert (tmp_path / "landing-20270101T000000.00Z.json").exists()
    logs.close()


def test_the_current_log_is_kept_even_when_it_alone_is_over_the_limit(tmp_path: Path) -> None:
    logs = FlightLogs(tmp_path, Wall(), rotate_mb=0, keep_mb=0.001)
    fill(logs, 5_000)
    assert logs.prune() == [] and logs.current.path.exists()
    logs.close()
