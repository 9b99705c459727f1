import math

import cv2
import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from riskland.config import MemoryConfig
from riskland.errors import InvalidInputError
from riskland.geometry import CameraModel, GroundGrid, Pose, render_from_ground
from riskland.risk.memory import UNKNOWN, RiskMemory

CAMERA = CameraModel()
small_angles = st.floats(-math.radians(15), math.radians(15))


@st.composite
def nearby_poses(draw: st.DrawFn, radius_m: float = 30.0) -> Pose:
    return Pose(
        draw(st.floats(-radius_m, radius_m)),
        draw(st.floats(-radius_m, radius_m)),
        -draw(st.floats(3.0, 50.0)),
        draw(small_angles),
        draw(small_angles),
        draw(st.floats(-math.pi, math.pi)),
    )


@st.composite
def risk_images(draw: st.DrawFn) -> np.ndarray:
    seed = draw(st.integers(0, 2**31))
    rng = np.random.default_rng(seed)
    image = np.full((CAMERA.height_px, CAMERA.width_px), int(rng.integers(0, 5)), np.uint8)
    for _ in range(int(rng.integers(0, 12))):
        centre = (int(rng.integers(0, CAMERA.width_px)), int(rng.integers(0, CAMERA.height_px)))
        cv2.circle(image, centre, int(rng.integers(1, 60)), int(rng.integers(0, 5)), -1)
    return image


def _seen_alone(pose: Pose, risk: np.ndarray) -> np.ndarray:
    """What one frame writes into an empty memory: the frame's levels (encoded) where it sees ground."""
    fresh = RiskMemory(MemoryConfig(resolution_m=0.2, size_cells=1024))
    fresh.update(CAMERA, pose, risk, 0.0)
    return fresh.cells.copy()


def _inside_the_window(memory: RiskMemory, pose: Pose) -> bool:
    corners = memory.grid.to_cell(CAMERA.footprint(pose))
    return bool(corners.min() >= 0 and corners.max() < memory.size_cells - 1)  # a view past the edge scrolls the grid


@given(st.lists(st.tuples(nearby_poses(), risk_images()), min_size=1, max_size=6), st.sampled_from([0.0, 2.0]))
def test_within_the_hold_the_memory_is_the_papers_maximum(updates: list[tuple[Pose, np.ndarray]], hold_s: float) -> None:
    # Frames 0.3 s apart, all within a 2 s hold; with the hold off (0) any gap would do.
    memory = RiskMemory(MemoryConfig(resolution_m=0.2, size_cells=1024, hold_s=hold_s))
    for k, (pose, risk) in enumerate(updates):
        assume(_inside_the_window(memory, pose))
        expected = np.maximum(memory.cells, _seen_alone(pose, risk))
        result = memory.update(CAMERA, pose, risk, 0.3 * k if hold_s else 100.0 * k)
        assert result.accepted and not result.scrolled
        assert (memory.cells == expected).all()


@given(st.lists(st.tuples(nearby_poses(), risk_images(), st.floats(0.0, 5.0)), min_size=1, max_size=6))
def test_a_stale_level_gives_way_to_the_view_and_unseen_ground_keeps_its_level(updates: list[tuple[Pose, np.ndarray, float]]) -> None:
    memory = RiskMemory(MemoryConfig(resolution_m=0.2, size_cells=1024, hold_s=2.0))
    t = 0.0
    for pose, risk, gap in updates:
        assume(_inside_the_window(memory, pose))
        t += gap
        before, seen = memory.cells.copy(), _seen_alone(pose, risk)
        in_view = seen > 0
        memory.update(CAMERA, pose, risk, t)
        assert (memory.cells[~in_view] == before[~in_view]).all()  # out of view: as it was
        assert (memory.cells[in_view] >= seen[in_view]).all()  # never below what the camera sees now
        assert (memory.cells <= np.maximum(before, seen)).all()  # and never above what anything saw
        if gap > 2.0:  # every level in view was last seen over the hold ago
            assert (memory.cells[in_view] == seen[in_view]).all()


