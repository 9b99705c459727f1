"""Visual odometry over the downward camera (`perception/visual_odometry.py`): a known motion
over rendered scenes, flat and standing up, is recovered within the drift bound, and ground it
cannot read makes its steps not ok, with a reason."""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from riskland.config import Config
from riskland.control.lander import Event
from riskland.emulation.label_segmenter import LabelSegmenter
from riskland.emulation.loop import FlightConfig, fly_landing
from riskland.emulation.scene import Scene
from riskland.emulation.scene_camera import SceneCamera
from riskland.emulation.synthetic import SyntheticSpec, generate_scene
from riskland.geometry import CameraModel, Pose
from riskland.perception.classes import Cls
from riskland.perception.visual_odometry import OdometryParams, OdometryStep, VisualOdometry, ground_offsets

CAMERA = CameraModel()
FPS = 15.0
DRIFT_BOUND = 0.02  # of the distance flown (issue 41's target)


def fly_track(scene: Scene, altitude_m: float, seconds: float = 8.0, velocity_ne: tuple[float, float] = (3.0, -1.5)) -> tuple[list[OdometryStep], np.ndarray]:
    """A track with the attitude a flying multirotor has: tilted 2-3°, turning slowly, the
    altitude wandering 2 m. Returns the steps and the true positions."""
    camera = SceneCamera(scene, CAMERA)
    odometry = VisualOdometry(CAMERA)
    start = np.array([-8.0, 5.0])
    odometry.reset(*start)
    steps, truth = [], []
    for i in range(int(seconds * FPS)):
        t = i / FPS
        ne = start + np.array(velocity_ne) * t
        pose = Pose(float(ne[0]), float(ne[1]), -(altitude_m + 2.0 * math.sin(0.5 * t)), 0.04 * math.sin(1.1 * t), 0.05 * math.cos(0.7 * t), 0.4 + 0.03 * t)
        steps.append(odometry.update(camera.render(pose, t).image, t, pose))
        truth.append(ne)
    return steps, np.array(truth)


angle = st.floats(-0.25, 0.25)


@settings(max_examples=200, deadline=None)
@given(st.tuples(angle, angle, st.floats(-math.pi, math.pi), st.floats(5.0, 80.0)), st.tuples(angle, angle, st.floats(-math.pi, math.pi), st.floats(5.0, 80.0)),
       st.tuples(st.floats(-10.0, 10.0), st.floats(-10.0, 10.0)), st.tuples(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3)))
def test_a_ground_point_seen_twice_measures_the_displacement_exactly(first, second, moved, where) -> None:
    """The odometry's closed form, off₁(x₁) − off₂(x₂) = C₂ − C₁, for any attitude, altitude
    and motion, with a ground point below the first view (offset by a share of its altitude)."""
    (r1, p1, y1, h1), (r2, p2, y2, h2) = first, second
    before, after = Pose(0.0, 0.0, -h1, r1, p1, y1), Pose(moved[0], moved[1], -h2, r2, p2, y2)
    point = np.array([[where[0] * h1, where[1] * h1]])
    seen = CAMERA.ground_to_image(before, point), CAMERA.ground_to_image(after, point)
    if not all(np.isfinite(px).all() for px in seen):
        return  # behind one of the cameras: no pair to measure
    measured = ground_offsets(CAMERA, before, seen[0]) - ground_offsets(CAMERA, after, seen[1])
    assert np.allclose(measured[0], moved, atol=1e-6 * max(h1, h2))


@pytest.mark.parametrize("altitude_m", [20.0, 40.0, 60.0])
@pytest.mark.parametrize("heights", [False, True], ids=["flat", "2.5D"])
def test_a_known_motion_is_recovered_within_the_drift_bound(altitude_m: float, heights: bool) -> None:
    scene = generate_scene(3, SyntheticSpec(heights=heights, pedestrians=0, moving_cars=0, bikes=0))
    steps, truth = fly_track(scene, altitude_m)
    assert all(s.ok for s in steps), [s.reason for s in steps if not s.ok]
    flown = float(np.linalg.norm(truth[-1] - truth[0]))
    error = np.linalg.norm(np.array([s.position_ne for s in steps]) - truth, axis=1)
    assert error[-1] <= DRIFT_BOUND * flown, f"drifted {error[-1]:.2f} m over {flown:.1f} m"
    assert error.max() <= DRIFT_BOUND * flown
    velocity = np.array(steps[-1].velocity_ne_m_s)
    assert np.linalg.norm(velocity - (3.0, -1.5)) < 0.3
    assert all(np.isfinite(s.sigma_m) and s.inliers >= 25 for s in steps[1:])  # the first keys


