"""The simulator's truth (`vehicle/simulator_truth.py`): where SITL says the vehicle is, in the
autopilot's local NED frame, from PX4 SIH's HIL_STATE_QUATERNION or ArduPilot's SIMSTATE with
SIM_STATE's altitude. It is what the scene camera renders from once the GPS is gone, and what a
landing on vision is judged by, so its frame must be the autopilot's to centimetres."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from mavlink_messages import Sender
from riskland.vehicle.simulator_truth import EARTH_RADIUS_M, SimulatorTruth, euler_from_quaternion

AUTOPILOT, OTHER = Sender(1, 1), Sender(1, 191)
HOME_LAT, HOME_LON, HOME_ALT = 45.4671142, -73.7578364, 32.117


def home(send: Sender, x: float = -0.15, y: float = -0.10, z: float = 0.29):
    return send("home_position", latitude=int(HOME_LAT * 1e7), longitude=int(HOME_LON * 1e7), altitude=int(HOME_ALT * 1000), x=x, y=y, z=z,
                q=[1, 0, 0, 0], approach_x=0, approach_y=0, approach_z=0)


def quaternion(roll: float, pitch: float, yaw: float) -> list[float]:
    cr, sr, cp, sp, cy, sy = math.cos(roll / 2), math.sin(roll / 2), math.cos(pitch / 2), math.sin(pitch / 2), math.cos(yaw / 2), math.sin(yaw / 2)
    return [cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy]


def offset(north_m: float, east_m: float) -> tuple[float, float]:
    """Latitude and longitude this far from home."""
    return HOME_LAT + math.degrees(north_m / EARTH_RADIUS_M), HOME_LON + math.degrees(east_m / (EARTH_RADIUS_M * math.cos(math.radians(HOME_LAT))))


def hil_state(send: Sender, north_m: float, east_m: float, up_m: float, attitude: tuple[float, float, float] = (0.0, 0.0, 0.0)):
    lat, lon = offset(north_m, east_m)
    return send("hil_state_quaternion", time_usec=0, attitude_quaternion=quaternion(*attitude), rollspeed=0, pitchspeed=0, yawspeed=0,
                lat=round(lat * 1e7), lon=round(lon * 1e7), alt=round((HOME_ALT + up_m) * 1000), vx=0, vy=0, vz=0, ind_airspeed=0, true_airspeed=0,
                xacc=0, yacc=0, zacc=0)


@given(st.floats(-1.5, 1.5), st.floats(-1.5, 1.5), st.floats(-3.1, 3.1))
def test_the_quaternion_gives_back_its_euler_angles(roll: float, pitch: float, yaw: float) -> None:
    assert euler_from_quaternion(*quaternion(roll, pitch, yaw)) == pytest.approx((roll, pitch, yaw), abs=1e-9)


@given(st.floats(-300, 300), st.floats(-300, 300), st.floats(0, 120))
def test_px4_truth_lands_in_the_local_frame_through_home(north: float, east: float, up: float) -> None:
    """A point so far from home is home's local point plus that far, on the ground plane of home."""
    truth = SimulatorTruth(1)
    truth.feed(home(AUTOPILOT), 0.0)
    truth.feed(hil_state(AUTOPILOT, north, east, up, (0.1, -0.05, 2.0)), 1.0)
    pose = truth.pose_at(1.0)
    assert pose is not None
    assert (pose.north_m, pose.east_m) == pytest.approx((-0.15 + north, -0.10 + east), abs=0.02)  # 1e-7° is a centimetre
    assert pose.altitude_m == pytest.approx(up, abs=0.002)
    assert (pose.roll_rad, pose.pitch_rad, pose.yaw_rad) == pytest.approx((0.1, -0.05, 2.0), abs=1e-5)


def test_ardupilot_truth_takes_simstates_place_and_sim_states_altitude() -> None:
    truth = SimulatorTruth(1)
    truth.feed(home(AUTOPILOT, 0.0, 0.0, 0.02), 0.0)
    lat, lon = offset(10.0, -5.0)
    simstate = AUTOPILOT("simstate", roll=0.02, pitch=0.01, yaw=-0.5, xacc=0, yacc=0, zacc=0, xgyro=0, ygyro=0, zgyro=0, lat=round(lat * 1e7), lng=round(lon * 1e7))
    truth.feed(simstate, 1.0)
    assert truth.pose_at(1.0) is None  # no altitude yet
    truth.feed(AUTOPILOT("sim_state", q1=1, q2=0, q3=0, q4=0, roll=0, pitch=0, yaw=0, xacc=0, yacc=0, zacc=0, xgyro=0, ygyro=0, zgyro=0,
                         lat=lat * 1e7, lon=lon * 1e7, alt=HOME_ALT + 20.0, std_dev_horz=0, std_dev_vert=0, vn=0, ve=0, vd=0), 1.05)
    truth.feed(simstate, 1.1)
    pose = truth.pose_at(1.1)
    assert (pose.north_m, pose.east_m, pose.altitude_m, pose.yaw_rad) == pytest.approx((10.0, -5.0, 20.0, -0.5), abs=0.02)


def test_nothing_before_home_nothing_from_others_and_nothing_once_it_goes_quiet() -> None:
    truth = SimulatorTruth(1)
    truth.feed(hil_state(AUTOPILOT, 1.0, 1.0, 10.0), 0.0)
    assert truth.pose_at(0.0) is None  # no home: no local frame
    truth.feed(home(AUTOPILOT), 0.5)
    truth.feed(hil_state(OTHER, 1.0, 1.0, 10.0), 1.0)
    assert truth.pose_at(1.0) is None  # another component's message is not the simulator's
    truth.feed(hil_state(AUTOPILOT, 1.0, 1.0, 10.0), 1.0)
    assert truth.pose_at(1.2) is not None and truth.pose_at(1.6) is None  # quiet for over 0.5 s