def test_a_walking_person_leaves_no_trail_once_the_hold_has_passed() -> None:
    pose = Pose.at(0, 0, 20)
    person = np.zeros((360, 640), np.uint8)
    person[170:190, 200:210] = 4  # 0.6 m of person, left of the point below
    hazard_ne = tuple(CAMERA.image_to_ground(pose, np.array([205.0, 180.0])))
    for hold_s, still_there in [(2.0, False), (0.0, True)]:
        memory = RiskMemory(MemoryConfig(hold_s=hold_s))
        memory.update(CAMERA, pose, person, 0.0)
        moved_on = np.roll(person, 200, axis=1)  # 6 m on, clear ground where it stood
        memory.update(CAMERA, pose, moved_on, 1.0)
        assert memory.level_at(hazard_ne) == 4  # within the hold: a missed detection, as far as we know
        memory.update(CAMERA, pose, moved_on, 2.5)
        assert (memory.level_at(hazard_ne) == 4) is still_there


_HAZARD_RASTER = np.zeros((1500, 1500), np.uint8)
cv2.circle(_HAZARD_RASTER, (750, 750), 10, 4, -1)  # a 2 m wide hazard, a car, at the centre


def _hazard_field(hazard_ne: tuple[float, float]) -> tuple[np.ndarray, GroundGrid]:
    """150 m of safe ground at 0.1 m/px with the hazard in the middle."""
    return _HAZARD_RASTER, GroundGrid(hazard_ne[0] + 75.0, hazard_ne[1] - 75.0, 0.1)


@given(nearby_poses(radius_m=5.0), st.floats(3.0, 50.0), st.floats(-math.pi, math.pi), st.floats(-1.5, 1.5), st.floats(-1.5, 1.5))
def test_a_hazard_out_of_view_is_remembered_from_another_pose(
    first: Pose, altitude: float, yaw: float, dn: float, de: float
) -> None:
    hazard = (first.north_m + dn, first.east_m + de)
    u0, v0 = CAMERA.ground_to_image(first, np.array(hazard))
    # The first view sees it, its memory cell's centre included: low down a 0.1 m cell spans
    # tens of pixels, and a cell whose centre falls outside the image is not written.
    margin = 5 + 2 * 0.1 / CAMERA.gsd_m(first.altitude_m)
    assume(margin <= u0 <= CAMERA.width_px - 1 - margin and margin <= v0 <= CAMERA.height_px - 1 - margin)
    field, grid = _hazard_field(hazard)
    memory = RiskMemory(MemoryConfig(resolution_m=0.1, size_cells=2048), centre_ne=hazard)
    assert memory.update(CAMERA, first, render_from_ground(field, grid, CAMERA, first), 0.0).accepted

    # Fly away: 50 m east the hazard is far out of view; that ground is all safe.
    away = Pose(hazard[0], hazard[1] + 50.0, -20.0)
    # Long after the hold: a hazard out of view does not expire, only one seen clear does.
    assert memory.update(CAMERA, away, render_from_ground(field, grid, CAMERA, away), 60.0).accepted
    assert not (render_from_ground(field, grid, CAMERA, away) == 4).any()

    # Come back from another altitude and heading: without a new frame, the view shows it.
    back = Pose(hazard[0] + 1.0, hazard[1] - 1.0, -altitude, 0.0, 0.0, yaw)
    view = memory.local_view(CAMERA, back)
    u, v = np.rint(CAMERA.ground_to_image(back, np.array(hazard))).astype(int)
    assert view[v, u] == 4
    assert memory.level_at(hazard) == 4


def test_unseen_ground_reads_unknown_and_can_be_read_as_a_risk_level() -> None:
    memory = RiskMemory(MemoryConfig())
    pose = Pose.at(0, 0, 20)
    assert (memory.local_view(CAMERA, pose) == UNKNOWN).all()
    assert (memory.local_view(CAMERA, pose, unknown_as=4) == 4).all()
    memory.update(CAMERA, pose, np.zeros((360, 640), np.uint8), 0.0)
    view = memory.local_view(CAMERA, Pose.at(0, 30, 20), unknown_as=4)
    assert set(np.unique(view)) == {0, 4}  # the seen half is safe, the unseen half is not