def test_ground_without_texture_is_not_ok_and_says_why() -> None:
    """A uniform surface (calm water, a plain roof): no corners to follow."""
    n = 1200
    scene = Scene("water", np.full((n, n, 3), (140, 90, 40), np.uint8), 0.1, np.full((n, n), int(Cls.WATER), np.uint8))
    steps, _ = fly_track(scene, 30.0, seconds=2.0)
    later = steps[1:]
    assert not any(s.ok for s in later)
    assert all("corners" in s.reason and math.isinf(s.sigma_m) for s in later)


def fly_north(metres_a_frame: float, altitude_m: float, frames: int = 10) -> tuple[VisualOdometry, SceneCamera, OdometryStep]:
    """Level flight north over the synthetic block from the origin; the odometry, the camera and
    the last step."""
    camera = SceneCamera(generate_scene(3, SyntheticSpec(pedestrians=0, moving_cars=0, bikes=0)), CAMERA)
    odometry = VisualOdometry(CAMERA)
    odometry.reset(0.0, 0.0)
    for i in range(frames):
        pose = Pose.at(metres_a_frame * i, 0.0, altitude_m)
        step = odometry.update(camera.render(pose, i / FPS).image, i / FPS, pose)
    return odometry, camera, step


def test_through_frames_it_cannot_read_the_position_coasts_on_a_fading_velocity() -> None:
    """A guess for a caller that must go on, which neither stops dead nor walks off on a stale
    velocity (over a held spot, that walk would drag the vehicle after it)."""
    odometry, _, step = fly_north(0.2, 30.0)
    assert step.ok and abs(step.velocity_ne_m_s[0] - 3.0) < 0.2
    dark = np.zeros((CAMERA.height_px, CAMERA.width_px, 3), np.uint8)
    coasted = [odometry.update(dark, (10 + k) / FPS, Pose.at(2.0, 0.0, 30.0)) for k in range(int(3 * FPS))]
    assert not any(c.ok for c in coasted)
    tau = odometry.params.coast_tau_s
    assert coasted[0].north_m == pytest.approx(step.north_m + step.velocity_ne_m_s[0] * tau * (1 - math.exp(-1 / (FPS * tau))), abs=1e-6)
    assert np.all(np.diff([c.north_m for c in coasted]) > 0)  # it goes on the way it went…
    assert coasted[-1].north_m - step.north_m < step.velocity_ne_m_s[0] * tau * 1.001  # …but no further than v·τ
    assert abs(coasted[-1].velocity_ne_m_s[0]) < 0.01


def _with_odometry(enabled: bool) -> Config:
    config = Config()
    return dataclasses.replace(config, odometry=dataclasses.replace(config.odometry, enabled=enabled))


@pytest.mark.parametrize("start", [Pose.at(12.0, -20.0, 45.0, 1.0), Pose.at(-30.0, 15.0, 30.0, -2.0)])
def test_with_the_gps_lost_2_s_after_the_trigger_it_lands_on_vision_where_it_believes(start: Pose) -> None:
    """The autopilot's estimate drifts from the loss on (dead reckoning); the landing goes on by
    the odometry, lands clear of hazards by the scene's labels, and knows where it touched down."""
    scene = generate_scene(0)
    result = fly_landing(scene, start, _with_odometry(True), LabelSegmenter(), flight=FlightConfig(gps_loss_after_s=2.0), seed=3)
    assert result.final_state == "LANDED" and result.success, result.summary()
    assert result.position_error_m is not None and result.position_error_m <= 0.5
    assert result.without_gps_s is not None and result.without_gps_s > 8.0
    assert not any(d.event is Event.POSITION_LOST for d in result.decisions)
    # the track it believed and the true one agree all the way down
    truth = np.interp(result.believed[:, 0], result.trajectory[:, 0], result.trajectory[:, 1]), np.interp(result.believed[:, 0], result.trajectory[:, 0], result.trajectory[:, 2])
    assert np.max(np.hypot(result.believed[:, 1] - truth[0], result.believed[:, 2] - truth[1])) <= 0.5


