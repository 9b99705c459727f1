"""A real nadir frame of the Stanford Drone Dataset with its real tracks, at its real scale."""

import re
from pathlib import Path

import numpy as np
import pytest

from riskland.emulation.scene_camera import SceneCamera
from riskland.emulation.scene import load_scene
from riskland.geometry import CameraModel, Pose
from riskland.perception.classes import Cls

SDD = Path(__file__).resolve().parents[2] / "shared" / "data" / "stanford_drone"
pytestmark = pytest.mark.skipif(not SDD.is_dir(), reason="../shared/data/stanford_drone is not beside this checkout")
VIDEO = "deathCircle_video2"


def _scale(scene: str, video: str) -> float:
    text = (SDD / "estimated_scales.yaml").read_text()
    block = text[text.index(f"{scene}:") :]
    return float(re.search(rf"{video}:\s*\n\s*scale:\s*([0-9.]+)", block).group(1))


@pytest.fixture(scope="module")
def scene(tmp_path_factory: pytest.TempPathFactory):
    folder = tmp_path_factory.mktemp("sdd")
    mpp = _scale(*VIDEO.split("_"))
    (folder / "scene.toml").write_text(
        f'background = "{SDD / "frames" / (VIDEO + ".jpg")}"\nmetres_per_pixel = {mpp}\nagents = "{SDD / "annotations" / (VIDEO + ".txt")}"\n'
    )
    return load_scene(folder)


def _annotated(frame: int, lost: bool = False) -> list[tuple[int, list[float], Cls]]:
    rows = []
    for line in (SDD / "annotations" / f"{VIDEO}.txt").read_text().splitlines():
        parts = line.split()
        if int(parts[5]) == frame and int(parts[6]) == int(lost):
            rows.append((int(parts[0]), [float(v) for v in parts[1:5]], parts[9].strip('"')))
    return rows


def test_agents_appear_where_the_annotation_says(scene) -> None:
    camera = CameraModel(160, 160, 60.0)
    scene_camera = SceneCamera(scene, camera)
    frame = scene.agents.first_frame + 300  # 10 s into the clip
    t = (frame - scene.agents.first_frame) / scene.agents.fps
    visible = _annotated(frame)
    assert len(visible) >= 5
    for track, (x0, y0, x1, y1), label in visible[:10]:
        north, east = scene.grid.to_ground(np.array([(x0 + x1) / 2, (y0 + y1) / 2]))
        view = scene_camera.render(Pose.at(north, east, 3.0), t)
        centre = view.labels[78:82, 78:82]
        expected = {"Pedestrian": Cls.PERSON, "Skater": Cls.PERSON, "Biker": Cls.BIKE}.get(label, Cls.VEHICLE)
        assert (centre == expected).all(), (track, label)
        # The background alone shows nothing there: the agent was drawn in.
        still = scene_camera.render(Pose.at(north, east, 3.0), t + 1e6)  # long after every track ends
        assert (still.labels[78:82, 78:82] == Cls.UNKNOWN).all()


def test_lost_boxes_are_not_drawn(scene) -> None:
    frame = scene.agents.first_frame + 300
    lost = {track for track, _, _ in _annotated(frame, lost=True)}
    drawn = set(scene.agents.at_frame(frame).track_ids.tolist())
    assert lost and not (lost & drawn)


def test_the_real_frame_has_its_real_scale(scene) -> None:
    h, w = scene.shape_px
    assert scene.metres_per_pixel == pytest.approx(0.03948382)
    assert scene.extent_m == pytest.approx((h * 0.03948382, w * 0.03948382))
