import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from pointmass import PointMass

from riskland.config import ControlConfig, DescentConfig
from riskland.control.descent import DescentLaw, descent_rate, within_autopilot_limit
from riskland.control.pid import AltitudeController, HorizontalController, PIDController, PIDGains
from riskland.control.setpoint import Setpoint

HERE = np.array([0.0, 0.0])


def _tilt(target: tuple[float, float], yaw: float, config: ControlConfig = ControlConfig()) -> tuple[float, float]:
    return HorizontalController(config).update(np.array(target), HERE, yaw, 0.0)


def test_a_target_ahead_pitches_nose_down_and_one_to_the_right_rolls_right() -> None:
    roll, pitch = _tilt((3.0, 0.0), yaw=0.0)  # north, facing north
    assert pitch < 0 and roll == pytest.approx(0.0)
    roll, pitch = _tilt((0.0, 3.0), yaw=0.0)  # east, facing north: to the right
    assert roll > 0 and pitch == pytest.approx(0.0)
    roll, pitch = _tilt((0.0, 3.0), yaw=math.pi / 2)  # east, facing east: ahead
    assert pitch < 0 and roll == pytest.approx(0.0, abs=1e-12)
    roll, pitch = _tilt((3.0, 0.0), yaw=math.pi / 2)  # north, facing east: to the left
    assert roll < 0


@given(st.floats(-100, 100), st.floats(-100, 100), st.floats(-math.pi, math.pi))
def test_tilt_never_exceeds_the_limit(n: float, e: float, yaw: float) -> None:
    config = ControlConfig(tilt_limit_deg=15.0)
    roll, pitch = _tilt((n, e), yaw, config)
    assert math.hypot(roll, pitch) <= math.radians(15.0) + 1e-12


def test_the_error_limit_caps_the_command_for_far_targets() -> None:
    config = ControlConfig(horizontal_error_limit_m=5.0, tilt_limit_deg=45.0)
    assert _tilt((100.0, 0.0), 0.0, config) == pytest.approx(_tilt((5.0, 0.0), 0.0, config))


def test_derivative_is_on_the_measurement_so_a_setpoint_jump_gives_no_kick() -> None:
    pd = PIDController(PIDGains(kp=1.0, kd=10.0))
    pd.update(0.0, 0.0, 0.0)
    pd.update(0.0, 0.0, 0.1)
    assert pd.update(5.0, 0.0, 0.2) == pytest.approx(5.0)  # kp·Δ only, however large kd


def test_derivative_damps_motion_and_is_filtered() -> None:
    pd = PIDController(PIDGains(kp=0.0, kd=1.0, derivative_tau_s=0.1))
    outputs = [pd.update(0.0, 2.0 * t, t) for t in np.arange(0, 2.0, 0.01)]  # moving at 2 units/s
    assert outputs[1] > -2.0 * 0.5  # the filter does not pass a step at once
    assert outputs[-1] == pytest.approx(-2.0, rel=1e-3)  # then it settles on −kd·ẏ


def test_repeated_time_does_not_divide_by_zero() -> None:
    pd = PIDController(PIDGains(kp=1.0, kd=1.0))
    pd.update(0.0, 0.0, 1.0)
    assert math.isfinite(pd.update(0.0, 1.0, 1.0))


def test_altitude_control_climbs_below_target_and_respects_rate_limits() -> None:
    config = ControlConfig(max_climb_m_s=1.0, max_descent_m_s=2.0)
    assert 0 < AltitudeController(config).update(20.5, 20.0, 0.0) <= 1.0
    assert AltitudeController(config).update(50.0, 20.0, 0.0) == 1.0
    assert AltitudeController(config).update(0.0, 20.0, 0.0) == -2.0


def test_descent_law_lowers_the_target_only_while_consistent() -> None:
    law = DescentLaw(rate_m_s=1.0, max_lead_m=2.0)
    law.reset(30.0, 0.0)
    assert law.update(True, 30.0, 0.5) == pytest.approx(29.5)
    assert law.update(False, 29.8, 1.5) == pytest.approx(29.8)  # held where the vehicle is
    assert law.update(True, 29.6, 2.0) == pytest.approx(29.3)
    assert law.update(False, 29.0, 2.5) == pytest.approx(29.3)  # below the target: it stays


