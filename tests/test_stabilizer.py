import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from riskland.config import StabilizerConfig
from riskland.geometry import CameraModel
from riskland.risk.stabilizer import Stabilizer, tau_px

VEHICLE = np.array([0.0, 0.0])


def test_the_mean_is_over_the_last_n_candidates() -> None:
    stabilizer = Stabilizer(StabilizerConfig(window=3, average="mean", consistency_steps=1, tau_m=1.0))
    for candidate in ([9, 0], [0, 0], [3, 0], [6, 0]):
        result = stabilizer.update(np.array(candidate, float), VEHICLE)
    assert result.mean_ne == pytest.approx((3.0, 0.0))
    assert result.distance_m == pytest.approx(3.0)


@pytest.mark.parametrize("average", ["median", "medoid"])
def test_a_candidate_that_flickers_to_a_far_spot_does_not_move_a_robust_average(average: str) -> None:
    """One frame in ten choosing a spot 12 m away drags the mean 1.2 m, past τ: the count
    restarts and the vehicle never descends (found flying the network over deathCircle_video2)."""
    robust = Stabilizer(StabilizerConfig(window=10, average=average, consistency_steps=10, tau_m=1.0))
    mean = Stabilizer(StabilizerConfig(window=10, average="mean", consistency_steps=10, tau_m=1.0))
    rng = np.random.default_rng(3)
    for i in range(40):
        candidate = np.array([12.0, 0.0]) if i % 10 == 9 else rng.normal(0.0, 0.2, 2)
        kept, dragged = robust.update(candidate, VEHICLE), mean.update(candidate, VEHICLE)
    assert kept.distance_m < 0.5 and kept.consistent
    assert not dragged.consistent


@given(st.lists(st.tuples(st.floats(-50, 50), st.floats(-50, 50)), min_size=1, max_size=12), st.sampled_from(["median", "medoid", "mean"]))
def test_every_average_lies_within_the_candidates_bounds(points: list[tuple[float, float]], average: str) -> None:
    stabilizer = Stabilizer(StabilizerConfig(window=12, average=average, consistency_steps=1, tau_m=1.0))
    for p in points:
        result = stabilizer.update(np.array(p), VEHICLE)
    lo, hi = np.min(points, axis=0), np.max(points, axis=0)
    assert np.all(np.array(result.mean_ne) >= lo - 1e-9) and np.all(np.array(result.mean_ne) <= hi + 1e-9)
    if average == "medoid":
        assert result.mean_ne in [tuple(map(float, p)) for p in points]  # always a spot that was chosen


def test_descent_is_allowed_only_after_m_consistent_steps() -> None:
    stabilizer = Stabilizer(StabilizerConfig(window=1, consistency_steps=4, tau_m=1.0))
    results = [stabilizer.update(np.array([0.2, 0.1]), VEHICLE) for _ in range(5)]
    assert [r.count for r in results] == [1, 2, 3, 4, 5]
    assert [r.consistent for r in results] == [False, False, False, True, True]


def test_the_count_resets_when_the_mean_leaves_tau() -> None:
    stabilizer = Stabilizer(StabilizerConfig(window=1, consistency_steps=2, tau_m=1.0))
    for _ in range(3):
        stabilizer.update(np.array([0.5, 0.0]), VEHICLE)
    far = stabilizer.update(np.array([1.0, 0.0]), VEHICLE)  # ‖p̄ − c‖ = τ is not < τ
    assert far.count == 0 and not far.consistent
    assert stabilizer.update(np.array([0.0, 0.0]), VEHICLE).count == 1


def test_an_unsafe_spot_breaks_consistency() -> None:
    stabilizer = Stabilizer(StabilizerConfig(window=1, consistency_steps=1, tau_m=1.0))
    assert stabilizer.update(np.zeros(2), VEHICLE).consistent
    assert not stabilizer.update(np.zeros(2), VEHICLE, acceptable=False).consistent


def test_reset_clears_the_window_and_the_count() -> None:
    stabilizer = Stabilizer(StabilizerConfig(window=5, consistency_steps=1, tau_m=1.0))
    stabilizer.update(np.array([50.0, 0.0]), VEHICLE)
    stabilizer.reset()
    result = stabilizer.update(np.zeros(2), VEHICLE)
    assert result.mean_ne == (0.0, 0.0) and result.count == 1


@given(st.floats(0.1, 5.0), st.floats(1.0, 100.0))
def test_tau_in_pixels_grows_as_the_vehicle_descends(tau_m: float, altitude: float) -> None:
    camera = CameraModel()
    assert tau_px(camera, tau_m, altitude) == pytest.approx(tau_m / camera.gsd_m(altitude))
    assert tau_px(camera, tau_m, altitude / 2) == pytest.approx(2 * tau_px(camera, tau_m, altitude))
