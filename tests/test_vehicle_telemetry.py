"""The tracker: autopilot messages in, the core's Telemetry records and interpolated poses out."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from mavlink_messages import Sender, heartbeat
from riskland.telemetry import FlightMode
from riskland.vehicle.dialect import Autopilot
from riskland.vehicle.telemetry import TelemetryTracker

AUTOPILOT = Sender(1, 1)


def position(send: Sender, x: float = 0.0, y: float = 0.0, z: float = -40.0, vz: float = 0.0):
    return send("local_position_ned", time_boot_ms=0, x=x, y=y, z=z, vx=0.0, vy=0.0, vz=vz)


def attitude(send: Sender, roll: float = 0.0, pitch: float = 0.0, yaw: float = 0.0):
    return send("attitude", time_boot_ms=0, roll=roll, pitch=pitch, yaw=yaw, rollspeed=0, pitchspeed=0, yawspeed=0)


def flying(tracker: TelemetryTracker, t: float = 0.0, **kwargs: float) -> None:
    tracker.feed(heartbeat(AUTOPILOT), t)
    tracker.feed(position(AUTOPILOT, **kwargs), t)
    tracker.feed(attitude(AUTOPILOT), t)


def test_heartbeat_position_and_attitude_make_one_record() -> None:
    tracker = TelemetryTracker(1)
    assert tracker.latest() is None
    tracker.feed(heartbeat(AUTOPILOT, custom_mode=0x00060000), 1.0)
    tracker.feed(position(AUTOPILOT, x=3.0, y=-4.0, z=-40.0, vz=-1.5), 1.0)
    tracker.feed(attitude(AUTOPILOT, roll=0.1, yaw=2.0), 1.2)
    t = tracker.latest()
    assert (t.north_m, t.east_m, t.altitude_m) == (3.0, -4.0, 40.0)
    assert t.roll_rad == pytest.approx(0.1) and t.yaw_rad == pytest.approx(2.0) and t.climb_m_s == 1.5
    assert t.mode is FlightMode.OFFBOARD and not t.landed
    assert t.t == 1.0  # the older half: a stopped stream shows as stale, not fresh
    assert tracker.status.autopilot is Autopilot.PX4 and tracker.status.armed


def test_non_finite_samples_are_refused_named_and_never_used() -> None:
    tracker = TelemetryTracker(1)
    flying(tracker, 0.0, z=-40.0)
    problem = tracker.feed(position(AUTOPILOT, z=math.nan), 0.1)
    assert "LOCAL_POSITION_NED" in problem and tracker.rejected == 1
    assert tracker.feed(attitude(AUTOPILOT, yaw=math.inf), 0.1).startswith("ATTITUDE")
    assert tracker.latest().altitude_m == 40.0 and tracker.latest().t == 0.0


def test_only_the_autopilots_own_messages_count() -> None:
    tracker = TelemetryTracker(1)
    flying(tracker, 0.0)
    tracker.feed(position(Sender(1, 191), z=-5.0), 0.1)  # another component of the same system
    tracker.feed(position(Sender(2, 1), z=-5.0), 0.1)  # another vehicle
    assert tracker.latest().altitude_m == 40.0


def test_an_unknown_autopilot_is_refused() -> None:
    tracker = TelemetryTracker(1)
    assert "does not fly" in tracker.feed(heartbeat(AUTOPILOT, autopilot=8), 0.0)
    assert tracker.status is None


def test_the_ground_plane_is_the_home_altitude() -> None:
    # PX4's SIH puts its EKF origin 1.4 m above the ground where it armed.
    tracker = TelemetryTracker(1)
    flying(tracker, 0.0, z=-38.6)
    tracker.feed(AUTOPILOT("home_position", latitude=0, longitude=0, altitude=0, x=0.0, y=0.0, z=1.4, q=[1, 0, 0, 0], approach_x=0, approach_y=0, approach_z=0), 0.1)
    tracker.feed(position(AUTOPILOT, z=-38.6), 0.2)
    assert tracker.latest().altitude_m == pytest.approx(40.0)


def test_landed_is_on_the_ground_or_disarmed() -> None:
    tracker = TelemetryTracker(1)
    flying(tracker)
    tracker.feed(AUTOPILOT("extended_sys_state", vtol_state=0, landed_state=2), 0.1)
    assert not tracker.latest().landed and tracker.status.in_air
    tracker.feed(AUTOPILOT("extended_sys_state", vtol_state=0, landed_state=1), 0.2)
    assert tracker.latest().landed and not tracker.status.in_air
    tracker.feed(AUTOPILOT("extended_sys_state", vtol_state=0, landed_state=4), 0.3)  # ArduCopter: LANDING until the disarm
    tracker.feed(heartbeat(AUTOPILOT, armed=False), 0.4)
    assert tracker.latest().landed


def test_current_mode_updates_the_mode_between_heartbeats() -> None:
    tracker = TelemetryTracker(1)
    flying(tracker)
    tracker.feed(AUTOPILOT("current_mode", standard_mode=0, custom_mode=0x00060000, intended_custom_mode=0x00060000), 0.1)
    assert tracker.status.mode.name == "OFFBOARD" and tracker.latest().mode is FlightMode.OFFBOARD


def test_battery_status_is_kept_with_the_heartbeat() -> None:
    tracker = TelemetryTracker(1)
    flying(tracker)
    tracker.feed(AUTOPILOT("battery_status", id=0, battery_function=0, type=0, temperature=0, voltages=[12000] + [65535] * 9, current_battery=-1,
                           current_consumed=-1, energy_consumed=-1, battery_remaining=23, time_remaining=0, charge_state=3), 0.1)
    tracker.feed(heartbeat(AUTOPILOT), 0.2)
    assert (tracker.status.battery_remaining_pct, tracker.status.battery_charge_state) == (23, 3)


@pytest.mark.parametrize(
    "setup, words",
    [
        (lambda tr: None, "no HEARTBEAT"),
        (lambda tr: tr.feed(heartbeat(AUTOPILOT, armed=False), 0.0), "not armed"),
        (lambda tr: (flying(tr), tr.feed(AUTOPILOT("extended_sys_state", vtol_state=0, landed_state=1), 0.0)), "on the ground"),
        (lambda tr: tr.feed(heartbeat(AUTOPILOT), 0.0), "no position"),
        (lambda tr: flying(tr, 0.0, z=-3.0), "below the 5 m minimum"),
        (lambda tr: flying(tr, -2.0), "s old"),
    ],
)
def test_a_takeover_is_refused_with_the_reason(setup, words: str) -> None:
    tracker = TelemetryTracker(1)
    setup(tracker)
    assert words in tracker.takeover_refusal(0.0, 5.0, 0.5)


def test_a_takeover_is_allowed_armed_in_the_air_and_high_enough() -> None:
    tracker = TelemetryTracker(1)
    flying(tracker, 0.0, z=-40.0)
    assert tracker.takeover_refusal(0.1, 5.0, 0.5) is None


@given(
    st.floats(-50, 50), st.floats(-5, 5), st.floats(-math.pi, math.pi), st.floats(-1.0, 1.0),
    st.lists(st.floats(0.01, 0.2), min_size=2, max_size=30), st.floats(0.0, 1.0),
)
def test_the_pose_at_a_time_between_samples_follows_linear_motion(north0: float, speed: float, yaw0: float, yaw_rate: float, gaps: list[float], where: float) -> None:
    tracker = TelemetryTracker(1, history_s=100.0)
    times = [0.0]
    for g in gaps:
        times.append(times[-1] + g)
    for t in times:
        yaw = math.remainder(yaw0 + yaw_rate * t, 2 * math.pi)  # as the autopilot reports it, wrapped
        tracker.feed(position(AUTOPILOT, x=north0 + speed * t, z=-30.0), t)
        tracker.feed(attitude(AUTOPILOT, yaw=yaw), t)
    t = times[0] + where * (times[-1] - times[0])
    pose = tracker.pose_at(t)
    assert pose.north_m == pytest.approx(north0 + speed * t, abs=1e-3)  # float32 on the wire
    assert math.remainder(pose.yaw_rad - (yaw0 + yaw_rate * t), 2 * math.pi) == pytest.approx(0.0, abs=1e-4)
    assert tracker.pose_at(times[0] - 0.01) is None  # nothing is invented before the history


def test_the_history_is_bounded() -> None:
    tracker = TelemetryTracker(1, history_s=1.0)
    for i in range(100):
        tracker.feed(position(AUTOPILOT, x=float(i)), i * 0.1)
        tracker.feed(attitude(AUTOPILOT), i * 0.1)
    assert tracker.pose_at(9.9 - 1.05) is None and tracker.pose_at(9.0).north_m == pytest.approx(90.0)


def test_a_new_home_moves_the_ground_under_every_sample_alike() -> None:
    tracker = TelemetryTracker(1)
    flying(tracker, 0.0, z=-40.0)
    tracker.feed(position(AUTOPILOT, z=-40.0), 0.1)
    home = dict(latitude=0, longitude=0, altitude=0, x=0.0, y=0.0, q=[1, 0, 0, 0], approach_x=0, approach_y=0, approach_z=0)
    tracker.feed(AUTOPILOT("home_position", z=-2.0, **home), 0.2)  # it re-armed 2 m up a hill
    assert tracker.latest().altitude_m == pytest.approx(38.0)
    assert tracker.pose_at(0.05).altitude_m == pytest.approx(38.0)


def gps(send: Sender, fix: int):
    return send("gps_raw_int", time_usec=0, fix_type=fix, lat=0, lon=0, alt=0, eph=80, epv=120, vel=0, cog=0, satellites_visible=12 if fix >= 3 else 0)


def ekf(send: Sender, flags: int):
    return send("ekf_status_report", flags=flags, velocity_variance=0.1, pos_horiz_variance=0.1, pos_vert_variance=0.1, compass_variance=0.1, terrain_alt_variance=0.0)


EKF_GOOD, EKF_CONST_POS = 0x37F, 0x80 | 0x01 | 0x04 | 0x20


def test_a_position_estimate_is_lost_only_after_it_was_good_and_found_again() -> None:
    tracker = TelemetryTracker(1)
    tracker.feed(gps(AUTOPILOT, 0), 0.0)
    assert tracker.position_lost is None  # never had a fix: a vehicle flying without GPS has lost nothing
    tracker.feed(gps(AUTOPILOT, 3), 1.0)
    assert tracker.position_lost is None
    tracker.feed(gps(AUTOPILOT, 1), 2.0)
    assert tracker.position_lost == "GPS fix lost (fix type 1)"
    tracker.feed(gps(AUTOPILOT, 6), 3.0)  # RTK fixed counts as a fix
    assert tracker.position_lost is None


def test_ardupilots_ekf_in_constant_position_mode_is_a_lost_position() -> None:
    tracker = TelemetryTracker(1)
    tracker.feed(ekf(AUTOPILOT, EKF_GOOD), 0.0)
    tracker.feed(gps(AUTOPILOT, 3), 0.0)
    assert tracker.position_lost is None
    tracker.feed(ekf(AUTOPILOT, EKF_CONST_POS), 1.0)
    assert tracker.position_lost is not None and "EKF" in tracker.position_lost
    tracker.feed(ekf(AUTOPILOT, EKF_GOOD & ~0x10), 2.0)  # no absolute horizontal position either
    assert tracker.position_lost is not None
    tracker.feed(ekf(AUTOPILOT, EKF_GOOD), 3.0)
    assert tracker.position_lost is None
    tracker.feed(gps(Sender(2, 1), 0), 4.0)  # another vehicle's GPS says nothing of this one
    assert tracker.position_lost is None


def global_position(send: Sender, relative_alt_m: float, vz_m_s: float = 0.0):
    return send("global_position_int", time_boot_ms=0, lat=0, lon=0, alt=0, relative_alt=int(relative_alt_m * 1000), vx=0, vy=0, vz=int(vz_m_s * 100), hdg=0)


def test_with_the_position_lost_and_local_position_stopped_the_height_above_home_flies_on() -> None:
    """ArduCopter stops LOCAL_POSITION_NED some 15 s after its GPS goes, and GLOBAL_POSITION_INT's
    height above home goes on: it stands in, north and east held, so the lander keeps fresh
    telemetry to land on vision by. Not while the position is good, nor while local position flows."""
    tracker = TelemetryTracker(1)
    tracker.feed(gps(AUTOPILOT, 3), 0.0)
    flying(tracker, 0.0, x=3.0, y=-4.0, z=-30.0)
    tracker.feed(global_position(AUTOPILOT, 12.0), 1.0)
    assert tracker.latest().t == 0.0  # the position is good: the stopped stream shows as stale
    tracker.feed(gps(AUTOPILOT, 0), 1.0)
    tracker.feed(position(AUTOPILOT, x=3.0, y=-4.0, z=-29.0), 1.1)
    tracker.feed(global_position(AUTOPILOT, 12.0), 1.2)
    assert -tracker.latest().down_m == pytest.approx(29.0)  # local position still flows
    for t in (2.0, 2.1):
        tracker.feed(attitude(AUTOPILOT), t)
        tracker.feed(global_position(AUTOPILOT, 25.0 - (t - 2.0), vz_m_s=1.0), t)
    latest = tracker.latest()
    assert latest.t == 2.1 and (latest.north_m, latest.east_m) == (3.0, -4.0)
    assert latest.altitude_m == pytest.approx(24.9) and latest.climb_m_s == pytest.approx(-1.0)
    assert tracker.pose_at(2.05).altitude_m == pytest.approx(24.95)