def test_a_lost_spot_keeps_the_target_within_the_hold_lead_of_the_vehicle() -> None:
    law = DescentLaw(rate_m_s=10.0, max_lead_m=3.0, hold_lead_m=0.5)
    law.reset(30.0, 0.0)
    assert law.update(True, 30.0, 1.0) == pytest.approx(27.0)  # 3 m lead while consistent
    assert law.update(False, 29.5, 1.1) == pytest.approx(29.0)  # lost: 0.5 m below, not 2.5


def test_descent_law_never_runs_far_below_the_vehicle_nor_raises_the_target() -> None:
    law = DescentLaw(rate_m_s=10.0, max_lead_m=2.0)
    law.reset(30.0, 0.0)
    assert law.update(True, 30.0, 1.0) == pytest.approx(28.0)  # not 20: the vehicle is at 30
    assert law.update(True, 40.0, 2.0) == pytest.approx(28.0)  # vehicle above: target not raised
    assert law.raise_by(5.0, ceiling_m=31.0) == 31.0


def test_setpoint_is_degrees_with_radian_views() -> None:
    sp = Setpoint.from_radians(math.radians(5), -math.radians(3), math.pi, 1.5)
    assert (sp.roll_deg, sp.pitch_deg, sp.yaw_deg) == pytest.approx((5.0, -3.0, 180.0))
    assert sp.pitch_rad == pytest.approx(-math.radians(3))


def test_the_integral_removes_a_steady_offset_and_is_clamped() -> None:
    pid = PIDController(PIDGains(kp=1.0, kd=0.0, ki=0.5, integral_limit=0.8))
    outputs = [pid.update(1.0, 0.0, t) for t in np.arange(0.0, 1.0, 0.1)]
    assert outputs[-1] > outputs[0]  # a standing error builds the integral up
    for t in np.arange(1.0, 20.0, 0.1):
        out = pid.update(1.0, 0.0, t)
    assert pid.integral == pytest.approx(0.8) and out == pytest.approx(1.8)  # clamped: no windup


def test_the_integral_holds_when_told_not_to_integrate() -> None:
    pid = PIDController(PIDGains(kp=0.0, kd=0.0, ki=1.0))
    for t in np.arange(0.0, 2.0, 0.1):
        pid.update(5.0, 0.0, t, integrate=False)
    assert pid.integral == 0.0


def test_far_from_the_target_the_horizontal_integral_does_not_wind_up() -> None:
    controller = HorizontalController(ControlConfig(horizontal_integral_zone_m=3.0))
    for t in np.arange(0.0, 10.0, 0.1):
        controller.update(np.array([20.0, 0.0]), HERE, 0.0, t)
    assert controller.north.integral == 0.0
    for t in np.arange(10.0, 12.0, 0.1):
        controller.update(np.array([2.0, 0.0]), HERE, 0.0, t)
    assert controller.north.integral > 0.0


def test_a_stale_integral_cannot_park_the_vehicle_beside_a_new_target() -> None:
    """Wound up towards one spot, then given another just outside the integral zone, the frozen
    integral used to balance the P term there: the vehicle hovered 3 m off its target for good,
    never consistent, never descending (found flying the network over scene 101)."""
    config = ControlConfig()
    controller = HorizontalController(config)
    for t in np.arange(0.0, 15.0, 0.05):  # held 2.5 m short of a spot: the integral saturates
        controller.update(np.array([2.5, 0.0]), HERE, 0.0, t)
    assert controller.north.integral == pytest.approx(math.radians(config.horizontal_integral_limit_deg))
    vehicle, target = PointMass(0.0, 0.0, 20.0), np.array([-4.0, 0.0])
    for t in np.arange(15.0, 75.0, 0.02):
        roll, pitch = controller.update(target, np.array([vehicle.north_m, vehicle.east_m]), vehicle.yaw_rad, t)
        vehicle.step(Setpoint.from_radians(roll, pitch, 0.0, 0.0), 0.02)
    assert math.hypot(vehicle.north_m - target[0], vehicle.east_m - target[1]) < 0.5


