import math

import cv2
import numpy as np
import pytest

from riskland.emulation.scene_camera import SceneCamera
from riskland.emulation.scene import Scene, metres_per_pixel_from_altitude
from riskland.geometry import CameraModel, Pose
from riskland.perception.classes import NO_GROUND, Cls

VIDEO_ALTITUDE_M = 50.0  # VIVA-SAFELAND's H: the altitude the background was shot from
HFOV = 82.1
BG_W, BG_H = 1920, 1080
DOTS = [(960, 540), (700, 400), (1200, 650), (1000, 300), (820, 760)]


def _dotted_scene() -> Scene:
    image = np.full((BG_H, BG_W, 3), 90, np.uint8)
    for x, y in DOTS:
        cv2.circle(image, (x, y), 3, (0, 0, 255), -1)
    return Scene("dots", image, metres_per_pixel_from_altitude(VIDEO_ALTITUDE_M, BG_W, HFOV), np.zeros((BG_H, BG_W), np.uint8))


def _dots_seen(image: np.ndarray) -> np.ndarray:
    red = ((image[..., 2] > 150) & (image[..., 1] < 100)).astype(np.uint8)
    n, _, stats, centroids = cv2.connectedComponentsWithStats(red)
    return centroids[1:][stats[1:, cv2.CC_STAT_AREA] > 0]


@pytest.mark.parametrize("z", [10.0, 25.0, 40.0])
def test_the_view_is_the_viva_safeland_crop(z: float) -> None:
    """Crop size = frame size·z/H, and 1 m of motion = f/H px of the background."""
    camera = CameraModel(640, 360, HFOV)
    scene = _dotted_scene()
    crop_w = BG_W * z / VIDEO_ALTITUDE_M
    zoom = camera.width_px / crop_w  # camera px per background px
    f_bg = (BG_W / 2) / math.tan(math.radians(HFOV / 2))
    for east_m in (0.0, 1.0, 3.0):
        view = SceneCamera(scene, camera).render(Pose.at(0.0, east_m, z), 0.0)
        # The crop's left and top edges, in background pixel-centre coordinates.
        crop_left = (BG_W - 1) / 2 + east_m * f_bg / VIDEO_ALTITUDE_M - crop_w / 2
        crop_top = (BG_H - 1) / 2 - crop_w * camera.height_px / camera.width_px / 2
        expected = [((x - crop_left) * zoom - 0.5, (y - crop_top) * zoom - 0.5) for x, y in DOTS]
        def inside(p) -> bool:  # dots cut by the image edge have shifted centroids
            return 4 < p[0] < camera.width_px - 4 and 4 < p[1] < camera.height_px - 4

        expected = [p for p in expected if inside(p)]
        seen = np.array([p for p in _dots_seen(view.image) if inside(p)])
        assert len(seen) == len(expected) >= 1
        for p in expected:
            assert np.min(np.hypot(*(seen - p).T)) < 1.0


def test_ground_outside_the_scene_is_marked_not_invented() -> None:
    scene = _dotted_scene()
    scene.background[:, :60] = (0, 200, 0)  # a green strip along the west edge
    west_edge_m = scene.extent_m[1] / 2
    view = SceneCamera(scene, CameraModel()).render(Pose.at(0.0, -west_edge_m, 20.0), 0.0)
    left, right = view.labels[:, :300], view.labels[:, 340:]
    assert (left == NO_GROUND).all()
    assert (right == Cls.UNKNOWN).all()
    # The pixels beyond the edge mirror the scene, so a network sees ground, not a void: the
    # strip shows on both sides of the edge (the image's middle column), and grey beyond it.
    green = (view.image[..., 1] > 150) & (view.image[..., 2] < 50)
    columns = np.flatnonzero(green.all(axis=0))
    assert columns.min() < 300 < 340 < columns.max()
    assert abs((columns.min() + columns.max()) / 2 - 319.5) < 2
    assert (view.image[:, :columns.min() - 3] == 90).all()


def test_roll_and_yaw_are_honoured() -> None:
    scene = _dotted_scene()
    camera = CameraModel()
    level = _dots_seen(SceneCamera(scene, camera).render(Pose.at(0, 0, 20), 0.0).image)
    centre_dot = level[np.argmin(np.hypot(*(level - camera.centre_px).T))]
    rolled = _dots_seen(SceneCamera(scene, camera).render(Pose(0, 0, -20, math.radians(5), 0, 0), 0.0).image)
    # Rolling right looks left: what was below now appears to the right.
    assert rolled[np.argmin(np.hypot(*(rolled - centre_dot).T))][0] > centre_dot[0] + 20
    turned = _dots_seen(SceneCamera(scene, camera).render(Pose.at(0, 0, 20, yaw_rad=math.pi), 0.0).image)
    assert len(turned) == len(level)


def test_the_metric_camera_is_nadir_at_30_m_above_the_vehicle_ground_point() -> None:
    scene = _dotted_scene()
    cam = SceneCamera(scene, CameraModel())
    tilted_low = Pose(1.0, 2.0, -3.0, 0.2, -0.1, 0.4)
    metric = cam.metric_view(tilted_low, 0.0)
    assert (metric.pose.north_m, metric.pose.east_m, metric.pose.altitude_m) == (1.0, 2.0, 30.0)
    assert (metric.pose.roll_rad, metric.pose.pitch_rad, metric.pose.yaw_rad) == (0.0, 0.0, 0.4)
