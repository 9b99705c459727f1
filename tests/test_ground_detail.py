"""The ground's texture below a scene image's resolution (`emulation/ground_detail.py`): absent
while the camera's pixels are as coarse as the scene's, fixed to the ground below that, only in
the octaves the photo cannot hold, left off water, and what the odometry follows in the last
metres over plain paving."""

from __future__ import annotations

import csv
import dataclasses
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from riskland.emulation.ground_detail import CONTRAST, OCTAVES, GroundDetail
from riskland.emulation.scene import Scene, SceneError, load_scene
from riskland.emulation.scene_camera import SceneCamera
from riskland.emulation.synthetic import SyntheticSpec, generate_scene
from riskland.geometry import CameraModel, Pose
from riskland.perception.classes import Cls
from riskland.perception.visual_odometry import VisualOdometry

CAMERA = CameraModel()
SCENE = generate_scene(0, SyntheticSpec(pedestrians=0, moving_cars=0, bikes=0))
PLAIN = dataclasses.replace(SCENE, detail_contrast=0.0)


def altitude_for(gsd_m: float) -> float:
    return gsd_m / CAMERA.gsd_m(1.0)


def test_a_view_as_coarse_as_the_scene_is_the_photo_alone() -> None:
    pose = Pose(3.0, -2.0, -altitude_for(1.05 * SCENE.metres_per_pixel), 0.05, -0.03, 0.7)
    assert np.array_equal(SceneCamera(SCENE, CAMERA).render(pose, 0.0).image, SceneCamera(PLAIN, CAMERA).render(pose, 0.0).image)


def test_low_down_the_texture_is_fixed_to_the_ground() -> None:
    """The same ground points seen from two poses (moved, turned, tilted) carry the same detail."""
    detail = GroundDetail(SCENE.grid)
    altitude = altitude_for(SCENE.metres_per_pixel / 6)
    first, second = Pose(0.0, 0.0, -altitude, 0.0, 0.0, 0.0), Pose(0.4, -0.3, -altitude, 0.03, -0.02, 0.5)
    rng = np.random.default_rng(0)
    points = rng.uniform(-0.4 * altitude, 0.4 * altitude, (400, 2))
    seen = []
    for pose in (first, second):
        factor = detail.factor(CAMERA, pose)
        assert factor is not None
        px = CAMERA.ground_to_image(pose, points).astype(np.float32)
        seen.append(cv2.remap(factor, px[:, :1], px[:, 1:], cv2.INTER_LINEAR)[:, 0])
    assert np.corrcoef(*seen)[0, 1] > 0.95
    assert np.std(seen[0]) > 0.5 * CONTRAST


