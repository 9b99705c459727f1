import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from riskland.config import SelectionConfig
from riskland.risk.selection import SpotSelector

SHAPE = (90, 160)


def _field_with_safe_spots(*spots: tuple[int, int]) -> np.ndarray:
    field = np.full(SHAPE, 4.0, np.float32)
    for u, v in spots:
        field[v - 3 : v + 4, u - 3 : u + 4] = 0.0
    return field


def test_the_best_spot_is_the_safe_ground_not_the_point_below() -> None:
    best = SpotSelector(SelectionConfig(beta_per_m=0.05)).select(_field_with_safe_spots((140, 15)), (80, 45), 0.1)[0]
    assert (best.u_px, best.v_px) == (137, 18)  # the safe patch's corner nearest the vehicle
    assert best.risk == 0.0


def test_of_two_equally_safe_spots_the_nearer_wins() -> None:
    field = _field_with_safe_spots((20, 45), (130, 45))
    assert SpotSelector(SelectionConfig()).select(field, (100, 45), 0.1)[0].u_px == 127
    assert SpotSelector(SelectionConfig()).select(field, (40, 45), 0.1)[0].u_px == 23


def test_beta_trades_risk_against_distance() -> None:
    field = np.full(SHAPE, 1.0, np.float32)
    field[40:50, 150:156] = 0.0  # a little safer, 12 m away
    near = SpotSelector(SelectionConfig(beta_per_m=0.0)).select(field, (10, 45), 0.1)[0]
    far = SpotSelector(SelectionConfig(beta_per_m=1.0)).select(field, (10, 45), 0.1)[0]
    assert near.u_px >= 150  # risk only: the safer spot, however far
    assert (far.u_px, far.v_px) == (10, 45)  # a metre costs more than the risk saved


def test_alternatives_are_distinct_separated_and_no_better_than_the_best() -> None:
    field = _field_with_safe_spots((20, 20), (80, 70), (140, 20), (140, 75))
    config = SelectionConfig(alternatives=3, separation_m=3.0)
    spots = SpotSelector(config).select(field, (80, 45), 0.1)
    assert len(spots) == 4
    costs = [s.cost for s in spots]
    assert costs == sorted(costs)
    points = np.array([(s.u_px, s.v_px) for s in spots], float)
    gaps = np.linalg.norm(points[:, None] - points[None], axis=-1)[np.triu_indices(4, 1)]
    assert gaps.min() * 0.1 >= 3.0
    assert all(s.risk == 0.0 for s in spots)  # each one found a different safe patch


def test_fewer_alternatives_when_the_view_has_no_room_for_them() -> None:
    spots = SpotSelector(SelectionConfig(alternatives=16, separation_m=50.0)).select(np.zeros(SHAPE, np.float32), (80, 45), 0.1)
    assert 1 <= len(spots) < 17


@given(st.integers(-40, 200), st.integers(-40, 130), st.floats(0.01, 1.0))
def test_the_distance_term_is_metres_to_the_point_below(u0: int, v0: int, gsd: float) -> None:
    selector = SpotSelector(SelectionConfig(alpha=0.0, beta_per_m=1.0))
    cost = selector.cost(np.zeros(SHAPE, np.float32), (u0, v0), gsd)
    uc, vc = min(max(u0, 0), SHAPE[1] - 1), min(max(v0, 0), SHAPE[0] - 1)  # clamped into view
    vs, us = np.mgrid[: SHAPE[0], : SHAPE[1]]
    np.testing.assert_allclose(cost, np.hypot(us - uc, vs - vc) * gsd, rtol=1e-5, atol=1e-5)


def test_cost_is_alpha_risk_plus_beta_distance() -> None:
    field = np.random.default_rng(1).random(SHAPE).astype(np.float32) * 4
    selector = SpotSelector(SelectionConfig(alpha=2.0, beta_per_m=0.5))
    cost = selector.cost(field, (0, 0), 0.2)
    vs, us = np.mgrid[: SHAPE[0], : SHAPE[1]]
    np.testing.assert_allclose(cost, 2.0 * field + 0.5 * 0.2 * np.hypot(us, vs), rtol=1e-5)
    best = selector.select(field, (0, 0), 0.2)[0]
    assert best.cost == pytest.approx(float(cost.min()), rel=1e-6)


def test_hysteresis_keeps_the_current_spot_against_a_barely_better_one() -> None:
    field = _field_with_safe_spots((30, 45), (130, 45))
    field[42:49, 127:134] = 0.0
    field[42:49, 27:34] = 0.05  # the current spot: a hair riskier
    selector = SpotSelector(SelectionConfig(beta_per_m=0.0, switch_margin=0.15))
    assert selector.select(field, (80, 45), 0.1)[0].u_px >= 127  # no current spot: plain argmin
    kept = selector.select(field, (80, 45), 0.1, keep_px=(30, 45), keep_radius_m=1.0)[0]
    assert 27 <= kept.u_px <= 33
    field[42:49, 27:34] = 0.5  # now clearly worse than the other: switch
    assert selector.select(field, (80, 45), 0.1, keep_px=(30, 45), keep_radius_m=1.0)[0].u_px >= 127


def test_zero_margin_is_the_papers_plain_argmin() -> None:
    field = _field_with_safe_spots((30, 45), (130, 45))
    field[42:49, 27:34] = 0.05
    selector = SpotSelector(SelectionConfig(beta_per_m=0.0, switch_margin=0.0))
    assert selector.select(field, (80, 45), 0.1, keep_px=(30, 45))[0].u_px >= 127


@pytest.mark.parametrize("kept_risk, kept", [(0.9, True), (1.5, True), (1.6, False)])
def test_a_safe_current_spot_is_kept_against_any_cheaper_one(kept_risk: float, kept: bool) -> None:
    """The gates ping-pong: the lawn below the hovering vehicle reads 0.9, a lawn 10 m off reads
    0.3, and a margin of 0.15 hands the choice across at every arrival. Kept while it stays safe."""
    field = _field_with_safe_spots((30, 45), (130, 45))
    field[42:49, 27:34] = kept_risk
    field[42:49, 127:134] = 0.3
    selector = SpotSelector(SelectionConfig(beta_per_m=0.0, switch_margin=0.15))
    best = selector.select(field, (80, 45), 0.1, keep_px=(30, 45), keep_radius_m=1.0, keep_risk_max=1.5)[0]
    assert (27 <= best.u_px <= 33) is kept
    assert (best.u_px >= 127) is not kept


def test_without_a_risk_ceiling_the_margin_alone_decides() -> None:
    field = _field_with_safe_spots((30, 45), (130, 45))
    field[42:49, 27:34] = 0.9
    field[42:49, 127:134] = 0.3
    selector = SpotSelector(SelectionConfig(beta_per_m=0.0, switch_margin=0.15))
    assert selector.select(field, (80, 45), 0.1, keep_px=(30, 45), keep_radius_m=1.0)[0].u_px >= 127
