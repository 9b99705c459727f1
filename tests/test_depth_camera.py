"""A depth camera's frames as heights: the rendered depth, its stereo noise, a recorded depth file."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from riskland.camera.depth_file import DepthFileError, read_depth_png, write_depth_png
from riskland.config import HeightConfig
from riskland.emulation.depth_camera import noisy_depth
from riskland.emulation.scene_camera import SceneCamera
from riskland.geometry import CameraModel, Pose
from riskland.perception.classes import Cls
from riskland.perception.depth_heights import StereoDepthModel, heights_from_depth
from riskland.perception.height_cue import HeightCue
from scenes25d import BOX_M, box_scene

CAMERA = CameraModel()
POSE = Pose(3.5, 3.0, -11.0, 0.05, -0.04, 0.6)  # 11 m up, over the 5 m box: all within range


@pytest.fixture(scope="module")
def view():
    return SceneCamera(box_scene(), CAMERA).render(POSE, 0.0)


def test_the_rendered_depth_gives_the_box_and_the_ground_their_heights(view) -> None:
    estimate = heights_from_depth(view.depth_m, CAMERA, POSE)
    roof, lawn = view.labels == Cls.BUILDING, view.labels == Cls.GRASS
    assert np.median(estimate.height_m[roof]) == pytest.approx(BOX_M, abs=1e-3)
    assert (np.abs(estimate.height_m[lawn]) < 1e-3).mean() > 0.995  # all but the walls' feet, as the renderer has them
    assert estimate.known.all()


def test_the_stereo_noise_grows_as_the_square_of_the_depth() -> None:
    rng = np.random.default_rng(0)
    model = StereoDepthModel()
    spread = []
    for z in (4.0, 8.0):
        depth = np.full((CAMERA.height_px, CAMERA.width_px), z, np.float32)
        spread.append(float(np.std(noisy_depth(depth, CAMERA, model, rng) - z)))
    assert spread[1] / spread[0] == pytest.approx(4.0, rel=0.05)
    assert spread[0] == pytest.approx(16.0 * model.disparity_sigma_px / (CAMERA.fx * model.baseline_m), rel=0.05)


def test_beyond_its_range_a_depth_camera_knows_no_height_and_changes_no_risk(view) -> None:
    far = noisy_depth(view.depth_m, CAMERA, StereoDepthModel(max_range_m=5.0), np.random.default_rng(0))
    assert (far == 0).all()  # everything is more than 5 m away: no depth, as the camera reports it
    assert not heights_from_depth(far, CAMERA, POSE).known.any()
    cue = HeightCue(HeightConfig(enabled=True, source="depth"), CAMERA)
    risk = np.ones((CAMERA.height_px, CAMERA.width_px), np.uint8)
    reading = cue.read(risk, view.image, POSE, 0.0, 3, far)
    np.testing.assert_array_equal(reading.risk, risk)
    assert reading.surface is None


def test_a_recorded_depth_file_raises_the_roof_to_high_risk(tmp_path) -> None:
    # 7 m up: the stereo pair's noise (σ_Z ∝ Z², 0.2 m on the lawn) stays well under the step rule's 0.5 m.
    pose = Pose(2.0, 3.0, -7.0, 0.05, -0.04, 0.6)
    view = SceneCamera(box_scene(), CAMERA).render(pose, 0.0)
    path = tmp_path / "depth-000.png"
    write_depth_png(path, noisy_depth(view.depth_m, CAMERA, StereoDepthModel(), np.random.default_rng(1)))
    depth = read_depth_png(path, (CAMERA.height_px, CAMERA.width_px))
    cue = HeightCue(HeightConfig(enabled=True, source="depth"), CAMERA)
    reading = cue.read(np.zeros(depth.shape, np.uint8), view.image, pose, 0.0, 3, depth)
    out, estimate = reading.risk, reading.estimate
    roof = view.labels == Cls.BUILDING
    lawn_clear = cv2.distanceTransform((~roof).astype(np.uint8), cv2.DIST_L2, 5) * CAMERA.gsd_m(7.0) > 0.6  # beyond the wall's step
    assert abs(np.median(estimate.height_m[roof]) - BOX_M) < 0.05
    assert (out[roof] == 3).mean() > 0.95 and (out[lawn_clear] == 0).mean() > 0.95


@pytest.mark.parametrize(
    "image, message",
    [(np.zeros((360, 640), np.uint8), "16-bit"), (np.zeros((360, 640, 3), np.uint16), "single-channel"), (np.zeros((90, 160), np.uint16), "160×90 px")],
)
def test_a_bad_depth_file_is_a_named_error(tmp_path, image, message) -> None:
    path = tmp_path / "bad.png"
    cv2.imwrite(str(path), image)
    with pytest.raises(DepthFileError, match=message) as err:
        read_depth_png(path, (360, 640))
    assert "bad.png" in str(err.value)
    with pytest.raises(DepthFileError, match="cannot read"):
        read_depth_png(tmp_path / "missing.png")
