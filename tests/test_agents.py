from pathlib import Path

import numpy as np
import pytest

from riskland.emulation.agents import AgentTracks
from riskland.errors import RisklandError
from riskland.perception.classes import Cls

SDD = '''0 10 20 14 26 100 0 0 0 "Pedestrian"
0 11 20 15 26 101 0 0 1 "Pedestrian"
1 50 60 80 75 100 1 0 0 "Car"
1 52 60 82 75 101 0 0 0 "Car"
2 5 5 9 12 101 0 1 0 "Biker"
'''


def test_sdd_tracks_by_time_without_lost_boxes(tmp_path: Path) -> None:
    (tmp_path / "a.txt").write_text(SDD)
    tracks = AgentTracks.read_sdd(tmp_path / "a.txt", fps=30.0)
    first = tracks.at(0.0)  # frame 100: the car is lost there
    assert first.track_ids.tolist() == [0]
    assert first.boxes.tolist() == [[10, 20, 14, 26]]
    second = tracks.at(1 / 30)
    assert sorted(second.track_ids.tolist()) == [0, 1, 2]
    assert Cls(int(second.classes[second.track_ids.tolist().index(1)])) is Cls.VEHICLE
    assert len(tracks.at(10.0).boxes) == 0


def test_sdd_round_trip(tmp_path: Path) -> None:
    (tmp_path / "a.txt").write_text(SDD)
    tracks = AgentTracks.read_sdd(tmp_path / "a.txt")
    tracks.write_sdd(tmp_path / "b.txt")
    again = AgentTracks.read_sdd(tmp_path / "b.txt")
    assert (again.frames == tracks.frames).all() and np.array_equal(again.boxes, tracks.boxes)


@pytest.mark.parametrize("line, message", [('0 1 2 3 4 5 0 0 0 "Dragon"', "unknown agent label 'Dragon'"), ("0 1 2 x 4 5 0 0 0 \"Car\"", "not an SDD annotation line")])
def test_a_bad_line_names_the_file_and_line(tmp_path: Path, line: str, message: str) -> None:
    (tmp_path / "a.txt").write_text(SDD + line + "\n")
    with pytest.raises(RisklandError, match=f"a.txt:6: {message}"):
        AgentTracks.read_sdd(tmp_path / "a.txt")
