import cv2
import numpy as np

from riskland.emulation.scene_camera import SceneCamera
from riskland.emulation.synthetic import SyntheticSpec, generate_scene
from riskland.geometry import CameraModel, Pose
from riskland.perception.classes import Cls

SPEC = SyntheticSpec(size_px=1024, metres_per_pixel=0.1, duration_s=20.0)


def test_the_same_seed_gives_the_same_scene_and_another_seed_another() -> None:
    a, b, c = generate_scene(4, SPEC), generate_scene(4, SPEC), generate_scene(5, SPEC)
    assert (a.background == b.background).all() and (a.labels == b.labels).all()
    assert (a.agents.boxes == b.agents.boxes).all()
    assert (a.labels != c.labels).mean() > 0.2


def test_an_urban_block_has_the_ground_a_lander_must_tell_apart() -> None:
    scene = generate_scene(0, SPEC)
    share = {cls: float((scene.labels == cls).mean()) for cls in Cls}
    for cls in (Cls.PAVED, Cls.SIDEWALK, Cls.GRASS, Cls.TREE, Cls.BUILDING, Cls.VEHICLE):
        assert share[cls] > 0.005, cls
    assert 0.15 < share[Cls.GRASS] < 0.7  # places to land, but not everywhere
    agent_classes = set(np.unique(scene.agents.classes).tolist())
    assert {Cls.PERSON, Cls.VEHICLE, Cls.BIKE} <= {Cls(c) for c in agent_classes}


def test_colours_follow_the_labels() -> None:
    scene = generate_scene(1, SPEC)
    bgr = {cls: scene.background[scene.labels == cls].mean(axis=0) for cls in (Cls.GRASS, Cls.PAVED, Cls.TREE)}
    assert bgr[Cls.GRASS][1] > bgr[Cls.GRASS][2] + 20  # lawns are green
    assert np.ptp(bgr[Cls.PAVED]) < 20  # asphalt is grey
    assert bgr[Cls.TREE][1] > bgr[Cls.TREE][2] and bgr[Cls.TREE].mean() < bgr[Cls.GRASS].mean()  # trees darker


def test_agent_labels_are_exact_where_the_agents_are_at_every_time() -> None:
    scene = generate_scene(2, SPEC)
    camera = CameraModel(width_px=128, height_px=128, hfov_deg=60.0)
    scene_camera = SceneCamera(scene, camera)
    for t in (0.0, 7.3, 15.0):
        agents = scene.agents_at(t)
        assert len(agents.boxes) == len(np.unique(scene.agents.track_ids))  # synthetic agents never get lost
        for box, cls in list(zip(agents.boxes, agents.classes))[:8]:
            centre_cell = np.array([(box[0] + box[2]) / 2, (box[1] + box[3]) / 2])
            north, east = scene.grid.to_ground(centre_cell)
            view = scene_camera.render(Pose.at(north, east, 10.0), t)
            assert view.labels[64, 64] == cls
    # They move: the same track is elsewhere five seconds later.
    moved = np.abs(scene.agents_at(5.0).boxes - scene.agents_at(0.0).boxes).max(axis=1)
    assert (moved > 0).mean() > 0.9


def test_woods_and_street_trees_grow_canopy_and_shade_the_roads() -> None:
    plain = generate_scene(6, SPEC)
    wooded = generate_scene(6, SyntheticSpec(**{**SPEC.__dict__, "woods": 1.0, "street_trees": 1.0}))
    assert (wooded.labels == Cls.TREE).mean() > 2 * (plain.labels == Cls.TREE).mean()

    def trees_over_the_road_edge(scene) -> float:
        paved = scene.labels == Cls.PAVED
        near_road = cv2.dilate(paved.astype(np.uint8), np.ones((21, 21), np.uint8)).astype(bool)  # within 1 m
        return float(((scene.labels == Cls.TREE) & near_road).mean())

    assert trees_over_the_road_edge(wooded) > 5 * max(trees_over_the_road_edge(plain), 1e-4)


def test_roofs_carry_fine_detail_as_real_ones_do() -> None:
    """Parapets, plant, tiles and gravel: a roof must not be told from a road by its flatness."""
    for seed in (0, 1, 4):
        scene = generate_scene(seed, SPEC)
        image = scene.background.astype(np.float32)
        detail = np.abs(image - cv2.GaussianBlur(image, (0, 0), 7)).mean(axis=2)  # against a 0.7 m blur
        inside = cv2.erode((scene.labels == Cls.BUILDING).astype(np.uint8), np.ones((9, 9), np.uint8)).astype(bool)
        assert detail[inside].mean() > 6.5, seed  # flat-coloured roofs measured 3.6-5.9
