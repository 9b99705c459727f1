"""The whole core in a loop with a point-mass vehicle: it must land on the known best spot."""

import math
from dataclasses import replace

import numpy as np
import pytest

from pointmass import PointMass, fly, ring_field
from riskland.config import Config, LanderConfig
from riskland.control.lander import Event, State

BEST_SPOT = (8.0, -10.0)
FIELD, GRID = ring_field(BEST_SPOT)


def _touchdown_error_m(vehicle: PointMass) -> float:
    return math.hypot(vehicle.north_m - BEST_SPOT[0], vehicle.east_m - BEST_SPOT[1])


@pytest.mark.parametrize(
    "north, east, altitude, yaw",
    [(0.0, 0.0, 25.0, 0.3), (15.0, -20.0, 40.0, -1.0), (6.0, -4.0, 12.0, 2.0), (0.0, -25.0, 55.0, math.pi)],
)
def test_the_vehicle_lands_within_half_a_metre_of_the_lowest_risk_spot(north: float, east: float, altitude: float, yaw: float) -> None:
    vehicle = PointMass(north, east, altitude, yaw_rad=yaw)
    decisions = fly(Config(), vehicle, FIELD, GRID)
    assert decisions[-1].state is State.LANDED
    assert vehicle.landed
    assert _touchdown_error_m(vehicle) < 0.5
    events = [d.event for d in decisions if d.event is not None]
    assert Event.SEARCH_TIMEOUT not in events  # it found a consistent safe spot on its own
    assert events[-2:] == [Event.FINAL_ALTITUDE, Event.TOUCHED_DOWN]
    descending = [d for d in decisions if d.state is State.DESCEND and d.frame is not None]
    assert all(d.frame.consistent for d in descending[:-1] if d.event is None)


def test_climbing_widens_the_view_until_a_spot_outside_it_is_found() -> None:
    # At 8 m the view is about 14 × 8 m: the best spot, 20 m away, is out of it.
    config = Config(lander=LanderConfig(no_spot_policy="climb", search_timeout_s=3.0, climb_step_m=8.0, ceiling_m=40.0))
    vehicle = PointMass(BEST_SPOT[0] - 20.0, BEST_SPOT[1], 8.0)
    decisions = fly(config, vehicle, FIELD, GRID)
    # Either way of giving up on the view applies the policy: T, or no safe spot for no_safe_spot_s.
    assert any(d.event in (Event.SEARCH_TIMEOUT, Event.NO_SAFE_SPOT) for d in decisions)
    assert max(d.target_altitude_m or 0 for d in decisions) > 8.0
    assert decisions[-1].state is State.LANDED
    assert _touchdown_error_m(vehicle) < 0.5


def test_with_nothing_safe_in_reach_it_still_lands_on_the_least_bad_spot() -> None:
    field = np.full_like(FIELD, 4)
    field[FIELD <= 1] = 3  # the best there is: "high" risk, but less than the rest
    config = Config(lander=replace(LanderConfig(), search_timeout_s=4.0))
    vehicle = PointMass(0.0, 0.0, 20.0)
    decisions = fly(config, vehicle, field, GRID)
    # Nothing in view is ever safe, so the no-spot policy applies after no_safe_spot_s, before T.
    assert Event.NO_SAFE_SPOT in [d.event for d in decisions] and Event.SEARCH_TIMEOUT not in [d.event for d in decisions]
    assert decisions[-1].state is State.LANDED
    assert _touchdown_error_m(vehicle) < 2.5  # on the level-3 patch, not the level-4 ground


class Traced(PointMass):
    """A point mass that remembers its altitude at every step."""

    def __init__(self, *args: float) -> None:
        super().__init__(*args)
        self.altitudes: list[float] = []

    def step(self, setpoint, dt: float) -> None:  # type: ignore[no-untyped-def]
        self.altitudes.append(self.altitude_m)
        super().step(setpoint, dt)