def test_without_odometry_the_lost_position_aborts_and_the_autopilot_lands_where_it_drifts() -> None:
    scene = generate_scene(0)
    result = fly_landing(scene, Pose.at(12.0, -20.0, 45.0, 1.0), _with_odometry(False), LabelSegmenter(), flight=FlightConfig(gps_loss_after_s=2.0), seed=3)
    assert result.final_state == "ABORT"
    assert any(d.event is Event.POSITION_LOST for d in result.decisions)
    assert result.position_error_m is not None and result.position_error_m > 3.0  # the dead reckoning's drift


def test_over_ground_it_cannot_read_it_stops_steering_and_descends_where_it_is() -> None:
    """Calm water under the whole flight: the odometry has had no ok step within
    odometry.max_blind_s of the loss, so the lander stops steering (it holds the tilt it last
    steered, the wind's share) and sinks at lander.touchdown_rate_m_s where it is
    (docs/gps-denied.md says why that beats the autopilot's land mode)."""
    n = 2000
    # Labelled grass, so that the lander takes it, but plain at every scale as calm water is.
    scene = Scene("water", np.full((n, n, 3), (140, 90, 40), np.uint8), 0.1, np.full((n, n), int(Cls.GRASS), np.uint8), detail_contrast=0.0)
    config = _with_odometry(True)
    result = fly_landing(scene, Pose.at(0.0, 0.0, 30.0), config, LabelSegmenter(), flight=FlightConfig(gps_loss_after_s=2.0), seed=1)
    blind = next(d for d in result.decisions if d.event is Event.VISION_BLIND)
    assert 2.0 <= blind.t <= 2.1 and blind.state.value == "TOUCHDOWN" and blind.command.value == "none"
    assert result.final_state == "LANDED" and not any(d.event is Event.POSITION_LOST for d in result.decisions)
    after = [d.setpoint for d in result.decisions if d.t > blind.t and d.setpoint is not None]
    assert len({(round(sp.roll_deg, 6), round(sp.pitch_deg, 6)) for sp in after}) == 1  # steering nowhere
    assert all(sp.climb_m_s == -config.lander.touchdown_rate_m_s for sp in after)
    at_loss = result.trajectory[np.searchsorted(result.trajectory[:, 0], 2.0)]
    assert np.hypot(*(np.array(result.touchdown_ne) - at_loss[1:3])) < 2.0  # no wind: near where it was, after a 28 s sink


def test_when_the_gps_comes_back_the_position_blends_back_without_a_jump() -> None:
    """Lost from 2 s to 6 s while the autopilot's estimate drifts 1 m/s: the position flown by
    follows vision, then fades into the autopilot's over odometry.blend_s, no step above what
    the motion itself makes."""
    from riskland.perception.visual_position import VisualPosition
    from riskland.telemetry import Telemetry

    config = _with_odometry(True).odometry
    scene = generate_scene(3, SyntheticSpec(pedestrians=0, moving_cars=0, bikes=0))
    camera = SceneCamera(scene, CAMERA)
    visual = VisualPosition(config, CAMERA)
    flown, sources = [], []
    for i in range(int(12 * 30)):
        t = i / 30
        true_ne = np.array([2.0 * t, 0.5 * t])
        lost = 2.0 <= t < 6.0
        drift = np.array([1.0, 0.0]) * max(0.0, min(t, 6.0) - 2.0) if t < 6.0 else np.zeros(2)  # a fresh GPS fix is right
        telemetry = Telemetry(*(true_ne + drift), -30.0, t=t)
        if i % 2 == 0:
            visual.on_frame(camera.render(Pose.at(*true_ne, 30.0), t).image, t, telemetry, lost)
        corrected, state = visual.correct(telemetry, lost)
        flown.append((corrected.north_m, corrected.east_m, *true_ne))
        sources.append(state.source)
    flown = np.array(flown)
    assert sources[30] == "gps" and sources[100] == "vision" and sources[200] == "blend" and sources[-1] == "gps"
    assert np.max(np.hypot(*(flown[:, :2] - flown[:, 2:]).T)) < 0.3  # never the drifting estimate
    steps = np.hypot(*np.diff(flown[:, :2], axis=0).T)
    assert steps.max() < 2.1 / 30 + 0.05  # 2.06 m/s of motion, and no jump on top


