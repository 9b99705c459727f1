"""`riskland trials`: a small study end to end (synthetic scene, labels as the truth, the
oracle), its outputs, its determinism across executors, and clear errors before any trial."""

from __future__ import annotations

import csv
import json
import re
import socket
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

from riskland.config import Config
from riskland.errors import RisklandError
from riskland.evaluation.report import summarize, table_markdown, wilson_interval
from riskland.evaluation.trials import altitude_range, draw_starts, open_trial_scene, parse_configs, plan, run_study
from riskland.geometry import CameraModel

TRIALS = 8


def trials(out: Path, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "riskland.cli", "trials", "builtin", "--configs", "SU,SC", "--trials", str(TRIALS), "--truth", "labels", "--oracle", "--out", str(out), *extra],
        capture_output=True, text=True, timeout=900,
    )  # fmt: skip


def test_a_small_study_writes_its_four_outputs_and_the_method_beats_the_baseline(tmp_path: Path) -> None:
    out = trials(tmp_path / "two", "--jobs", "2")
    assert out.returncode == 0, out.stderr[-3000:]
    for name in ("results.csv", "summary.json", "table.md", "report.html"):
        assert f"wrote {tmp_path / 'two' / name}" in out.stdout
    rows = list(csv.DictReader((tmp_path / "two" / "results.csv").open()))
    assert len(rows) == 2 * TRIALS and {r["config"] for r in rows} == {"SU", "SC"}
    for r in rows:  # where the time went adds up to no more than the landing
        parts = float(r["search_s"]) + float(r["descend_s"]) + float(r["touchdown_s"])
        assert int(r["search_timeouts"]) >= 0 and parts <= float(r["time_s"]) + 0.1
    assert all(float(r["descend_s"]) > 0 for r in rows if r["config"] == "SC")
    summary = json.loads((tmp_path / "two" / "summary.json").read_text())
    assert summary["truth"] == {"synthetic-0": "labels"}
    scene = summary["scenes"]["synthetic-0"]
    assert scene["SC"]["success_pct"] > scene["SU"]["success_pct"]
    assert scene["SC"]["iou"] is not None and scene["SU"]["iou"] is None  # the baseline does not look
    low, high = scene["SC"]["success_ci95_pct"]
    assert low <= scene["SC"]["success_pct"] <= high
    table = (tmp_path / "two" / "table.md").read_text()
    assert "| synthetic-0 | SC |" in table and "**" in table
    page = (tmp_path / "two" / "report.html").read_text()
    assert page.count("data:image/png;base64,") == 2 and "http" not in re.sub(r"data:image/[a-z]+;base64,[A-Za-z0-9+/=]+", "", page)  # self-contained
    assert page.count("data:image/jpeg;base64,") == 2  # an example landing of each configuration
    assert "SC, trial 0: a success" in page or "SC, trial 0: a failure" in page
    # The same seed gives the same numbers in one process as in two.
    one = trials(tmp_path / "one", "--jobs", "1")
    assert one.returncode == 0, one.stderr[-3000:]
    strip = lambda path: [{k: v for k, v in r.items() if k != "wall_s"} for r in csv.DictReader(path.open())]  # noqa: E731
    assert strip(tmp_path / "one" / "results.csv") == strip(tmp_path / "two" / "results.csv")


def test_a_scene_flown_alone_gets_the_trials_it_had_in_a_bigger_study() -> None:
    camera = CameraModel()
    one, two = open_trial_scene("builtin:1"), open_trial_scene("builtin:2")
    big = plan({"builtin:1": one, "builtin:2": two}, ["SU", "SC", "DC"], 3, 7, camera)
    alone = plan({"builtin:2": two}, ["DC"], 3, 7, camera)
    assert alone == [t for t in big if t.scene == "builtin:2" and t.config == "DC"]
    assert len({t.flight_seed for t in big}) == len(big)  # each trial its own flight
    assert {t.start for t in big if t.scene == "builtin:1"}.isdisjoint(t.start for t in alone)
    assert plan({"builtin:2": two}, ["DC"], 3, 8, camera) != alone  # the seed still decides


def test_a_bad_configuration_name_is_an_error_before_anything_flies(tmp_path: Path) -> None:
    out = trials(tmp_path / "bad", "--configs", "SC,XX")
    assert out.returncode != 0 and "--configs: XX is not a configuration" in out.stderr
    assert not (tmp_path / "bad").exists()


def test_a_bad_scene_is_an_error_before_anything_flies(tmp_path: Path) -> None:
    with pytest.raises(RisklandError, match="nowhere"):
        run_study(["builtin", str(tmp_path / "nowhere.toml")], ["SC"], 2, 0, "labels", Config(), 1, tmp_path / "out", "test")
    assert not (tmp_path / "out").exists()


def test_configurations_parse_case_blind_once_each() -> None:
    assert parse_configs("sc, DC,SC") == ["SC", "DC"]
    with pytest.raises(RisklandError):
        parse_configs("")


