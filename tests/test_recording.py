from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pointmass import PointMass, fly, ring_field
from riskland.config import Config
from riskland.errors import RisklandError
from riskland.records.decision_log import DecisionLog, read_decisions


def test_a_flight_log_replays_as_the_same_decisions(tmp_path: Path) -> None:
    field, grid = ring_field((3.0, 2.0), size_m=60.0)
    decisions = fly(Config(), PointMass(0.0, 0.0, 10.0), field, grid, t_max_s=4.0)
    path = tmp_path / "run" / "decisions.jsonl"
    with DecisionLog(path) as log:
        for decision in decisions:
            log.write(decision)
    replayed = list(read_decisions(path))
    assert replayed == decisions
    assert any(d.frame is not None and d.frame.alternatives for d in replayed)


def test_a_daemons_flight_log_replays_its_decisions_between_other_records(tmp_path: Path) -> None:
    field, grid = ring_field((3.0, 2.0), size_m=60.0)
    decisions = fly(Config(), PointMass(0.0, 0.0, 10.0), field, grid, t_max_s=0.5)
    path = tmp_path / "flight.jsonl"
    with DecisionLog(path) as log:
        for i, decision in enumerate(decisions):
            log.write_record({"kind": "telemetry", "t": decision.t, "north_m": float(i)})
            log.write(decision)
        log.write_record({"kind": "event", "what": "stopped", "inf": float("inf")})
        log.sync()
    assert list(read_decisions(path)) == decisions
    assert path.read_text().count("\n") == 2 * len(decisions) + 1


def test_a_damaged_log_names_the_file_and_line(tmp_path: Path) -> None:
    field, grid = ring_field((3.0, 2.0), size_m=60.0)
    decisions = fly(Config(), PointMass(0.0, 0.0, 10.0), field, grid, t_max_s=0.2)
    path = tmp_path / "decisions.jsonl"
    with DecisionLog(path) as log:
        log.write(decisions[0])
    with path.open("a") as f:
        f.write('{"schema": 1, "t": "half a line"\n')
    with pytest.raises(RisklandError, match=r"decisions.jsonl:2: not a riskland decision record"):
        list(read_decisions(path))


_FLOWN: list = []


def flown() -> list:
    """A second of decisions, flown once for the property below."""
    if not _FLOWN:
        field, grid = ring_field((3.0, 2.0), size_m=60.0)
        _FLOWN.extend(fly(Config(), PointMass(0.0, 0.0, 10.0), field, grid, t_max_s=1.0))
    return _FLOWN


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(cut=st.floats(0.0, 1.0))
def test_a_log_cut_anywhere_reads_back_whole_up_to_its_torn_last_line(tmp_path: Path, cut: float) -> None:
    """What a SIGKILL mid-write leaves: the log up to any byte. Every complete line reads back,
    and the torn one is left out rather than lose the rest."""
    decisions = flown()
    path = tmp_path / "whole.jsonl"
    path.unlink(missing_ok=True)  # the log appends, and the examples share tmp_path
    with DecisionLog(path) as log:
        for decision in decisions:
            log.write(decision)
    data = path.read_bytes()
    at = int(cut * len(data))
    torn = tmp_path / "torn.jsonl"
    torn.write_bytes(data[:at])
    complete = data[:at].count(b"\n") + (1 if at and data[at - 1 : at] != b"\n" and data[at : at + 1] == b"\n" else 0)
    assert list(read_decisions(torn)) == decisions[:complete]