@pytest.mark.parametrize("bias_m", [1.0, -1.5])
def test_a_barometers_bias_is_learnt_in_the_descent_and_the_scale_holds_to_the_last_metres(bias_m: float) -> None:
    """PX4 SIH's barometer read a metre low by the end of a landing on vision, and the ground's
    scale is the height: a third of the motion at 3 m. Descending from 12 m to 2.5 m, weaving at
    up to 2.4 m/s, with the reported altitude `bias_m` off the truth, the odometry finds the bias
    within 0.15 m and keeps the drift bound; told the bias cannot be learnt, it does not. (Flat
    ground: standing up, the bias learnt is the height above what fills the view, and this track
    flies into a crown at 5 m.)"""
    scene = generate_scene(3, SyntheticSpec(pedestrians=0, moving_cars=0, bikes=0))
    camera = SceneCamera(scene, CAMERA)
    frozen = dataclasses.replace(VisualOdometry(CAMERA).params, bias_min_count=10**9)
    errors, flown = {}, 0.0
    for learns, odometry in ((True, VisualOdometry(CAMERA)), (False, VisualOdometry(CAMERA, frozen))):
        odometry.reset(0.0, 0.0)
        previous = np.zeros(2)
        for i in range(int(9.5 * FPS)):
            t = i / FPS
            ne = np.array([2.4 * math.sin(0.5 * t), 0.6 * t])
            truth = Pose(float(ne[0]), float(ne[1]), -(12.0 - t), 0.03 * math.sin(t), 0.02 * math.cos(0.7 * t), 0.4)
            step = odometry.update(camera.render(truth, t).image, t, dataclasses.replace(truth, down_m=truth.down_m + bias_m))
            flown += float(np.linalg.norm(ne - previous)) if learns else 0.0
            previous = ne
        errors[learns] = float(np.linalg.norm(step.position_ne - ne))
        if learns:
            assert step.ok and step.height_bias_m == pytest.approx(bias_m, abs=0.15)
    assert errors[True] <= DRIFT_BOUND * flown, errors
    assert errors[False] > 3 * errors[True] and errors[False] > DRIFT_BOUND * flown, errors


def test_what_walks_through_the_view_does_not_carry_the_odometry_along() -> None:
    """2 m over plain paving (its grain only) a cart-sized box (1.6 m, a sharp checkered top)
    crosses below at 1.2 m/s, covering up to half the view, while the vehicle drifts 0.3 m/s.
    The box's corners are the strongest in view and it is the ground's that count: corners are
    found cell by cell, and the ground's are the ones where the last velocity puts them. (Over
    quad_video2 a person filling half the view took the median along, and the lander after
    it: 14.8 m off.)"""
    n = 800
    rng = np.random.default_rng(1)
    stains = cv2.GaussianBlur(rng.normal(0.0, 1.0, (n, n)).astype(np.float32), (0, 0), 4.0)
    grey = np.clip(128 + 6 * stains / stains.std(), 0, 255).astype(np.uint8)
    camera = SceneCamera(Scene("paving", cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR), 0.05, np.full((n, n), int(Cls.PAVED), np.uint8)), CAMERA)
    odometry = VisualOdometry(CAMERA)
    start = np.array([1.0, -1.0])
    odometry.reset(*start)
    covered = []
    squares = [(a, b) for a in range(4) for b in range(4)]
    for i in range(int(4 * FPS)):
        t = i / FPS
        ne = start + np.array([0.3, 0.1]) * t
        pose = Pose(float(ne[0]), float(ne[1]), -2.0, 0.02 * math.sin(t), 0.02 * math.cos(t), 0.2)
        image = camera.render(pose, t).image.copy()
        corner = start + np.array([-2.8 + 1.2 * t, -0.8])
        for a, b in squares:  # the top, 4 × 4 squares of dark and light
            square = corner + 0.4 * np.array([[a, b], [a, b + 1], [a + 1, b + 1], [a + 1, b]], float)
            colour = (30, 30, 30) if (a + b) % 2 else (230, 230, 230)
            cv2.fillConvexPoly(image, np.round(CAMERA.ground_to_image(pose, square)).astype(np.int32), colour)
        box = corner + np.array([[0.0, 0.0], [0.0, 1.6], [1.6, 1.6], [1.6, 0.0]])
        mask = np.zeros(image.shape[:2], np.uint8)
        cv2.fillConvexPoly(mask, np.round(CAMERA.ground_to_image(pose, box)).astype(np.int32), 1)
        covered.append(mask.mean())
        step = odometry.update(image, t, pose)
    assert max(covered) > 0.35
    assert step.ok and np.hypot(*(step.position_ne - ne)) < 0.05, (step, ne)


