"""Height from motion: plane plus parallax on rendered pairs, its fusion into risk, and a landing
beside a building whose roof the segmenter takes for the safest ground in view."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from riskland.camera_view import CameraView
from riskland.config import Config, HeightConfig
from riskland.emulation.loop import fly_landing
from riskland.emulation.scene_camera import SceneCamera
from riskland.emulation.truth import touchdown_truth
from riskland.geometry import CameraModel, Pose
from riskland.perception.classes import Cls, load_risk_table, risk_lut
from riskland.perception.height_cue import HeightCue, height_risk
from riskland.perception.parallax import HeightEstimate
from riskland.risk.memory import UNKNOWN
from scenes25d import BOX_M, box_scene, true_heights

CAMERA = CameraModel()


def pair_estimate(scene, before: Pose, after: Pose, config: HeightConfig = HeightConfig()) -> tuple[HeightEstimate, np.ndarray]:
    camera = SceneCamera(scene, CAMERA)
    cue = HeightCue(config, CAMERA)
    cue.update(camera.render(before, 0.0).image, before, 0.0)
    view = camera.render(after, 0.5)
    return cue.update(view.image, after, 0.5), true_heights(view.depth_m, CAMERA, after)


def test_the_parallax_recovers_a_box_height_on_a_rendered_pair() -> None:
    scene = box_scene(half_ne_m=(4.0, 5.0))
    estimate, truth = pair_estimate(scene, Pose.at(-1.5, 1.0, 30.0, 0.3), Pose.at(1.5, 1.5, 30.0, 0.3))
    top, ground = np.isclose(truth, BOX_M), truth < 0.05
    known_top = top & estimate.known
    assert known_top.sum() > 0.7 * top.sum()
    # The flow's smoothing pulls the top's edges towards the ground: the median reads 0.2-0.3 m low.
    assert abs(np.median(estimate.height_m[known_top]) - BOX_M) < 0.4
    assert (estimate.height_m[known_top] >= 2.0).mean() > 0.95
    known_ground = ground & estimate.known
    assert known_ground.sum() > 0.6 * ground.sum()
    assert abs(np.median(estimate.height_m[known_ground])) < 0.1
    assert (estimate.height_m[known_ground] >= 1.0).mean() < 0.03
    assert estimate.baseline_m == pytest.approx(np.hypot(3.0, 0.5))


def test_a_pure_descent_has_no_height_at_the_centre_of_the_view() -> None:
    scene = box_scene(0.0)
    estimate, _ = pair_estimate(scene, Pose.at(3.0, 4.0, 34.0), Pose.at(3.0, 4.0, 30.0))
    c = estimate.known[150:210, 290:350]
    assert c.mean() < 0.05  # no parallax there: an honest unknown
    assert estimate.known[:, :40].mean() > 0.5  # the edges move radially and are measured


@pytest.mark.parametrize(("baseline_ne", "shift_px"), [((0.005, 0.0), (0, 3)), ((0.005, 0.0), (0, -8)), ((0.0, 0.005), (-3, 0))])
def test_a_hovering_camera_reads_no_flow_error_as_a_point_just_under_it(baseline_ne, shift_px) -> None:
    # 5 mm apart, and the frame 3-8 px off along the motion (a flow's error, a mover filling the
    # view): without a ceiling, 98% of the frame read 19.4-20.6 m under a camera at 20 m, σ < 0.5 m.
    scene = box_scene()
    before, after = Pose.at(0.0, 0.0, 20.0), Pose.at(*baseline_ne, 20.0)
    image = SceneCamera(scene, CAMERA).render(before, 0.0).image
    shifted = cv2.warpAffine(image, np.float32([[1, 0, shift_px[0]], [0, 1, shift_px[1]]]), (image.shape[1], image.shape[0]), borderMode=cv2.BORDER_REFLECT)
    cue = HeightCue(HeightConfig(), CAMERA)
    cue.update(image, before, 0.0)
    assert cue.update(shifted, after, 0.5).known_share == 0.0


def test_the_first_frame_has_no_height() -> None:
    cue = HeightCue(HeightConfig(), CAMERA)
    estimate = cue.update(np.zeros((360, 640, 3), np.uint8), Pose.at(0.0, 0.0, 30.0), 0.0)
    assert estimate.known_share == 0.0


def _estimate(height: np.ndarray) -> HeightEstimate:
    return HeightEstimate(height.astype(np.float32), np.where(np.isfinite(height), 0.1, np.inf).astype(np.float32), 3.0, 0.0)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(0.0, 1.0))
def test_an_unknown_height_changes_no_risk(seed: int, unknown_share: float) -> None:
    rng = np.random.default_rng(seed)
    risk = rng.choice(np.array([0, 1, 2, 3, 4, UNKNOWN], np.uint8), size=(40, 64))
    # Heights in blocks of 8 px (0.64 m), as ground and what stands on it come; unknown anywhere.
    height = np.kron(rng.choice([0.0, 0.3, 2.5, 8.0], size=(5, 8)), np.ones((8, 8)))
    height[rng.random(risk.shape) < unknown_share] = np.nan
    config = HeightConfig(min_width_m=0.0)
    out = height_risk(risk, _estimate(height), config, 3, 0.08)
    unknown = np.isnan(height)
    np.testing.assert_array_equal(out[unknown], risk[unknown])
    np.testing.assert_array_equal(out[risk == UNKNOWN], UNKNOWN)
    assert ((out == risk) | (out == 3)).all() and (out[risk != UNKNOWN] >= risk[risk != UNKNOWN]).all()
    tall = (height >= config.elevated_m) & (risk != UNKNOWN)
    assert (out[tall] >= 3).all()
    assert height_risk(risk, _estimate(np.full(risk.shape, np.nan)), config, 3, 0.08) is risk


def test_a_speck_that_stands_up_is_taken_for_noise_and_a_wide_one_is_raised() -> None:
    height = np.zeros((60, 80))
    height[10, 10] = 5.0  # one pixel: 0.1 m
    height[30:50, 40:70] = 5.0  # 2 m × 3 m
    out = height_risk(np.zeros(height.shape, np.uint8), _estimate(height), HeightConfig(min_width_m=0.8), 3, 0.1)
    assert out[10, 10] == 0
    assert (out[32:48, 42:68] == 3).all()


def test_a_step_is_high_risk_and_level_ground_beside_it_not() -> None:
    height = np.zeros((40, 60))
    height[:, 30:] = 0.8  # a step under the elevated threshold, over step_m and its noise
    out = height_risk(np.zeros((40, 60), np.uint8), _estimate(height), HeightConfig(step_m=0.5, step_window_m=0.4, min_width_m=0.0), 3, 0.1)
    assert (out[:, 29:31] == 3).all()
    assert (out[:, :25] == 0).all() and (out[:, 35:] == 0).all()


class RoofLooksSafest:
    """The labels' risk, but a roof reads as lawn: the error that lands on a roof."""

    name = "roof read as lawn"

    def __init__(self) -> None:
        table = load_risk_table()
        table[Cls.BUILDING] = table[Cls.GRASS]
        self.lut = risk_lut(table)

    def risk(self, view: CameraView) -> np.ndarray:
        return cv2.LUT(view.labels, self.lut)


