"""The parallax heights on one real pair of Brighton Beach (../shared/data/brighton_beach), scored
against the survey's flat ground and tree crowns (evaluation/brighton.py). The floors sit below
what was measured (DJI_0026 from DJI_0025 at the command's defaults: flat ground 59% estimated,
0.1% of it ≥ 1 m; canopy 16% estimated, 0.3% of it < 1 m, 99.7% ≥ 2 m), so that a change that
loses the crowns or raises the ground fails."""

from __future__ import annotations

from pathlib import Path

import pytest

from riskland.camera.pose_table import read_pose_table
from riskland.cli.heights import SWEEP_HEIGHTS_M, VISIBLE_HEIGHT_M, WORK_WIDTH_PX
from riskland.evaluation import brighton
from riskland.perception.parallax import ParallaxParams, PinholeView

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "brighton_beach"
pytestmark = pytest.mark.skipif(not (DATA / "poses" / "riskland_poses.csv").is_file(), reason="../shared/data/brighton_beach is not beside this checkout")
NOW, THEN = "DJI_0026.jpg", "DJI_0025.jpg"


@pytest.fixture(scope="module")
def views() -> dict[str, PinholeView]:
    table = read_pose_table(DATA / "poses" / "riskland_poses.csv")
    return {r.image: PinholeView(r.K, r.R_world_from_camera, r.centre_m) for r in table.records}


def test_the_survey_and_the_frames_line_up(views: dict[str, PinholeView]) -> None:
    survey = brighton.load_survey(DATA, views)
    assert survey.tie_rms_m < 0.15  # the 18 cameras' local and UTM positions agree
    image = brighton.read_frame(survey, NOW)
    masks = brighton.reference_masks(survey, views[NOW], image)
    assert brighton.ortho_agreement(survey, views[NOW], image, masks) > 0.55  # 0.68 measured; ~0 a metre off
    assert masks.flat.mean() > 0.2 and masks.canopy.mean() > 0.05


def test_one_pair_meets_the_floors(views: dict[str, PinholeView]) -> None:
    params = ParallaxParams(work_width_px=WORK_WIDTH_PX, sweep_heights_m=SWEEP_HEIGHTS_M, visible_height_m=VISIBLE_HEIGHT_M)
    result = brighton.run_brighton(DATA, params, views, [(NOW, THEN)])
    s = result["pooled"]
    assert s["flat"] > 5000 and s["canopy"] > 1000
    assert s["flat_known_pct"] >= 45
    assert s["flat_elevated_pct"] <= 3
    assert s["canopy_known_pct"] >= 8
    assert s["canopy_low_pct"] <= 3
    assert s["canopy_high_pct"] >= 90
