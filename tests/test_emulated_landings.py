"""Closed-loop landings over the synthetic scene with the oracle segmenter.

The core, the emulated vehicle and the scene camera in lockstep, from 20 seeded random starts
between 20 and 60 m; each run checks where the vehicle touched down against the scene's truth.
"""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from riskland.config import Config
from riskland.emulation.dynamics import DynamicsConfig
from riskland.emulation.loop import FlightConfig, FlightStep, LandingResult, fly_landing, random_starts
from riskland.emulation.synthetic import SyntheticSpec, generate_scene
from riskland.perception.classes import Cls
from riskland.emulation.label_segmenter import LabelSegmenter

STARTS = 20
SEGMENTER = LabelSegmenter()


def _fly_all(scene, controlled: bool, observer=None) -> list[LandingResult]:
    starts = random_starts(scene, STARTS, seed=7)
    assert all(20.0 <= p.altitude_m <= 60.0 for p in starts)
    return [fly_landing(scene, p, Config(), SEGMENTER, controlled=controlled, seed=i, observer=observer) for i, p in enumerate(starts)]


def _rate(results: list[LandingResult]) -> int:
    return sum(r.success for r in results)


@pytest.fixture(scope="module")
def static_scene():
    return generate_scene(0).static()


@pytest.fixture(scope="module")
def dynamic_scene():
    return generate_scene(3, SyntheticSpec(pedestrians=150, moving_cars=30, bikes=15))


@pytest.fixture(scope="module")
def static_runs(static_scene):
    return _fly_all(static_scene, True), _fly_all(static_scene, False)


@pytest.fixture(scope="module")
def dynamic_runs(dynamic_scene):
    people_seen = []

    def count_people(step: FlightStep) -> None:
        if step.view is not None:
            people_seen.append(int((step.view.labels == Cls.PERSON).sum()))

    return _fly_all(dynamic_scene, True, count_people), _fly_all(dynamic_scene, False), people_seen


def _check(results: list[LandingResult]) -> None:
    for r in results:
        assert r.landed and r.final_state == "LANDED"
        assert r.time_s is not None and r.time_s < 90.0
        assert r.touchdown_ne is not None and np.isfinite(r.touchdown_ne).all()


def test_static_controlled_lands_safely_at_least_19_of_20(static_runs) -> None:
    controlled, _ = static_runs
    _check(controlled)
    assert _rate(controlled) >= 19
    # None: no hazard within the search radius; 0.0 is on one, and must not pass for "none".
    assert all(r.nearest_hazard_m is None or r.nearest_hazard_m > 0.5 for r in controlled)


def test_dynamic_controlled_lands_safely_at_least_18_of_20(dynamic_runs) -> None:
    controlled, _, people_seen = dynamic_runs
    _check(controlled)
    assert _rate(controlled) >= 18
    assert sum(n > 0 for n in people_seen) > 50  # people were in view: the test is not a static one


def _on_safest_ground(results: list[LandingResult]) -> int:
    return sum(r.touchdown_level == 0 for r in results)


def test_the_uncontrolled_baseline_lands_on_riskier_ground(static_runs, dynamic_runs, capsys) -> None:
    """Roads and plazas are medium risk (level 2), not hazards, so a random spot often "succeeds"
    too; what the controller adds is choosing the safest ground (level 0) and keeping clear."""
    sc, su = static_runs
    dc, du, _ = dynamic_runs
    _check(su)
    _check(du)
    with capsys.disabled():
        print(f"\nsuccess of {STARTS}: SC {_rate(sc)}  SU {_rate(su)}  DC {_rate(dc)}  DU {_rate(du)}")
        print(f"on level-0 ground: SC {_on_safest_ground(sc)}  SU {_on_safest_ground(su)}  DC {_on_safest_ground(dc)}  DU {_on_safest_ground(du)}")
    assert _rate(sc) > _rate(su) and _rate(dc) > _rate(du)
    assert _on_safest_ground(sc) - _on_safest_ground(su) >= 8
    assert _on_safest_ground(dc) - _on_safest_ground(du) >= 8


def test_it_lands_safely_in_wind_gusts_and_sensor_noise(static_scene) -> None:
    """A PD alone stands 1.8 m downwind of the spot in 3.6 m/s of wind and never descends."""
    weather = FlightConfig(dynamics=DynamicsConfig(wind_ne_m_s=(3.0, -2.0), gust_sigma_m_s=1.0, position_noise_m=0.05, attitude_noise_rad=0.005))
    results = [fly_landing(static_scene, p, Config(), SEGMENTER, flight=weather, seed=i) for i, p in enumerate(random_starts(static_scene, 5, seed=21))]
    _check(results)
    assert _rate(results) == 5


def test_the_same_seed_flies_the_same_landing(static_scene) -> None:
    start = random_starts(static_scene, 1, seed=3)[0]
    a, b = (fly_landing(static_scene, start, Config(), SEGMENTER, seed=5) for _ in range(2))
    assert a.touchdown_ne == b.touchdown_ne and a.time_s == b.time_s
    assert np.array_equal(a.trajectory, b.trajectory)


def test_riskland_demo_writes_a_playable_video_a_plot_and_a_summary(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    result = subprocess.run(
        [Path(sys.executable).with_name("riskland"), "demo", "--out", str(out), "--quiet"], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["landed"] and summary["success"] and summary["final_state"] == "LANDED"
    assert {"touchdown_xy_m", "time_s", "frames", "nearest_hazard_m", "wall_s"} <= set(summary)
    assert summary["wall_s"] < 60
    video = (out / "landing.mp4").read_bytes()
    assert video[4:8] == b"ftyp" and b"avc1" in video[:4096]  # H.264 in MP4, moov first
    assert summary["video_frames"] == summary["frames"]
    assert (out / "trajectory.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    "args, message",
    [(["--start", "0", "0", "-5"], "--start"), (["--start", "5000", "0", "40"], "outside the scene"), (["--scene", "/nowhere/scene.toml"], "no such scene manifest")],
)
def test_demo_refuses_bad_arguments_clearly(tmp_path: Path, args: list[str], message: str, capsys) -> None:
    from riskland.cli import main

    assert main(["demo", "--out", str(tmp_path), "--quiet", *args]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "landing.mp4").exists()
