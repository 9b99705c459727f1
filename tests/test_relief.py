"""The 2.5D scene camera: true perspective over a height field, its depth, and a bad heights file."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from riskland.emulation.agents import AgentTracks
from riskland.emulation.dynamics import DynamicsConfig
from riskland.emulation.relief import Relief
from riskland.emulation.scene import Scene, SceneError, load_scene
from riskland.emulation.scene_camera import SceneCamera
from riskland.emulation.vehicle import EmulatedVehicle
from riskland.geometry import CameraModel, Pose
from riskland.perception.classes import Cls
from riskland.control.setpoint import Setpoint
from scenes25d import BOX_M, MPP, box_scene, project

CAMERA = CameraModel(320, 180)


SCENE = box_scene()
RELIEF = Relief(SCENE.heights_m, SCENE.grid)


@settings(max_examples=30, deadline=None)
@given(
    st.floats(0.0, 6.0), st.floats(1.0, 7.0), st.floats(15.0, 45.0),  # within 3 m of the box's centre
    st.floats(-0.12, 0.12), st.floats(-0.12, 0.12), st.floats(-math.pi, math.pi),
)
def test_every_pixel_lies_within_a_pixel_of_the_projection_of_the_point_it_shows(north, east, altitude, roll, pitch, yaw) -> None:
    pose = Pose(north, east, -altitude, roll, pitch, yaw)
    scene = SCENE
    hits = RELIEF.cast(CAMERA, pose)
    assert hits is not None
    ne = scene.grid.to_ground(np.stack([hits.map_col, hits.map_row], axis=-1))
    uv = project(CAMERA, pose, ne, hits.height_m)
    u, v = np.meshgrid(np.arange(CAMERA.width_px), np.arange(CAMERA.height_px))
    error = np.hypot(uv[..., 0] - u, uv[..., 1] - v)
    on_top = np.isclose(hits.height_m, BOX_M)
    on_ground = hits.height_m == 0.0
    assert on_top.sum() > 100 and on_ground.sum() > 10000
    assert error[on_top].max() <= 1.0 and error[on_ground].max() <= 1.0
    # The rest are the walls that face the camera, shown at their roof's edge.
    assert (~on_top & ~on_ground).mean() < 0.05


def test_the_roof_leans_away_and_hides_the_ground_behind_it() -> None:
    scene = box_scene()
    pose = Pose.at(-3.0, -3.0, 30.0)  # south-west of the box: it leans north-east
    view = SceneCamera(scene, CAMERA).render(pose, 0.0)
    flat = SceneCamera(Scene("flat", scene.background, MPP, scene.labels), CAMERA).render(pose, 0.0)
    roof = view.labels == Cls.BUILDING
    footprint = flat.labels == Cls.BUILDING
    # The top is seen further from the nadir than the footprint, and larger (closer).
    centre = CAMERA.centre_px
    def mean_distance(mask: np.ndarray) -> float:
        v, u = np.nonzero(mask)
        return float(np.hypot(u - centre[0], v - centre[1]).mean())
    assert mean_distance(roof) > mean_distance(footprint) + 5
    assert roof.sum() > footprint.sum()
    # Ground beyond the box, along the rays through the top face, is hidden: the top's projection holds roof.
    far_corner_ne = np.array([[3 + 2, 4 + 3]], float)
    top_uv = project(CAMERA, pose, far_corner_ne - 0.3 * np.sign(far_corner_ne - [3, 4]), np.array([BOX_M]))[0]
    assert view.labels[int(round(top_uv[1])), int(round(top_uv[0]))] == Cls.BUILDING
    ground_uv = CAMERA.ground_to_image(pose, far_corner_ne + 0.5)[0]
    assert view.labels[int(round(ground_uv[1])), int(round(ground_uv[0]))] == Cls.BUILDING  # that lawn is behind the roof
    # Depth along the axis: the top's is that of a plane BOX_M up; the walls' lie between it and the ground's.
    assert view.depth_m is not None
    v, u = np.nonzero(roof)
    R = CAMERA.rotation_world_from_camera(pose)
    down = R[2, 0] * (u - CAMERA.cx) / CAMERA.fx + R[2, 1] * (v - CAMERA.cy) / CAMERA.fy + R[2, 2]
    depth = view.depth_m[v, u]
    assert np.isclose(depth, (30.0 - BOX_M) / down, rtol=1e-4).mean() > 0.7
    assert (depth >= (30.0 - BOX_M) / down - 1e-3).all() and (depth <= 30.0 / down + 1e-3).all()
    v, u = np.nonzero(view.labels == Cls.GRASS)
    down = R[2, 0] * (u - CAMERA.cx) / CAMERA.fx + R[2, 1] * (v - CAMERA.cy) / CAMERA.fy + R[2, 2]
    assert np.isclose(view.depth_m[v, u], 30.0 / down, rtol=1e-4).mean() > 0.995  # all but the walls' feet


def test_a_scene_of_zero_heights_renders_as_the_flat_picture() -> None:
    scene = box_scene(0.0)
    pose = Pose.at(1.0, 2.0, 25.0, 0.4)
    a = SceneCamera(scene, CAMERA).render(pose, 0.0)
    b = SceneCamera(Scene("flat", scene.background, MPP, scene.labels), CAMERA).render(pose, 0.0)
    np.testing.assert_array_equal(a.image, b.image)
    np.testing.assert_array_equal(a.labels, b.labels)


def test_agents_under_a_roof_are_hidden_and_beside_it_seen() -> None:
    scene = box_scene()
    # Two people standing still: one under the box (its centre), one on the lawn to the west.
    cols_rows = scene.grid.to_cell(np.array([[3.0, 4.0], [3.0, -6.0]]))
    frames, boxes, classes, ids = [], [], [], []
    for i, (c, r) in enumerate(cols_rows):
        for f in range(2):
            frames.append(f)
            boxes.append([c - 6, r - 6, c + 6, r + 6])
            classes.append(int(Cls.PERSON))
            ids.append(i)
    agents = AgentTracks(np.array(frames), np.array(boxes, float), np.array(classes), np.array(ids), 30.0)
    scene = Scene("box", scene.background, MPP, scene.labels, agents, heights_m=scene.heights_m)
    view = SceneCamera(scene, CAMERA).render(Pose.at(0.0, 0.0, 30.0), 0.0)
    under_roof = CAMERA.ground_to_image(Pose.at(0.0, 0.0, 30.0), np.array([[3.0, 4.0]]))[0]
    assert view.labels[int(round(under_roof[1])), int(round(under_roof[0]))] == Cls.BUILDING
    assert (view.labels == Cls.PERSON).sum() > 20  # the one on the lawn


def test_touchdown_is_on_the_surface_under_the_vehicle() -> None:
    scene = box_scene()
    vehicle = EmulatedVehicle(Pose.at(3.0, 4.0, 10.0), DynamicsConfig(), surface_m=scene.surface_height_m)
    vehicle.mode = vehicle.mode.OFFBOARD
    for _ in range(600):
        vehicle.step(Setpoint.from_radians(0.0, 0.0, 0.0, -1.5), 1 / 30)
        if vehicle.landed:
            break
    assert vehicle.landed
    assert vehicle.pose.altitude_m == pytest.approx(BOX_M)
    assert scene.surface_height_m(-10.0, -10.0) == 0.0


def _manifest(tmp_path, heights: np.ndarray | None = None, raw: bytes | None = None) -> object:
    cv2.imwrite(str(tmp_path / "bg.png"), np.zeros((40, 60, 3), np.uint8))
    if heights is not None:
        cv2.imwrite(str(tmp_path / "h.png"), heights)
    if raw is not None:
        (tmp_path / "h.png").write_bytes(raw)
    (tmp_path / "scene.toml").write_text('background = "bg.png"\nmetres_per_pixel = 0.1\nheights = "h.png"\n')
    return tmp_path / "scene.toml"


@pytest.mark.parametrize(
    "heights, raw, message",
    [
        (np.zeros((40, 61), np.uint16), None, "61×40 px, the background 60×40"),
        (np.zeros((40, 60), np.uint8), None, "16-bit"),
        (np.zeros((40, 60, 3), np.uint16), None, "single-channel"),
        (None, b"not a png", "cannot read"),
    ],
)
def test_a_bad_heights_file_is_a_named_error(tmp_path, heights, raw, message) -> None:
    with pytest.raises(SceneError, match=message) as err:
        load_scene(_manifest(tmp_path, heights, raw))
    assert "h.png" in str(err.value)


def test_heights_round_trip_through_a_saved_scene(tmp_path) -> None:
    scene = box_scene()
    loaded = load_scene(scene.save(tmp_path / "s"))
    assert loaded.heights_m is not None
    np.testing.assert_allclose(loaded.heights_m, scene.heights_m, atol=0.005)
    assert math.isclose(loaded.surface_height_m(3.0, 4.0), BOX_M, abs_tol=0.01)


def test_scene_heights_gives_a_labelled_scene_roofs_and_crowns_and_points_at_its_data(tmp_path) -> None:
    from riskland.cli import main

    labels = np.full((200, 300), int(Cls.PAVED), np.uint8)
    labels[20:80, 30:120] = Cls.BUILDING
    labels[120:180, 150:250] = Cls.TREE
    scene = Scene("campus", np.zeros((200, 300, 3), np.uint8), 0.1, labels)
    manifest = scene.save(tmp_path / "data")
    assert main(["scene-heights", str(manifest), "--out", str(tmp_path / "out")]) == 0
    loaded = load_scene(tmp_path / "out" / "campus.toml")
    assert loaded.heights_m is not None
    roof = loaded.heights_m[20:80, 30:120]
    assert roof.min() == roof.max() and 4.0 <= roof.min() <= 15.0  # one flat roof
    crown = loaded.heights_m[120:180, 150:250]
    assert crown[30, 50] > 5.0 - 0.01 and crown[0, 50] < crown[30, 50] / 2  # rises from its edge to its top
    assert (loaded.heights_m[labels == Cls.PAVED] == 0).all()
    np.testing.assert_array_equal(loaded.labels, labels)


def test_a_view_of_the_horizon_or_from_below_a_roof_renders_without_error() -> None:
    camera = SceneCamera(SCENE, CAMERA)
    tilted = camera.render(Pose(0.0, 0.0, -10.0, 1.2, 0.0, 0.0), 0.0)  # the horizon in view
    assert (tilted.labels == 255).all()
    low = camera.render(Pose.at(-6.0, 4.0, 3.0), 0.0)  # 3 m up beside a 5 m box
    assert (low.labels != 255).any()