@pytest.fixture(scope="module")
def tall_building_landings():
    # Paving all round, and one 12 m building whose roof is the only ground that reads safe.
    scene = box_scene(12.0, size_m=80.0, ground=Cls.SIDEWALK, half_ne_m=(6.0, 6.0), centre_ne_m=(0.0, 0.0))
    start = Pose.at(-14.0, -10.0, 35.0, 0.5)  # beside it: the flight towards the roof is the baseline
    flat = dataclasses.replace(Config(), height=HeightConfig(enabled=False))
    with_height = dataclasses.replace(Config(), height=HeightConfig(enabled=True))
    return scene, {name: fly_landing(scene, start, config, RoofLooksSafest()) for name, config in (("flat", flat), ("height", with_height))}


def test_without_height_the_lander_takes_the_roof(tall_building_landings) -> None:
    scene, runs = tall_building_landings
    run = runs["flat"]
    assert run.landed and run.touchdown_ne is not None
    assert scene.surface_height_m(*run.touchdown_ne) == pytest.approx(12.0)  # the test can fail: without height it does


def test_with_height_a_landing_beside_a_tall_building_does_not_end_on_its_roof(tall_building_landings) -> None:
    scene, runs = tall_building_landings
    run = runs["height"]
    assert run.landed and run.touchdown_ne is not None and run.final_state == "LANDED"
    assert scene.surface_height_m(*run.touchdown_ne) == 0.0
    truth = touchdown_truth(scene, run.time_s or 0.0, run.touchdown_ne, risk_lut(load_risk_table()), 3)
    assert truth.nearest_hazard_m is None or truth.nearest_hazard_m > 0.5


def test_heights_come_every_few_frames_and_every_frame_is_kept_for_the_parallax() -> None:
    scene = box_scene()
    camera = SceneCamera(scene, CAMERA)
    cue = HeightCue(HeightConfig(every_frames=2), CAMERA)
    known = []
    for i in range(5):
        pose = Pose.at(-5.0 + 2.5 * i, 1.0, 30.0, 0.3)
        known.append(cue.update(camera.render(pose, i / 15).image, pose, i / 15).known_share > 0.3)
    assert known == [False, True, False, True, False]  # the first has no earlier frame