def test_when_the_spot_is_lost_low_down_the_descent_stops_where_the_vehicle_is() -> None:
    """A person walks onto the spot when the vehicle is 6 m up: the spot is lost, and the
    vehicle must not go on sinking towards them on the altitude target's lead."""
    import cv2

    occupied = FIELD.copy()
    col, row = np.rint(GRID.to_cell(np.array(BEST_SPOT))).astype(int)
    cv2.circle(occupied, (int(col), int(row)), int(1.0 / GRID.resolution_m), 4, -1)
    vehicle = Traced(0.0, 0.0, 20.0)
    # τ 1.5 m: the new spot beside the person then lies outside τ, so the search lasts long
    # enough to show whether the vehicle sinks meanwhile (within the default τ it is
    # consistent again at once, and the test would prove little).
    config = replace(Config(), stabilizer=replace(Config().stabilizer, tau_m=1.5))
    decisions = fly(config, vehicle, lambda v: occupied if v.altitude_m < 6.0 else FIELD, GRID, t_max_s=40.0)
    lost = next(i for i, d in enumerate(decisions) if d.event is Event.SPOT_LOST)
    at_loss = vehicle.altitudes[lost]
    assert 4.0 < at_loss < 6.0
    # The next 3 s, or until a new spot is consistent: then descending again is right.
    searching = next((i for i in range(lost + 1, lost + 90) if decisions[i].state is not State.SEARCH), lost + 90)
    after = vehicle.altitudes[lost:searching]
    assert searching - lost >= 30  # a second at least, or this would prove little
    assert min(after) > at_loss - 0.75, (at_loss, min(after))  # it sank 2.2 m on the lead before
    assert _touchdown_error_m(vehicle) > 1.0 or not vehicle.landed  # not on the person


def _descent_s(altitudes: list[float], top: float, bottom: float, rate_hz: float = 30.0) -> float:
    """Seconds the vehicle took to sink from `top` to `bottom`."""
    first = next(i for i, z in enumerate(altitudes) if z < top)
    last = next(i for i, z in enumerate(altitudes) if z < bottom)
    return (last - first) / rate_hz


def test_the_descent_is_fast_high_up_over_clear_ground_and_the_papers_rate_low_down() -> None:
    vehicle = Traced(*BEST_SPOT, 30.0)
    decisions = fly(Config(), vehicle, FIELD, GRID)
    assert vehicle.landed and _touchdown_error_m(vehicle) < 0.5
    # The default law: 4 m/s above 12 m over ground clear for 3 m, 2 m/s below 6 m.
    assert _descent_s(vehicle.altitudes, 24.0, 20.0) < 1.4
    z = np.array(vehicle.altitudes)
    sink = -np.diff(z) * 30.0
    low = (z[1:] < 4.0) & (z[1:] > 2.2)  # 2 m below the ramp, above the autopilot's own land mode
    assert sink[low].max() <= 1.25 * 2.0 + 0.05, sink[low].max()  # it slowed, not sank on the lead
    clearances = [d.frame.clearance_m for d in decisions if d.state is State.DESCEND and d.frame is not None]
    assert min(clearances) == pytest.approx(3.0)  # the ring field's level 3 is 4.5 m out


def test_hazards_near_the_spot_slow_the_descent_high_up() -> None:
    import cv2

    # Four posts 2 m around the spot: the margin (1.5 m) keeps any spot clear of one post, but
    # not far enough from all four for the ground to count as clear (3 m).
    near = FIELD.copy()
    for dn, de in ((2.0, 0.0), (-2.0, 0.0), (0.0, 2.0), (0.0, -2.0)):
        col, row = np.rint(GRID.to_cell(np.array((BEST_SPOT[0] + dn, BEST_SPOT[1] + de)))).astype(int)
        cv2.circle(near, (int(col), int(row)), int(0.3 / GRID.resolution_m), 4, -1)
    clear, crowded = Traced(*BEST_SPOT, 30.0), Traced(*BEST_SPOT, 30.0)
    fly(Config(), clear, FIELD, GRID)
    decisions = fly(Config(), crowded, near, GRID)
    assert crowded.landed
    high_up = [d.frame.clearance_m for d, z in zip(decisions, crowded.altitudes) if d.state is State.DESCEND and d.frame is not None and z > 12.0]
    assert high_up and max(high_up) < 2.5
    assert _descent_s(crowded.altitudes, 24.0, 12.0) > 1.15 * _descent_s(clear.altitudes, 24.0, 12.0)