def test_a_step_that_no_multirotor_could_fly_is_not_ok() -> None:
    """The whole view jumps 1.5 m between two frames 1/15 s apart (a frame from elsewhere, a
    stale timestamp): 22 m/s of velocity change is no vehicle's, and the track coasts on."""
    odometry, camera, step = fly_north(0.1, 15.0)
    assert step.ok
    elsewhere = Pose.at(1.0 + 1.5, 0.0, 15.0)
    jumped = odometry.update(camera.render(elsewhere, 10 / FPS).image, 10 / FPS, Pose.at(1.0, 0.0, 15.0))
    assert not jumped.ok and "velocity change" in jumped.reason, jumped
    assert jumped.north_m == pytest.approx(step.north_m + step.velocity_ne_m_s[0] * odometry.params.coast_tau_s * (1 - math.exp(-1 / (FPS * odometry.params.coast_tau_s))), abs=1e-6)


def fly_over_a_roof(params: OdometryParams, roof_m: float = 7.0) -> float:
    """North at 4 m/s, 20 m over a roof `roof_m` up that fills 70% of the view's width, with
    the ground showing either side; how far the odometry ends from the truth, as a share of the
    12 m flown."""
    n, mpp = 1200, 0.05
    rng = np.random.default_rng(3)
    stains = cv2.GaussianBlur(rng.normal(0.0, 1.0, (n, n)).astype(np.float32), (0, 0), 3.0)
    grey = np.clip(128 + 20 * stains / stains.std(), 0, 255).astype(np.uint8)
    east = (np.arange(n) - n / 2) * mpp
    half_width = 0.35 * 2.0 * (20.0 - roof_m) * math.tan(math.radians(CAMERA.hfov_deg / 2))
    heights = np.broadcast_to(np.where(np.abs(east) < half_width, roof_m, 0.0).astype(np.float32), (n, n)).copy()
    scene = Scene("roof", cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR), mpp, np.full((n, n), int(Cls.PAVED), np.uint8), heights_m=heights)
    camera, odometry = SceneCamera(scene, CAMERA), VisualOdometry(CAMERA, params)
    start = np.array([-6.0, 0.0])
    odometry.reset(*start)
    for i in range(int(3 * FPS) + 1):
        t = i / FPS
        ne = start + np.array([4.0, 0.0]) * t
        pose = Pose(float(ne[0]), float(ne[1]), -20.0, 0.02 * math.sin(t), 0.03, 0.0)
        step = odometry.update(camera.render(pose, t).image, t, pose)
    assert step.ok, step
    return float(np.hypot(*(step.position_ne - ne))) / 12.0


@pytest.mark.parametrize("roof_m", [7.0, 11.0])
def test_over_ground_that_is_mostly_roof_it_follows_the_ground_under_it(roof_m: float) -> None:
    """A roof holding most of the corners takes their median along, and measures the way flown
    20/(20 − roof) too long; the ground is the lowest layer, and the odometry is the ground's.
    (Over quad_video0's 7 m roofs from 20 m, the median's track ended 4.3 m off by the
    touchdown; over hyang_video8's 11 m ones, where the ground lies 24 m below the roof in the
    roof's own scale, 3.6 m.)"""
    assert fly_over_a_roof(OdometryParams(), roof_m) <= DRIFT_BOUND
    assert fly_over_a_roof(OdometryParams(layer_min_depth_m=math.inf), roof_m) > 0.2  # the median alone follows the roof