def test_starts_keep_the_whole_view_inside_the_scene() -> None:
    import math

    import numpy as np

    scene, camera = open_trial_scene("builtin"), CameraModel()
    low, high = altitude_range(scene, camera)
    assert low == 20.0 and 20.0 < high <= 60.0
    half = min(scene.extent_m) / 2
    for north, east, altitude, yaw in draw_starts(scene, camera, 200, np.random.default_rng(1)):
        assert low <= altitude <= high
        from riskland.geometry import Pose

        corners = camera.footprint(Pose.at(north, east, altitude, yaw))
        assert np.abs(corners).max() <= half + 1e-6, (north, east, altitude, math.degrees(yaw))


def test_the_table_counts_the_failed_landings_by_what_the_labels_put_under_them() -> None:
    """A landing that failed on a tree counts under tree; a safe one and one that never landed
    count nowhere, however near their hazards were."""
    base = {"scene": "s", "config": "DC", "risk_pct": 0.0, "proximity_m": 1.0, "w1": False, "w2": False, "iou": None, "time_s": 10.0, "search_s": 1.0, "descend_s": 5.0, "search_timeouts": 0, "wall_s": 1.0}
    rows = [
        {**base, "landed": True, "success": False, "nearest_hazard": "tree"},
        {**base, "landed": True, "success": False, "nearest_hazard": "tree"},
        {**base, "landed": True, "success": False, "nearest_hazard": "person"},
        {**base, "landed": True, "success": True, "nearest_hazard": "building"},
        {**base, "landed": False, "success": False, "nearest_hazard": None, "time_s": None},
    ]
    summary = summarize(rows)
    assert summary["s"]["DC"]["failed_on"] == {"tree": 2, "person": 1}
    table = table_markdown(summary, {"s": "labels"})
    assert table.splitlines()[2].endswith("| Failed on |") and table.splitlines()[4].endswith("| tree 2, person 1 |")


def test_the_wilson_interval_is_the_textbook_one() -> None:
    assert wilson_interval(9, 10) == (59.6, 98.2)
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(10, 10)[1] == 100.0


ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.skipif(not (ROOT.parent / "shared" / "data" / "stanford_drone").is_dir(), reason="../shared/data/stanford_drone is not beside this checkout")
def test_the_stanford_manifests_load_their_frames_and_tracks_at_their_scale() -> None:
    manifests = sorted((ROOT / "scenes" / "stanford").glob("*.toml"))
    assert {p.stem for p in manifests} >= {"deathCircle_video2", "gates_video6", "hyang_video8", "quad_video0", "quad_video1", "quad_video2"}
    for path in manifests:
        scene = open_trial_scene(str(path))
        assert scene.name == path.stem and scene.dynamic and len(scene.agents) > 1000
        assert 0.03 < scene.metres_per_pixel < 0.05
        low, high = altitude_range(scene, CameraModel())  # each can show a view from 20 m
        assert low == 20.0 < high
        assert len(scene.agents_at(10.0).boxes) != 0 or len(scene.agents_at(0.0).boxes) != 0


def _deep_inside(scene, classes) -> tuple[float, float]:  # noqa: ANN001
    """The point of the scene farthest from anything but `classes`, as (north, east) metres."""
    import cv2
    import numpy as np

    inside = np.isin(scene.labels, [int(c) for c in classes]).astype(np.uint8)
    inside[[0, -1], :] = inside[:, [0, -1]] = 0  # the scene's edge is an edge too
    distance = cv2.distanceTransform(inside, cv2.DIST_L2, 5)
    row, col = np.unravel_index(int(np.argmax(distance)), distance.shape)
    assert distance[row, col] * scene.metres_per_pixel > 2.0  # well clear of any edge
    north, east = scene.grid.to_ground(np.array([col, row], float))
    return float(north), float(east)


@pytest.mark.skipif(not (ROOT.parent / "shared" / "data" / "stanford_drone").is_dir(), reason="../shared/data/stanford_drone is not beside this checkout")
def test_the_labels_call_a_touchdown_on_a_mapped_tree_a_failure_and_one_on_open_lawn_a_success() -> None:
    """hyang_video8 judged by its hand-drawn map: the tree crowns are hazards whatever the network
    reads there, and the middle of its lawn is safe ground."""
    from riskland.emulation.scene_camera import SceneCamera
    from riskland.evaluation.trials import _Judge
    from riskland.perception.classes import Cls

    scene = open_trial_scene(str(ROOT / "scenes" / "stanford" / "hyang_video8.toml")).static()
    assert scene.labels is not None
    judge = _Judge(Config(), "labels")
    camera = SceneCamera(scene, judge.camera)
    on_tree = judge.touchdown(camera, _deep_inside(scene, [Cls.TREE]), 0.0, 0.0)
    assert not on_tree.success and on_tree.risk_pct > 90 and on_tree.nearest_class == Cls.TREE
    on_lawn = judge.touchdown(camera, _deep_inside(scene, [Cls.SOIL]), 0.0, 0.0)
    assert on_lawn.success and on_lawn.proximity_m > 1.0