def test_reset_forgets_everything() -> None:
    memory = RiskMemory(MemoryConfig())
    memory.update(CAMERA, Pose.at(0, 0, 20), np.full((360, 640), 3, np.uint8), 0.0)
    assert memory.level_at((0.0, 0.0)) == 3
    memory.reset((50.0, 50.0))
    assert memory.level_at((0.0, 0.0)) == UNKNOWN
    assert not memory.cells.any()


def test_memory_stays_bounded_on_a_long_flight_and_forgets_far_ground() -> None:
    memory = RiskMemory(MemoryConfig(resolution_m=0.1, size_cells=512))  # a 51 m window
    hazard = np.full((360, 640), 4, np.uint8)
    memory.update(CAMERA, Pose.at(0, 0, 10), hazard, 0.0)
    scrolled = False
    for east in range(10, 1001, 10):
        result = memory.update(CAMERA, Pose.at(0, east, 10), np.ones((360, 640), np.uint8), east / 10)
        scrolled |= result.scrolled
    assert scrolled
    assert memory.cells.shape == (512, 512)
    assert memory.level_at((0.0, 0.0)) == UNKNOWN  # 1 km behind: forgotten
    assert memory.level_at((0.0, 1000.0)) == 1  # under the vehicle: kept


def test_scrolling_keeps_what_stays_in_the_window() -> None:
    memory = RiskMemory(MemoryConfig(resolution_m=0.1, size_cells=512, hold_s=2.0))
    risk = np.zeros((360, 640), np.uint8)
    risk[170:190, 310:330] = 4  # a hazard below the vehicle
    memory.update(CAMERA, Pose.at(0, 0, 10), risk, 0.0)
    result = memory.update(CAMERA, Pose.at(0, 22, 10), np.zeros((360, 640), np.uint8), 1.0)
    assert result.scrolled
    assert memory.level_at((0.0, 0.0)) == 4
    # Each cell's age moves with it: back over the hazard within its hold, clear ground does not
    # lower it yet; after the hold it does.
    memory.update(CAMERA, Pose.at(0, 0, 10), np.zeros((360, 640), np.uint8), 1.5)
    assert memory.level_at((0.0, 0.0)) == 4
    memory.update(CAMERA, Pose.at(0, 0, 10), np.zeros((360, 640), np.uint8), 2.5)
    assert memory.level_at((0.0, 0.0)) == 0


def test_a_hazard_smaller_than_a_cell_is_not_lost_when_the_image_is_finer() -> None:
    # At 2 m a pixel is 5 mm of ground; a single hazardous pixel must still mark its cell.
    memory = RiskMemory(MemoryConfig(resolution_m=0.2, size_cells=256))
    pose = Pose.at(0, 0, 2)
    for u, v in [(101, 57), (333, 201), (600, 300)]:
        risk = np.zeros((360, 640), np.uint8)
        risk[v, u] = 4
        memory.reset()
        memory.update(CAMERA, pose, risk, 0.0)
        assert memory.level_at(tuple(CAMERA.image_to_ground(pose, np.array([u, v], float)))) == 4


@pytest.mark.parametrize(
    "risk, message",
    [
        (np.zeros((360, 640), np.float32), "uint8"),
        (np.zeros((180, 320), np.uint8), "shape"),
        (np.full((360, 640), 7, np.uint8), "level 7"),
    ],
)
def test_a_bad_risk_image_is_refused_and_changes_nothing(risk: np.ndarray, message: str) -> None:
    memory = RiskMemory(MemoryConfig())
    memory.update(CAMERA, Pose.at(0, 0, 20), np.ones((360, 640), np.uint8), 0.0)
    before = memory.cells.copy()
    with pytest.raises(InvalidInputError, match=message):
        memory.update(CAMERA, Pose.at(0, 0, 20), risk, 0.0)
    assert (memory.cells == before).all()


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_a_non_finite_pose_never_reaches_the_memory(bad: float) -> None:
    memory = RiskMemory(MemoryConfig())
    with pytest.raises(InvalidInputError, match="pose.down_m"):
        Pose(0.0, 0.0, bad)
    # Even a Pose smuggled past its constructor is refused at the memory's door.
    smuggled = object.__new__(Pose)
    for name, value in dict(north_m=0.0, east_m=0.0, down_m=-20.0, roll_rad=bad, pitch_rad=0.0, yaw_rad=0.0).items():
        object.__setattr__(smuggled, name, value)
    with pytest.raises(InvalidInputError, match="pose.roll_rad"):
        memory.update(CAMERA, smuggled, np.full((360, 640), 4, np.uint8), 0.0)
    assert not memory.cells.any()