@pytest.mark.parametrize("level", range(OCTAVES))
def test_each_octave_carries_the_same_contrast(level: int) -> None:
    """Scale-invariant: level L of the mip-map (texels 2^L the finest) holds OCTAVES − L octaves
    of CONTRAST each, and is periodic (a tile)."""
    tile = GroundDetail(SCENE.grid).levels[level]
    assert float(tile.std()) == pytest.approx(CONTRAST * math.sqrt(OCTAVES - level), rel=0.06)
    assert abs(float(tile.mean())) < 1e-6
    assert np.abs(tile[0] - tile[-1]).mean() < np.abs(tile[0] - tile[tile.shape[0] // 2]).mean()


def test_the_texture_grows_as_the_camera_descends_and_never_pops() -> None:
    detail = GroundDetail(SCENE.grid)
    spreads = []
    for altitude in np.linspace(altitude_for(SCENE.metres_per_pixel), altitude_for(detail.finest_m), 40):
        factor = detail.factor(CAMERA, Pose.at(0.0, 0.0, float(altitude)))
        spreads.append(0.0 if factor is None else float(factor.std()))
    assert spreads[0] == 0.0 and spreads[-1] > CONTRAST
    assert np.all(np.diff(spreads) > -0.002) and np.max(np.diff(spreads)) < 0.01


def test_it_adds_only_what_the_photo_cannot_hold() -> None:
    """Blurred to the scene's own resolution, a detailed view is the plain one."""
    pose = Pose.at(1.0, 2.0, altitude_for(SCENE.metres_per_pixel / 4), 0.3)
    detailed, plain = (SceneCamera(s, CAMERA).render(pose, 0.0).image.astype(np.float32) for s in (SCENE, PLAIN))
    assert float(np.abs(detailed - plain).mean()) > 2.0
    coarse = [cv2.GaussianBlur(v, (0, 0), 4.0) for v in (detailed, plain)]  # σ of one scene pixel
    assert float(np.abs(coarse[0] - coarse[1]).mean()) < 0.5


def test_water_stays_plain() -> None:
    n = 600
    labels = np.full((n, n), int(Cls.PAVED), np.uint8)
    labels[:, : n // 2] = Cls.WATER  # the west half
    scene = Scene("shore", np.full((n, n, 3), 120, np.uint8), 0.05, labels)
    view = SceneCamera(scene, CAMERA).render(Pose.at(0.0, 0.0, 3.0), 0.0)
    water, paving = view.labels == Cls.WATER, view.labels == Cls.PAVED
    assert water.sum() > 1000 and paving.sum() > 1000
    assert np.all(view.image[water] == 120)
    assert float(view.image[paving].std()) > 3.0


def test_a_manifest_sets_the_contrast_and_a_wrong_one_is_a_named_error(tmp_path) -> None:
    scene = Scene("lot", np.full((100, 100, 3), 120, np.uint8), 0.05, detail_contrast=0.02)
    assert load_scene(scene.save(tmp_path / "lot")).detail_contrast == 0.02
    with pytest.raises(SceneError, match="detail_contrast must be within 0..0.3"):
        Scene("lot", np.full((100, 100, 3), 120, np.uint8), 0.05, detail_contrast=0.5)


def test_in_the_last_metres_over_plain_paving_the_odometry_follows_the_grain() -> None:
    """Paving whose photo holds only broad stains (no corner finer than 20 cm): descending from
    8 m to 1.5 m while drifting, the odometry holds to within 2% of the way flown with the
    ground's fine texture, and without it (a surface plain at every scale) it loses the ground."""
    n = 800
    rng = np.random.default_rng(1)
    stains = cv2.GaussianBlur(rng.normal(0.0, 1.0, (n, n)).astype(np.float32), (0, 0), 4.0)
    grey = np.clip(128 + 6 * stains / stains.std(), 0, 255).astype(np.uint8)
    paving = Scene("paving", cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR), 0.05, np.full((n, n), int(Cls.PAVED), np.uint8))
    errors, oks = {}, {}
    for contrast in (CONTRAST, 0.0):
        camera = SceneCamera(dataclasses.replace(paving, detail_contrast=contrast), CAMERA)
        odometry = VisualOdometry(CAMERA)
        odometry.reset(0.0, 0.0)
        steps, truth = [], []
        for i in range(65):
            t = i / 10
            ne = np.array([0.05 * i, -0.03 * i])
            pose = Pose(float(ne[0]), float(ne[1]), -(8.0 - 0.1 * i), 0.02 * math.sin(t), 0.02 * math.cos(t), 0.3)
            steps.append(odometry.update(camera.render(pose, t).image, t, pose))
            truth.append(ne)
        errors[contrast] = float(np.hypot(*(steps[-1].position_ne - truth[-1])))
        oks[contrast] = sum(s.ok for s in steps[1:]) / (len(steps) - 1)
        flown = float(np.sum(np.hypot(*np.diff(np.array(truth), axis=0).T)))
    assert oks[CONTRAST] > 0.95 and errors[CONTRAST] <= 0.02 * flown, (oks, errors, flown)
    assert oks[0.0] < 0.5, oks


REPO = Path(__file__).resolve().parents[1]
SEMANTIC_DRONE = REPO.parent / "shared" / "data" / "semantic_drone"


def octave_contrasts(image: np.ndarray, where: np.ndarray, octaves: int) -> list[float] | None:
    """The brightness's standard deviation in each octave (finest first), as a share of the
    local mean, over `where` (eroded clear of its edges); None where too little is left."""
    luminance = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY).astype(np.float32)
    inside = cv2.erode(where.astype(np.uint8), np.ones((33, 33), np.uint8)) > 0
    if inside.sum() < 5000:
        return None
    mean = np.maximum(cv2.GaussianBlur(luminance, (0, 0), 16), 1.0)
    out, previous = [], luminance
    for k in range(octaves):
        blurred = cv2.GaussianBlur(luminance, (0, 0), 2.0 ** k)
        out.append(float(np.std(((previous - blurred) / mean)[inside])))
        previous = blurred
    return out


@pytest.mark.skipif(not SEMANTIC_DRONE.is_dir(), reason="needs ../shared/data/semantic_drone (the Semantic Drone Dataset sample)")
def test_the_contrast_is_real_pavings() -> None:
    """Real paved areas, 5-30 m up, each frame at its own scale: from 1 to 16 cm every octave
    holds about CONTRAST (scale invariance, which the detail assumes, holds there too)."""
    scales = {row["stem"]: float(row["metres_per_pixel"]) for row in csv.DictReader(open(REPO / "datasets" / "semantic_drone_scales.csv"))}
    by_scale: dict[int, list[float]] = {}
    for stem, gsd in scales.items():
        image = cv2.imread(str(next((SEMANTIC_DRONE / "images").glob(f"{stem}.*"))))
        mask = cv2.imread(str(next((SEMANTIC_DRONE / "masks").glob(f"{stem}.*"))), cv2.IMREAD_UNCHANGED)
        contrasts = octave_contrasts(image, mask == 1, 5)  # 1: paved-area
        for k, c in list(enumerate(contrasts or []))[1:]:  # a frame's finest octave holds its noise too
            octave_m = gsd * 2.0 ** k
            if 0.01 <= octave_m < 0.16:
                by_scale.setdefault(int(math.log2(octave_m / 0.01)), []).append(c)
    assert sorted(by_scale) == [0, 1, 2, 3] and all(len(v) >= 5 for v in by_scale.values())
    for contrasts in by_scale.values():
        assert float(np.median(contrasts)) == pytest.approx(CONTRAST, rel=0.2)
