"""How each autopilot names its modes, and how a climb rate becomes thrust."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from riskland.config import VehicleConfig
from riskland.telemetry import FlightMode
from riskland.vehicle.dialect import ArduCopterThrust, Autopilot, Px4Thrust, climb_thrust, decode_mode, descent_limit_m_s

G = 9.81


@pytest.mark.parametrize(
    "autopilot, custom_mode, name, kind",
    [
        # PX4 v1.15's HEARTBEAT custom_mode, as measured on SITL (main mode << 16 | sub mode << 24).
        (Autopilot.PX4, 0x03040000, "AUTO.LOITER", FlightMode.OTHER),
        (Autopilot.PX4, 0x02040000, "AUTO.TAKEOFF", FlightMode.OTHER),
        (Autopilot.PX4, 0x00060000, "OFFBOARD", FlightMode.OFFBOARD),
        (Autopilot.PX4, 0x06040000, "AUTO.LAND", FlightMode.LAND),
        (Autopilot.PX4, 0x00030000, "POSCTL", FlightMode.OTHER),
        (Autopilot.ARDUPILOT, 4, "GUIDED", FlightMode.OFFBOARD),
        (Autopilot.ARDUPILOT, 20, "GUIDED_NOGPS", FlightMode.OFFBOARD),
        (Autopilot.ARDUPILOT, 9, "LAND", FlightMode.LAND),
        (Autopilot.ARDUPILOT, 5, "LOITER", FlightMode.OTHER),
        (Autopilot.ARDUPILOT, 17, "BRAKE", FlightMode.OTHER),
        (Autopilot.ARDUPILOT, 99, "MODE_99", FlightMode.OTHER),
    ],
)
def test_modes_are_named_as_the_autopilots_name_them(autopilot: Autopilot, custom_mode: int, name: str, kind: FlightMode) -> None:
    mode = decode_mode(autopilot, 1, custom_mode)
    assert (mode.name, mode.flight_mode) == (name, kind)


def test_without_the_custom_mode_flag_the_mode_is_unknown_and_never_offboard() -> None:
    assert decode_mode(Autopilot.ARDUPILOT, 0, 4).flight_mode is FlightMode.OTHER


def test_ardupilot_thrust_is_the_guided_climb_rate_demand() -> None:
    # ArduCopter GUIDED: 0.5 holds, 1 climbs at WP_SPD_UP, 0 sinks at WP_SPD_DN.
    thrust = ArduCopterThrust(2.5, 1.5)
    assert thrust.thrust(0.0, 0.0, 0.0, 0.0, 0.0) == 0.5
    assert thrust.thrust(2.5, 0.0, 0.0, 0.0, 0.0) == pytest.approx(1.0)
    assert thrust.thrust(-1.5, 0.0, 0.0, 0.0, 0.0) == pytest.approx(0.0)
    assert thrust.thrust(1.25, 0.0, 0.0, 0.0, 0.0) == pytest.approx(0.75)  # README of the SITL: 0.75 → +1.23 m/s
    assert thrust.thrust(-9.0, 0.0, 0.0, 0.0, 0.0) == 0.0 and thrust.thrust(9.0, 0.0, 0.0, 0.0, 0.0) == 1.0


@given(st.floats(-5, 5), st.floats(-5, 5))
def test_ardupilot_thrust_grows_with_the_climb_asked_for(a: float, b: float) -> None:
    thrust = ArduCopterThrust(2.5, 1.5)
    lo, hi = sorted((a, b))
    assert thrust.thrust(lo, 0.0, 0.0, 0.0, 0.0) <= thrust.thrust(hi, 0.0, 0.0, 0.0, 0.0)


def _fly_vertical(thrust: Px4Thrust, true_hover: float, climb_m_s: float, seconds: float, tilt_rad: float = 0.0) -> tuple[float, list[float]]:
    """A vertical point mass whose thrust scales so that `true_hover` holds it, with drag."""
    v, dt, outputs = 0.0, 0.02, []
    for i in range(int(seconds / dt)):
        u = thrust.thrust(climb_m_s, v, tilt_rad, 0.0, i * dt)
        outputs.append(u)
        accel = G * (u * math.cos(tilt_rad) / true_hover - 1.0) - 0.3 * v
        v += accel * dt
    return v, outputs


@given(st.floats(0.3, 0.75), st.floats(-2.5, 2.0), st.floats(0.0, 0.35))
def test_px4_climb_loop_reaches_the_climb_rate_whatever_the_true_hover_thrust(true_hover: float, climb: float, tilt: float) -> None:
    cfg = VehicleConfig()
    thrust = Px4Thrust(cfg.px4_hover_thrust, cfg.px4_climb_kp, cfg.px4_climb_ki, cfg.min_thrust, cfg.max_thrust)
    v, outputs = _fly_vertical(thrust, true_hover, climb, 20.0, tilt)
    assert v == pytest.approx(climb, abs=0.1)
    assert all(cfg.min_thrust <= u <= cfg.max_thrust for u in outputs)


def test_px4_climb_loop_starts_afresh_after_a_reset() -> None:
    thrust = Px4Thrust(0.5, 0.1, 0.05, 0.1, 0.9)
    _fly_vertical(thrust, 0.7, 0.0, 20.0)
    assert thrust.thrust(0.0, 0.0, 0.0, 0.0, 100.0) > 0.65  # it has learnt the heavier vehicle
    thrust.reset()
    assert thrust.thrust(0.0, 0.0, 0.0, 0.0, 0.0) == pytest.approx(0.5)


def test_parameters_read_from_the_autopilot_win_over_the_configuration() -> None:
    cfg = VehicleConfig()
    assert climb_thrust(Autopilot.ARDUPILOT, cfg, {"WP_SPD_UP": 5.0, "WP_SPD_DN": 3.0}).climb_up_m_s == 5.0
    old = climb_thrust(Autopilot.ARDUPILOT, cfg, {"WPNAV_SPEED_UP": 300.0, "WPNAV_SPEED_DN": 120.0})  # before 4.7, cm/s
    assert (old.climb_up_m_s, old.climb_down_m_s) == (3.0, 1.2)
    assert climb_thrust(Autopilot.ARDUPILOT, cfg).climb_down_m_s == cfg.ardupilot_climb_down_m_s
    assert climb_thrust(Autopilot.PX4, cfg, {"MPC_THR_HOVER": 0.62}).hover == 0.62


def test_the_autopilots_descent_limit_is_read_in_metres_per_second() -> None:
    assert descent_limit_m_s(Autopilot.PX4, {"MPC_THR_HOVER": 0.5, "MPC_Z_VEL_MAX_DN": 1.5}) == 1.5
    assert descent_limit_m_s(Autopilot.PX4, {"MPC_THR_HOVER": 0.5}) is None
    assert descent_limit_m_s(Autopilot.ARDUPILOT, {"WP_SPD_UP": 2.5, "WP_SPD_DN": 3.0}) == 3.0
    assert descent_limit_m_s(Autopilot.ARDUPILOT, {"WPNAV_SPEED_UP": 250.0, "WPNAV_SPEED_DN": 150.0}) == 1.5  # cm/s before 4.7
    assert descent_limit_m_s(Autopilot.ARDUPILOT, {}) is None


@pytest.mark.parametrize("autopilot, name", [(Autopilot.PX4, "AUTO.LOITER"), (Autopilot.PX4, "OFFBOARD"), (Autopilot.PX4, "POSCTL"), (Autopilot.ARDUPILOT, "GUIDED"), (Autopilot.ARDUPILOT, "BRAKE")])
def test_a_mode_named_encodes_back_to_itself_and_travels_in_do_set_mode(autopilot: Autopilot, name: str) -> None:
    from riskland.vehicle.dialect import encode_mode, mode_from_set_mode, set_mode_params

    assert decode_mode(autopilot, 1, encode_mode(autopilot, name)).name == name
    assert mode_from_set_mode(autopilot, *set_mode_params(autopilot, name)) == encode_mode(autopilot, name)


def test_an_unknown_mode_name_is_an_error_naming_it() -> None:
    from riskland.vehicle.dialect import encode_mode

    with pytest.raises(ValueError, match="PX4 has no mode 'AUTO.NOWHERE'"):
        encode_mode(Autopilot.PX4, "AUTO.NOWHERE")