def test_descent_rate_is_fast_only_high_up_over_clear_ground() -> None:
    config = DescentConfig(rate_m_s=2.0, fast_rate_m_s=4.0, slow_below_m=10.0, fast_above_m=20.0, clear_m=3.0)
    assert descent_rate(config, 25.0, 3.0) == pytest.approx(4.0)
    assert descent_rate(config, 25.0, None) == pytest.approx(4.0)  # nothing high-risk in view
    assert descent_rate(config, 15.0, 3.0) == pytest.approx(3.0)  # half-way up the ramp
    assert descent_rate(config, 25.0, 1.5) == pytest.approx(3.0)  # a hazard 1.5 m off the spot
    assert descent_rate(config, 25.0, 0.0) == pytest.approx(2.0)
    assert descent_rate(config, 8.0, None) == pytest.approx(2.0)  # low down: the paper's rate


@given(
    st.floats(0.0, 100.0), st.floats(0.0, 100.0), st.one_of(st.none(), st.floats(0.0, 20.0)), st.floats(0.0, 20.0), st.floats(0.1, 5.0), st.floats(0.0, 5.0)
)
def test_descent_rate_stays_between_its_limits_and_never_falls_with_height_or_clearance(
    z1: float, z2: float, clearance: float | None, more: float, rate: float, extra: float
) -> None:
    config = DescentConfig(rate_m_s=rate, fast_rate_m_s=rate + extra)
    low, high = sorted((z1, z2))
    r = descent_rate(config, low, clearance)
    assert rate - 1e-9 <= r <= rate + extra + 1e-9
    assert descent_rate(config, high, clearance) >= r - 1e-9
    assert descent_rate(config, low, None if clearance is None else clearance + more) >= r - 1e-9


@given(st.floats(0.1, 5.0), st.floats(0.0, 5.0), st.floats(0.1, 10.0), st.floats(0.0, 60.0), st.one_of(st.none(), st.floats(0.0, 20.0)))
def test_the_autopilot_limit_caps_only_the_extra_speed(rate: float, extra: float, limit: float, altitude: float, clearance: float | None) -> None:
    config = DescentConfig(rate_m_s=rate, fast_rate_m_s=rate + extra)
    capped = within_autopilot_limit(config, limit)
    r = descent_rate(capped, altitude, clearance)
    assert r <= max(limit, rate) + 1e-9  # within the autopilot's limit, unless the paper's rate is above it
    assert r >= rate - 1e-9 and r <= descent_rate(config, altitude, clearance) + 1e-9
    assert capped.rate_m_s == rate and within_autopilot_limit(config, rate + extra + 1.0) == config


def test_the_descent_law_drops_at_the_rate_it_is_given() -> None:
    law = DescentLaw(rate_m_s=2.0, max_lead_m=5.0)
    law.reset(30.0, 0.0)
    assert law.update(True, 30.0, 0.5, rate_m_s=4.0) == pytest.approx(28.0)
    assert law.update(True, 29.0, 1.0) == pytest.approx(27.0)  # its own rate when none is given


def test_chasing_a_target_that_moves_with_the_vehicle_does_not_wind_up_the_integral() -> None:
    """A spot that keeps 1.5 m ahead of a vehicle moving at 1 m/s is inside the integral zone
    the whole time: integrating there overshoots into a limit cycle that never lets p̄ settle
    within τ (found flying the network over gates_video6). Still, the integral runs."""
    gated, ungated = HorizontalController(ControlConfig()), HorizontalController(ControlConfig(horizontal_integral_speed_m_s=1e6))
    for t in np.arange(0.0, 10.0, 0.05):
        position = np.array([1.0 * t, 0.0])
        for controller in (gated, ungated):
            controller.update(position + [1.5, 0.0], position, 0.0, t)
    assert abs(gated.north.integral) < 0.01  # the first half second, before the drift estimate rises
    assert ungated.north.integral > 0.1
