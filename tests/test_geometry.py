import math

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from riskland.errors import InvalidInputError
from riskland.geometry import CameraModel, GroundGrid, Pose, ned_to_heading, render_from_ground

CAMERA = CameraModel()
angles = st.floats(-math.radians(30), math.radians(30))
yaws = st.floats(-math.pi, math.pi)
altitudes = st.floats(1.0, 120.0)
coords = st.floats(-500.0, 500.0)


@st.composite
def poses(draw: st.DrawFn, tilt: bool = True) -> Pose:
    return Pose(
        draw(coords),
        draw(coords),
        -draw(altitudes),
        draw(angles) if tilt else 0.0,
        draw(angles) if tilt else 0.0,
        draw(yaws),
    )


pixels = st.tuples(st.floats(0, CAMERA.width_px - 1), st.floats(0, CAMERA.height_px - 1))


def test_default_intrinsics_follow_resolution_and_hfov() -> None:
    assert CAMERA.fx == pytest.approx(320 / math.tan(math.radians(82.1 / 2)))
    assert CAMERA.fy == CAMERA.fx
    assert (CAMERA.cx, CAMERA.cy) == (319.5, 179.5)
    assert CAMERA.gsd_m(40.0) == pytest.approx(40.0 / CAMERA.fx)


@given(poses(), pixels)
def test_image_ground_image_round_trip(pose: Pose, uv: tuple[float, float]) -> None:
    ground = CAMERA.image_to_ground(pose, np.array(uv))
    assert np.isfinite(ground).all()
    back = CAMERA.ground_to_image(pose, ground)
    np.testing.assert_allclose(back, uv, atol=1e-6)


@given(poses(), st.floats(0.05, 0.95), st.floats(0.05, 0.95))
def test_ground_image_ground_round_trip(pose: Pose, s: float, t: float) -> None:
    # A ground point inside the view: a bilinear mix of the footprint's corners, which stays in
    # their convex hull, the footprint itself. (Steps along the diagonals from the centre leave
    # a footprint as skewed as a tilted view's near the horizon.)
    footprint = CAMERA.footprint(pose)
    assume(np.isfinite(footprint).all())
    c0, c1, c2, c3 = footprint
    point = (1 - s) * (1 - t) * c0 + s * (1 - t) * c1 + s * t * c2 + (1 - s) * t * c3
    uv = CAMERA.ground_to_image(pose, point)
    np.testing.assert_allclose(CAMERA.image_to_ground(pose, uv), point, atol=1e-6 * max(1.0, np.abs(point).max()))


@given(poses(tilt=False), pixels)
def test_nadir_view_is_plain_gsd_scaling(pose: Pose, uv: tuple[float, float]) -> None:
    gsd = CAMERA.gsd_m(pose.altitude_m)
    forward = -(uv[1] - CAMERA.cy) * gsd
    right = (uv[0] - CAMERA.cx) * gsd
    c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
    expected = pose.ground_xy + np.array([c * forward - s * right, s * forward + c * right])
    np.testing.assert_allclose(CAMERA.image_to_ground(pose, np.array(uv)), expected, atol=1e-6 * max(1.0, abs(pose.north_m) + abs(pose.east_m)))


def test_nadir_view_at_yaw_zero_has_north_up_and_east_right() -> None:
    pose = Pose.at(0.0, 0.0, 30.0)
    top, right = CAMERA.image_to_ground(pose, np.array([[CAMERA.cx, 0.0], [CAMERA.width_px - 1.0, CAMERA.cy]]))
    assert top[0] > 0 and abs(top[1]) < 1e-9
    assert right[1] > 0 and abs(right[0]) < 1e-9


