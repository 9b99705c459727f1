"""The surface under the spot: where the height cue's points stand on the ground, the memory that
answers for p̄, and a descent onto a platform that hands over 2 m above it, not 2 m above home."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from riskland.config import Config, HeightConfig
from riskland.control.lander import Event, State
from riskland.emulation.loop import fly_landing
from riskland.emulation.scene_camera import SceneCamera
from riskland.geometry import CameraModel, Pose
from riskland.perception.classes import Cls
from riskland.perception.height_cue import surface_sample
from riskland.perception.parallax import HeightEstimate
from riskland.records.decision_log import decision_from_dict, decision_to_dict
from riskland.risk.surface import HeightSummary, SurfaceMemory, SurfaceSample
from scenes25d import BOX_M, box_scene, project, true_heights
from test_height_from_motion import RoofLooksSafest
from test_lander import drive_to

CAMERA = CameraModel()
SUMMARY = HeightSummary(1.0, 0.0, 2.0, 0.0)


def test_a_roof_seen_off_to_the_side_is_placed_over_the_box_not_where_its_pixels_meet_the_ground() -> None:
    scene = box_scene(half_ne_m=(3.0, 3.0), centre_ne_m=(8.0, 6.0))
    pose = Pose(0.0, 0.0, -30.0, 0.05, -0.04, 0.3)
    truth = true_heights(SceneCamera(scene, CAMERA).render(pose, 0.0).depth_m, CAMERA, pose)
    estimate = HeightEstimate(truth.astype(np.float32), np.full(truth.shape, 0.1, np.float32), 2.0, 0.0)
    points = surface_sample(estimate, CAMERA, pose, 0.0, truth >= 1.0, 1.0).points
    roof, ground = points[points[:, 2] > BOX_M - 0.05], points[points[:, 2] < 0.05]
    assert len(roof) > 50 and len(ground) > 1000
    inside = lambda p, margin: (abs(p[:, 0] - 8.0) <= 3.0 + margin) & (abs(p[:, 1] - 6.0) <= 3.0 + margin)  # noqa: E731
    assert inside(roof, 0.1).all()
    assert not inside(ground, -0.3).any()  # the caster's 1 px, 0.1 m at 30 m, at the wall's foot
    # The same pixels met on the datum, as a flat world places them: a third of them off the box.
    naive = CAMERA.image_to_ground(pose, project(CAMERA, pose, roof[:, :2], roof[:, 2]))
    assert (~inside(naive, 0.1)).mean() > 0.3


def test_a_fitted_ground_below_the_datum_lowers_the_surface_by_as_much() -> None:
    pose = Pose.at(0.0, 0.0, 20.0)
    flat = np.zeros((CAMERA.height_px, CAMERA.width_px), np.float32)
    sample = surface_sample(HeightEstimate(flat, flat + 0.1, 2.0, -1.5), CAMERA, pose, 0.0, flat >= 1.0, 1.0)
    assert np.allclose(sample.points[:, 2], -1.5)
    assert sample.summary == HeightSummary(1.0, 0.0, 2.0, -1.5)


def _sample(t: float, centre: tuple[float, float], height_m: float, half_m: float = 3.0, spacing_m: float = 0.25) -> SurfaceSample:
    n, e = np.meshgrid(np.arange(-half_m, half_m, spacing_m), np.arange(-half_m, half_m, spacing_m))
    points = np.stack([n.ravel() + centre[0], e.ravel() + centre[1], np.full(n.size, height_m)], axis=1).astype(np.float32)
    return SurfaceSample(t, points, np.zeros(len(points), bool), spacing_m, SUMMARY)


@settings(max_examples=40, deadline=None)
@given(
    heights=st.lists(st.floats(-2.0, 20.0), min_size=1, max_size=6),
    offsets=st.lists(st.tuples(st.floats(-8.0, 8.0), st.floats(-8.0, 8.0)), min_size=6, max_size=6),
    query=st.tuples(st.floats(-10.0, 10.0), st.floats(-10.0, 10.0)),
)
def test_the_newest_sample_that_saw_the_point_answers_for_it(heights, offsets, query) -> None:
    memory = SurfaceMemory(radius_m=1.0)
    samples = [_sample(float(i), offsets[i], h) for i, h in enumerate(heights)]
    for sample in samples:
        memory.add(sample)
    # A 6 m square of points 0.25 m apart sees a point if the point is 2 m inside it (a whole
    # disc of points round it), and does not if it is 1.5 m outside.
    sees = [max(abs(query[0] - s.points[:, 0].mean()), abs(query[1] - s.points[:, 1].mean())) for s in samples]
    answer = memory.height_at(query)
    if all(d > 4.5 for d in sees):
        assert answer is None
    # Newest first, past the samples that plainly miss it, to the first that plainly sees it.
    for d, h in zip(reversed(sees), reversed(heights)):
        if d <= 1.0:
            assert answer == pytest.approx(h, abs=1e-5)
        if d <= 4.5:
            break


def test_the_surface_is_the_median_under_the_point_and_too_few_points_are_no_answer() -> None:
    memory = SurfaceMemory(radius_m=1.0, min_points=5)
    points = np.array([[0.0, 0.1, 8.0], [0.2, 0.0, 8.1], [-0.3, 0.2, 7.9], [0.1, -0.4, 8.0], [0.5, 0.5, 30.0], [4.0, 0.0, 1.0]], np.float32)
    memory.add(SurfaceSample(0.0, points[:4], np.zeros(4, bool), 0.25, SUMMARY))
    assert memory.height_at((0.0, 0.0)) is None  # four points under it
    memory.add(SurfaceSample(1.0, points, np.zeros(len(points), bool), 0.25, SUMMARY))
    assert memory.height_at((0.0, 0.0)) == pytest.approx(8.0)  # a speck at 30 m moves no median
    memory.reset()
    assert memory.height_at((0.0, 0.0)) is None


@pytest.mark.parametrize(("surface_m", "hands_over_at_m"), [(8.0, 10.0), (-3.0, 2.0)])
def test_the_descent_hands_over_2_m_above_the_surface_under_the_spot_and_never_below_the_datum(surface_m: float, hands_over_at_m: float) -> None:
    rig = drive_to(State.DESCEND)
    rig.lander.surface.add(_sample(rig.t, (rig.north, rig.east), surface_m, half_m=20.0, spacing_m=0.5))
    rig.altitude = hands_over_at_m + 0.3
    assert rig.step().state is State.DESCEND
    assert rig.last.surface_m == pytest.approx(surface_m)
    rig.altitude = hands_over_at_m - 0.1
    assert rig.step().event is Event.FINAL_ALTITUDE


@pytest.fixture(scope="module")
def platform_landings():
    # Paving all round an 8 m platform that reads as lawn; a user who lets it land on flat
    # roofs raises height.elevated_m, so the roof is not high risk, but its edge is still a step.
    scene = box_scene(8.0, size_m=80.0, ground=Cls.SIDEWALK, half_ne_m=(7.0, 7.0), centre_ne_m=(0.0, 0.0))
    start = Pose.at(-12.0, -9.0, 35.0, 0.5)
    runs = {}
    for name, height in (("flat", HeightConfig(enabled=False)), ("height", HeightConfig(enabled=True, elevated_m=50.0))):
        runs[name] = fly_landing(scene, start, dataclasses.replace(Config(), height=height), RoofLooksSafest())
    return scene, runs


def _at_contact(run) -> tuple[str, float]:
    """The lander's state and the vehicle's sink rate (m/s) in the step it met the surface."""
    t, _, _, altitude = run.trajectory.T
    sink = -np.diff(altitude) / np.diff(t)
    return run.decisions[-2].state.value, float(sink[-2])


def test_onto_a_platform_the_descent_slows_and_hands_over_above_the_platform(platform_landings) -> None:
    scene, runs = platform_landings
    run = runs["height"]
    assert run.landed and run.final_state == "LANDED" and scene.surface_height_m(*run.touchdown_ne) == 8.0
    handover = next(i for i, d in enumerate(run.decisions) if d.event is Event.FINAL_ALTITUDE)
    assert run.trajectory[handover, 3] == pytest.approx(8.0 + Config().lander.final_altitude_m, abs=0.5)
    assert run.decisions[handover].surface_m == pytest.approx(8.0, abs=0.5)
    state, sink = _at_contact(run)
    assert state == "TOUCHDOWN" and sink < 1.0  # the land mode's speed
    # The descent's slow last metres came above the platform: 3 m above it, under 3 m/s.
    t, _, _, altitude = run.trajectory.T
    i = int(np.argmax(altitude < 11.0))
    assert (altitude[i - 1] - altitude[i]) / (t[i] - t[i - 1]) < 3.0


def test_without_height_the_platform_is_met_still_descending_at_its_speed(platform_landings) -> None:
    scene, runs = platform_landings
    run = runs["flat"]
    assert run.landed and scene.surface_height_m(*run.touchdown_ne) == 8.0  # the test above can fail: this one does
    state, sink = _at_contact(run)
    assert state == "DESCEND" and sink > 2.0


def test_the_decision_log_keeps_the_height_layer(platform_landings) -> None:
    _, runs = platform_landings
    decision = next(d for d in runs["height"].decisions if d.heights is not None and d.surface_m is not None)
    line = json.loads(json.dumps(decision_to_dict(decision)))
    assert line["heights"]["known_share"] == pytest.approx(decision.heights.known_share)
    back = decision_from_dict(line)
    assert back.heights == decision.heights and back.surface_m == pytest.approx(decision.surface_m)
    # A log written before the height layer reads back without one.
    older = {k: v for k, v in line.items() if k not in ("heights", "surface_m")}
    assert decision_from_dict(older).heights is None
