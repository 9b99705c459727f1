import math

import numpy as np
import pytest

from riskland.control.lander import Command
from riskland.control.setpoint import Setpoint
from riskland.emulation.dynamics import G, DynamicsConfig, Multirotor, MultirotorState
from riskland.emulation.vehicle import LAND_SPEED_M_S, EmulatedVehicle
from riskland.geometry import Pose
from riskland.telemetry import FlightMode

DT = 1 / 100


def _body(config: DynamicsConfig = DynamicsConfig(), altitude: float = 30.0, yaw: float = 0.0) -> Multirotor:
    return Multirotor(config, MultirotorState(np.array([0.0, 0.0, -altitude]), yaw_rad=yaw))


def _fly(body: Multirotor, seconds: float, roll=0.0, pitch=0.0, yaw=0.0, climb=0.0) -> None:
    for _ in range(int(seconds / DT)):
        body.step(roll, pitch, yaw, climb, DT)


def test_level_with_zero_climb_hovers() -> None:
    body = _body()
    _fly(body, 5.0)
    assert body.pose.altitude_m == pytest.approx(30.0, abs=1e-6)
    assert np.abs(body.state.velocity_ned).max() < 1e-9


def test_nose_down_flies_forward_at_the_drag_limited_speed() -> None:
    config = DynamicsConfig()
    body = _body(config, yaw=math.pi / 2)
    pitch = -math.radians(10)
    _fly(body, 20.0, pitch=pitch, yaw=math.pi / 2)  # facing east
    v_n, v_e, v_d = body.state.velocity_ned
    assert v_e == pytest.approx(config.mass_kg * G * math.tan(-pitch) / config.drag_n_s_m, rel=0.03)
    assert abs(v_n) < 1e-6 and abs(v_d) < 0.05


def test_attitude_follows_with_a_first_order_lag() -> None:
    body = _body()
    _fly(body, 0.1, roll=0.2)
    assert body.state.roll_rad == pytest.approx(0.2 * (1 - math.exp(-1)), rel=0.05)


def test_yaw_is_rate_limited() -> None:
    body = _body(DynamicsConfig(max_yaw_rate_rad_s=1.0))
    _fly(body, 0.5, yaw=3.0)
    assert body.state.yaw_rad == pytest.approx(0.5, abs=0.02)


def test_the_climb_loop_tracks_the_commanded_rate() -> None:
    body = _body(altitude=50.0)
    _fly(body, 8.0, climb=-1.5)
    assert -body.state.velocity_ned[2] == pytest.approx(-1.5, abs=0.01)


def test_wind_carries_a_level_vehicle_downwind() -> None:
    body = _body(DynamicsConfig(wind_ne_m_s=(2.0, -1.0)))
    _fly(body, 20.0)
    np.testing.assert_allclose(body.state.velocity_ned[:2], [2.0, -1.0], atol=0.02)


def test_gusts_and_noise_are_seeded() -> None:
    config = DynamicsConfig(gust_sigma_m_s=1.0, position_noise_m=0.3)
    runs = []
    for _ in range(2):
        body = Multirotor(config, MultirotorState(np.array([0.0, 0.0, -30.0])), seed=4)
        _fly(body, 5.0)
        runs.append((body.pose, body.measured_pose()))
    assert runs[0] == runs[1]
    assert runs[0][0] != runs[0][1]  # the measurement is noisy
    assert math.hypot(runs[0][0].north_m, runs[0][0].east_m) > 0.1  # gusts pushed it


def test_touching_the_ground_lands_and_stays() -> None:
    body = _body(altitude=1.0)
    _fly(body, 3.0, climb=-1.0)
    assert body.state.landed and body.pose.altitude_m == 0.0
    _fly(body, 1.0, pitch=-0.3)
    assert body.state.landed and body.pose.north_m == 0.0


def test_the_vehicle_obeys_offboard_then_lands_in_place_on_command() -> None:
    vehicle = EmulatedVehicle(Pose.at(0.0, 0.0, 10.0))
    assert vehicle.telemetry(0.0).mode is FlightMode.OTHER
    vehicle.command(Command.START_OFFBOARD)
    for _ in range(200):
        vehicle.step(Setpoint(0.0, -8.0, 0.0, 0.0), DT)
    assert vehicle.telemetry(2.0).mode is FlightMode.OFFBOARD
    assert vehicle.pose.north_m > 1.0
    vehicle.command(Command.LAND)
    held = vehicle.pose.ground_xy
    for _ in range(int(25 / DT)):
        vehicle.step(None, DT)
        if vehicle.landed:
            break
    assert vehicle.landed and vehicle.telemetry(30.0).landed
    assert np.linalg.norm(vehicle.pose.ground_xy - held) < 2.0  # braked and held where it was told


def test_land_mode_descends_at_the_land_speed() -> None:
    vehicle = EmulatedVehicle(Pose.at(0.0, 0.0, 10.0))
    vehicle.command(Command.LAND)
    for _ in range(int(6 / DT)):
        vehicle.step(None, DT)
    assert -vehicle.body.state.velocity_ned[2] == pytest.approx(-LAND_SPEED_M_S, abs=0.02)


def test_half_thrust_hovers_and_more_climbs() -> None:
    # max_thrust_n is twice the weight: PX4's attitude setpoint holds altitude at thrust 0.5.
    body = _body()
    for _ in range(int(3.0 / DT)):
        body.step_thrust(0.0, 0.0, 0.0, 0.5, DT)
    assert body.pose.altitude_m == pytest.approx(30.0, abs=1e-6)
    for _ in range(int(1.0 / DT)):
        body.step_thrust(0.0, 0.0, 0.0, 0.6, DT)
    assert body.state.velocity_ned[2] < -1.0


def test_too_little_thrust_leaves_a_landed_body_on_the_ground() -> None:
    body = _body(altitude=0.0)
    body.state.landed = True
    body.step_thrust(0.0, 0.0, 0.0, 0.4, DT)
    assert body.state.landed and body.pose.altitude_m == 0.0