@given(altitudes, yaws, st.floats(math.radians(2), math.radians(30)))
def test_tilt_moves_the_footprint_the_right_way(altitude: float, yaw: float, angle: float) -> None:
    """Nose up looks ahead; right wing down looks left. The centre ray moves by alt·tan(angle)."""
    level = Pose(0.0, 0.0, -altitude, 0.0, 0.0, yaw)
    centre = CAMERA.centre_px

    def centre_offset(pose: Pose) -> np.ndarray:
        return ned_to_heading(CAMERA.image_to_ground(pose, centre) - level.ground_xy, yaw)

    np.testing.assert_allclose(centre_offset(level), [0, 0], atol=1e-9)
    forward, right = centre_offset(Pose(0.0, 0.0, -altitude, 0.0, angle, yaw))
    assert forward == pytest.approx(altitude * math.tan(angle)) and right == pytest.approx(0, abs=1e-6)
    forward, right = centre_offset(Pose(0.0, 0.0, -altitude, angle, 0.0, yaw))
    assert right == pytest.approx(-altitude * math.tan(angle)) and forward == pytest.approx(0, abs=1e-6)


@given(altitudes, angles, angles, yaws)
def test_gimballed_camera_stays_nadir(altitude: float, roll: float, pitch: float, yaw: float) -> None:
    gimbal = CameraModel(gimballed=True)
    tilted = Pose(3.0, -4.0, -altitude, roll, pitch, yaw)
    level = Pose(3.0, -4.0, -altitude, 0.0, 0.0, yaw)
    np.testing.assert_allclose(gimbal.footprint(tilted), gimbal.footprint(level), atol=1e-9)


def test_a_view_past_the_horizon_has_no_footprint_there() -> None:
    footprint = CAMERA.footprint(Pose(0, 0, -20, 0.0, math.radians(80), 0.0))
    assert np.isnan(footprint[:2]).all()  # the top corners look at the sky
    assert np.isfinite(footprint[2:]).all()


@pytest.mark.parametrize("field", ["north_m", "down_m", "yaw_rad"])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_pose_refuses_non_finite_values_naming_the_field(field: str, bad: float) -> None:
    values = dict(north_m=0.0, east_m=0.0, down_m=-10.0, roll_rad=0.0, pitch_rad=0.0, yaw_rad=0.0)
    values[field] = bad
    with pytest.raises(InvalidInputError, match=f"pose.{field}"):
        Pose(**values)


@given(st.floats(-1e3, 1e3), st.floats(-1e3, 1e3), st.floats(0.01, 2.0), st.floats(-1e3, 1e3), st.floats(-1e3, 1e3))
def test_ground_grid_maps_both_ways(n0: float, e0: float, res: float, north: float, east: float) -> None:
    grid = GroundGrid(n0, e0, res)
    cell = grid.to_cell(np.array([north, east]))
    np.testing.assert_allclose(grid.to_ground(cell), [north, east], atol=1e-6)
    np.testing.assert_allclose(grid.cell_from_ground() @ [north, east, 1.0], [*cell, 1.0], atol=1e-6)
    np.testing.assert_allclose(grid.ground_from_cell() @ grid.cell_from_ground(), np.eye(3), atol=1e-9)


@given(poses())
def test_render_from_ground_shows_a_ground_mark_where_projection_says(pose: Pose) -> None:
    grid = GroundGrid(pose.north_m + 100, pose.east_m - 100, 0.25)
    raster = np.zeros((800, 800), np.uint8)
    target = CAMERA.image_to_ground(pose, np.array([400.0, 150.0]))
    col, row = np.rint(grid.to_cell(target)).astype(int)
    assume(2 <= row < raster.shape[0] - 3 and 2 <= col < raster.shape[1] - 3)  # steep tilts look past the 200 m raster
    raster[row - 2 : row + 3, col - 2 : col + 3] = 9
    image = render_from_ground(raster, grid, CAMERA, pose)
    vs, us = np.nonzero(image == 9)
    assert len(us) > 0
    # The mark is 1.25 m wide; it must be drawn over the pixel that sees its centre.
    assert us.min() - 1 <= 400 <= us.max() + 1 and vs.min() - 1 <= 150 <= vs.max() + 1