def test_a_view_reaching_the_horizon_is_not_folded_into_the_map() -> None:
    memory = RiskMemory(MemoryConfig())
    result = memory.update(CAMERA, Pose(0, 0, -20, 0.0, math.radians(70), 0.0), np.full((360, 640), 4, np.uint8), 0.0)
    assert not result.accepted and "horizon" in result.reason
    assert not memory.cells.any()


def test_pixels_that_show_no_ground_leave_the_map_as_it_was() -> None:
    memory = RiskMemory(MemoryConfig())
    pose = Pose.at(0, 0, 20)
    memory.update(CAMERA, pose, np.full((360, 640), 2, np.uint8), 0.0)
    risk = np.full((360, 640), UNKNOWN, np.uint8)
    risk[:, 320:] = 4  # the right half shows a hazard, the left half nothing at all
    memory.update(CAMERA, pose, risk, 0.0)
    view = memory.local_view(CAMERA, pose)
    assert (view[:, 10:300] == 2).all() and (view[:, 340:] == 4).all()
    fresh = RiskMemory(MemoryConfig())
    fresh.update(CAMERA, pose, risk, 0.0)
    assert (fresh.local_view(CAMERA, pose)[:, 10:300] == UNKNOWN).all()


@given(
    points=st.lists(st.tuples(st.floats(-20.0, 20.0), st.floats(-20.0, 20.0)), min_size=1, max_size=30),
    radius_m=st.floats(0.0, 1.5),
    level=st.integers(0, 4),
    before=st.integers(0, 4),
)
def test_points_raise_the_ground_within_their_radius_and_nothing_beyond_it(points, radius_m: float, level: int, before: int) -> None:
    memory = RiskMemory(MemoryConfig(resolution_m=0.25, size_cells=256))
    memory.update(CAMERA, Pose.at(0.0, 0.0, 40.0), np.full((CAMERA.height_px, CAMERA.width_px), before, np.uint8), 0.0)
    seen = memory.cells.copy()
    ne = np.array(points)
    memory.raise_points(ne, level, radius_m, 1.0)
    after = memory.cells
    assert (after >= seen).all()  # it never lowers
    rows, cols = np.nonzero(after != seen)
    centres = memory.grid.to_ground(np.stack([cols, rows], axis=1).astype(float))
    nearest = np.min(np.linalg.norm(centres[:, None, :] - ne[None, :, :], axis=2), axis=1) if len(rows) else np.zeros(0)
    assert (nearest <= radius_m + 0.25 * 0.71).all()  # a point rounds to its cell: half a diagonal
    assert (after[rows, cols] == level + 1).all()
    for n, e in points:  # where each point stands is raised (or was as high already)
        assert memory.level_at((n, e)) >= level


def test_a_roof_raised_where_it_stands_is_high_risk_there_though_its_pixels_met_the_ground_beyond_it() -> None:
    # The height cue's points say where a roof stands; the risk image put it further out.
    memory = RiskMemory(MemoryConfig())
    memory.update(CAMERA, Pose.at(0.0, 0.0, 30.0), np.zeros((CAMERA.height_px, CAMERA.width_px), np.uint8), 0.0)
    roof = np.stack(np.meshgrid(np.arange(4.0, 8.0, 0.5), np.arange(-2.0, 2.0, 0.5)), axis=-1).reshape(-1, 2)
    assert memory.raise_points(roof, 3, 0.5, 0.0) > 0
    assert memory.level_at((6.0, 0.0)) == 3 and memory.level_at((4.0, -2.0)) == 3
    assert memory.level_at((10.0, 0.0)) == 0 and memory.level_at((0.0, 0.0)) == 0