def test_by_default_each_scene_is_judged_by_its_labels_where_it_has_them(tmp_path: Path) -> None:
    """`--truth auto`: the labelled scene by its labels, the one without by the metric camera."""
    import dataclasses

    from riskland.emulation.synthetic import generate_scene

    manifest = dataclasses.replace(generate_scene(0), labels=None, name="unlabelled").save(tmp_path / "unlabelled")
    paths = run_study(["builtin", str(manifest)], ["SU"], 1, 0, "auto", Config(), 1, tmp_path / "out", "test", progress=False)
    assert json.loads(paths["summary.json"].read_text())["truth"] == {"synthetic-0": "labels", "unlabelled": "metric-camera"}
    assert paths["table.md"].read_text().startswith("Judged by: synthetic-0: labels; unlabelled: metric-camera.")


def test_a_scene_with_tracks_but_no_labels_is_judged_by_the_agents_boxes(tmp_path: Path) -> None:
    """Labels as the truth over a scene with only agent tracks: the agents are the hazards, and
    the report says so."""
    import dataclasses

    from riskland.emulation.synthetic import generate_scene

    scene = dataclasses.replace(generate_scene(0), labels=None, name="tracks-only")
    manifest = scene.save(tmp_path / "tracks-only")
    paths = run_study([str(manifest)], ["SU"], 3, 0, "labels", Config(), 1, tmp_path / "out", "test", progress=False)
    summary = json.loads(paths["summary.json"].read_text())
    assert summary["truth"] == {"tracks-only": "labels: the agents' boxes (no per-pixel labels)"}
    assert "agents' boxes" in paths["table.md"].read_text().splitlines()[0]
    rows = list(csv.DictReader(paths["results.csv"].open()))
    assert len(rows) == 3 and all(r["proximity_m"] for r in rows)
    with pytest.raises(RisklandError, match="no labels for --oracle"):
        oracle = dataclasses.replace(Config(), perception=dataclasses.replace(Config().perception, segmenter="oracle"))
        run_study([str(manifest)], ["SC"], 1, 0, "labels", oracle, 1, tmp_path / "out2", "test", progress=False)


def test_a_dask_cluster_gives_the_same_results_as_local_processes(tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed", reason="the cluster extra is not installed: pip install 'riskland[cluster]'")
    config = replace(Config(), perception=replace(Config().perception, segmenter="oracle"))
    study = (["builtin"], ["SU", "SC"], 3, 4, "labels", config)
    run_study(*study, 1, tmp_path / "local", "test", progress=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address=None, processes=True) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        run_study(*study, 1, tmp_path / "dask", "test", progress=False, cluster=cluster.scheduler_address)
    strip = lambda path: [{k: v for k, v in r.items() if k != "wall_s"} for r in csv.DictReader(path.open())]  # noqa: E731
    local = strip(tmp_path / "local" / "results.csv")
    assert len(local) == 6 and local == strip(tmp_path / "dask" / "results.csv")


def test_a_cluster_that_does_not_answer_is_a_clear_error_before_anything_flies(tmp_path: Path) -> None:
    pytest.importorskip("distributed", reason="the cluster extra is not installed: pip install 'riskland[cluster]'")
    with socket.socket() as probe:  # a loopback port nobody listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    with pytest.raises(RisklandError, match="tcp://HOST:PORT"):
        run_study(["builtin"], ["SC"], 1, 0, "labels", Config(), 1, tmp_path / "out", "test", progress=False, cluster="127.0.0.1:8786")
    with pytest.raises(RisklandError, match="no Dask scheduler answers"):
        run_study(["builtin"], ["SC"], 1, 0, "labels", Config(), 1, tmp_path / "out", "test", progress=False, cluster=f"tcp://127.0.0.1:{port}")
    assert not (tmp_path / "out").exists()


def test_an_example_landing_draws_its_views_down_to_the_ground_and_no_further(monkeypatch: pytest.MonkeyPatch) -> None:
    """The baseline segments nothing, so its example renders its own views: not the one on the
    ground, where the camera's homography is singular (a 1,200-landing study died on it)."""
    from riskland.emulation.synthetic import generate_scene
    from riskland.evaluation import examples
    from riskland.geometry import Pose
    from riskland.emulation.label_segmenter import LabelSegmenter

    monkeypatch.setattr(examples, "EVERY_S", 1 / 30)  # every step, the touchdown's included
    monkeypatch.setattr(examples, "WIDTH_PX", 64)
    example = examples.example_landing(generate_scene(0), Pose.at(0.0, 0.0, 6.0, 0.0), Config(), LabelSegmenter(), name="SU", trial=0, controlled=False, seed=0)
    assert example.result.landed
    assert (example.strip.shape[1] + 6) // (64 + 6) == examples.MOMENTS
