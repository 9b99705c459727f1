"""The paper's metrics on hand-built risk maps with known answers, and as properties."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from riskland.evaluation.metrics import high_risk, high_risk_iou, metric_pose, touchdown_metrics, view_in_metric_camera
from riskland.geometry import CameraModel, Pose
from riskland.risk.memory import UNKNOWN

GSD = 0.1  # m per pixel
SIZE = 101  # odd: the touchdown point is the centre pixel (50, 50)


def with_hazards(*offsets_m: tuple[float, float], level: int = 4) -> np.ndarray:
    risk = np.zeros((SIZE, SIZE), np.uint8)
    for dx, dy in offsets_m:
        risk[50 + round(dy / GSD), 50 + round(dx / GSD)] = level
    return risk


def metrics(risk: np.ndarray):  # type: ignore[no-untyped-def]
    return touchdown_metrics(high_risk(risk, 3), GSD)


def test_one_hazard_pixel_at_0_8_m_is_a_w1_warning_on_a_success() -> None:
    m = metrics(with_hazards((0.8, 0.0)))
    assert m.success and m.w1 and not m.w2
    assert m.proximity_m == pytest.approx(0.8) and not m.proximity_capped


def test_a_hazard_within_half_a_metre_is_a_failure() -> None:
    m = metrics(with_hazards((0.0, -0.4)))
    assert not m.success and m.w1 and m.proximity_m == pytest.approx(0.4)


def test_a_hazard_at_1_5_m_is_a_w2_warning() -> None:
    m = metrics(with_hazards((0.9, 1.2)))  # 1.5 m away
    assert m.success and m.w2 and not m.w1 and m.proximity_m == pytest.approx(1.5)


def test_the_labels_name_the_nearest_hazard_and_no_labels_name_none() -> None:
    risk = with_hazards((0.3, 0.0))  # a person 0.3 m away, a building 1.2 m away
    risk[50, 50 - 12] = 4
    classes = np.full((SIZE, SIZE), 3, np.uint8)
    classes[50, 53], classes[50, 38] = 9, 6
    assert touchdown_metrics(high_risk(risk, 3), GSD, classes=classes).nearest_class == 9
    assert metrics(risk).nearest_class is None
    assert touchdown_metrics(np.zeros((SIZE, SIZE), bool), GSD, classes=classes).nearest_class is None


def test_below_gamma_r_is_not_high_risk() -> None:
    m = metrics(with_hazards((0.0, 0.0), level=2))
    assert m.success and m.proximity_capped and not (m.w1 or m.w2) and m.risk_pct == 0.0


def test_with_nothing_in_view_the_proximity_is_the_views_reach_and_flagged() -> None:
    m = metrics(np.zeros((SIZE, SIZE), np.uint8))
    assert m.proximity_capped and m.proximity_m == pytest.approx(50.5 * GSD)


def test_ground_outside_the_scene_counts_as_high_risk() -> None:
    risk = np.zeros((SIZE, SIZE), np.uint8)
    risk[:, 60:] = UNKNOWN
    m = metrics(risk)
    assert m.proximity_m == pytest.approx(1.0) and m.w2


def test_risk_pct_is_the_high_share_of_the_2_m_circle() -> None:
    risk = np.zeros((SIZE, SIZE), np.uint8)
    risk[:, 51:] = 4  # the east half, less the centre column
    m = metrics(risk)
    ys, xs = np.mgrid[0:SIZE, 0:SIZE]
    circle = np.hypot(xs - 50, ys - 50) * GSD <= 1.0
    assert m.risk_pct == pytest.approx(100 * (risk[circle] >= 3).mean())
    assert 45 < m.risk_pct < 50


@settings(max_examples=50, deadline=None)
@given(st.floats(0.1, 4.5), st.floats(0, 2 * math.pi))
def test_proximity_is_the_distance_to_a_lone_hazard_within_a_pixel(distance: float, bearing: float) -> None:
    dx, dy = distance * math.cos(bearing), distance * math.sin(bearing)
    m = metrics(with_hazards((dx, dy)))
    assert abs(m.proximity_m - distance) <= GSD * 0.71
    assert m.success == (m.proximity_m > 0.5) and m.w1 == (m.proximity_m < 1.0)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.tuples(st.floats(-4.5, 4.5), st.floats(-4.5, 4.5)), min_size=1, max_size=6))
def test_more_hazards_never_bring_the_nearest_further(points: list[tuple[float, float]]) -> None:
    fewer = metrics(with_hazards(*points[:1]))
    more = metrics(with_hazards(*points))
    assert more.proximity_m <= fewer.proximity_m and more.risk_pct >= fewer.risk_pct


def test_iou_counts_agreement_on_high_risk_only() -> None:
    a, b = np.zeros((4, 4), bool), np.zeros((4, 4), bool)
    assert high_risk_iou(a, b) is None
    a[0, :2] = True
    b[0, 1:3] = True
    assert high_risk_iou(a, b) == pytest.approx(1 / 3)
    where = np.zeros((4, 4), bool)
    where[0, 1] = True
    assert high_risk_iou(a, b, where) == 1.0


def test_the_vehicles_view_lands_in_the_metric_camera_where_the_ground_is() -> None:
    camera = CameraModel()
    vehicle = Pose.at(3.0, -2.0, 12.0, 0.4)
    metric = metric_pose(vehicle)
    assert (metric.north_m, metric.east_m, metric.altitude_m, metric.yaw_rad) == (3.0, -2.0, 30.0, 0.4)
    seen = np.zeros((camera.height_px, camera.width_px), bool)
    spot_ne = np.array([4.0, -1.0])  # a hazard on the ground, 1.4 m from below the vehicle
    u, v = np.rint(camera.ground_to_image(vehicle, spot_ne)).astype(int)
    seen[v - 3 : v + 4, u - 3 : u + 4] = True
    warped, covered = view_in_metric_camera(seen, camera, vehicle, metric)
    rows, cols = np.nonzero(warped)
    centre = np.array([cols.mean(), rows.mean()])
    assert np.linalg.norm(centre - camera.ground_to_image(metric, spot_ne)) < 1.0
    # From 12 m the view covers (12/30)² of C_M's image.
    assert covered.mean() == pytest.approx((12 / 30) ** 2, rel=0.05)
