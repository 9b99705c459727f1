"""One typed configuration for every parameter of the method, loaded from TOML.

Each field carries its documentation, unit and valid range in its metadata, so the loader can
reject an unknown key or an out-of-range value with a message that names the key, and
`riskland config` can print the documented defaults.
"""

from __future__ import annotations

import dataclasses
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from collections.abc import Iterator
from typing import Any, get_args, get_origin, get_type_hints

from riskland.errors import ConfigError


def param(
    default: Any,
    doc: str,
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    choices: tuple[str, ...] | None = None,
) -> Any:
    """A documented config field; `lo`/`hi` bound it (inclusive unless `lo_open`)."""
    return field(
        default=default,
        metadata={"doc": doc, "lo": lo, "hi": hi, "lo_open": lo_open, "choices": choices},
    )


@dataclass(frozen=True)
class CameraConfig:
    width_px: int = param(640, "Image width.", lo=16, hi=8192)
    height_px: int = param(360, "Image height.", lo=16, hi=8192)
    hfov_deg: float = param(82.1, "Horizontal field of view (VIVA-SAFELAND's camera).", lo=1.0, hi=170.0)
    mount: str = param(
        "body",
        "'body': fixed to the airframe, tilts with it. 'gimbal': held nadir, turns with yaw only.",
        choices=("body", "gimbal"),
    )
    source: str = param(
        "scene",
        "Where `riskland serve` gets its frames: 'scene' renders camera.scene at the pose the autopilot reports "
        "(SITL has no camera of its own); 'device' (V4L2), 'file', 'rtsp' or 'gstreamer' read camera.uri through OpenCV.",
        choices=("scene", "device", "file", "rtsp", "gstreamer"),
    )
    uri: str = param(
        "", "What the OpenCV sources open: /dev/video0 (or its index), a video file, an rtsp:// URL, or a GStreamer pipeline ending in appsink."
    )
    loop: bool = param(False, "'file': play it again from the start when it ends. Off, its end is a camera lost.")
    open_timeout_s: float = param(5.0, "A camera source that gives no frame within this long at start is an error.", lo=0.0, lo_open=True)
    render_at: str = param(
        "estimate",
        "Where the 'scene' source renders each frame from: 'estimate', the pose the autopilot reports; 'simulator', where SITL says the "
        "vehicle really is (PX4 SIH's HIL_STATE_QUATERNION, ArduPilot's SIMSTATE), so that a drifting estimate without GPS is seen as a "
        "real camera would see it, and the touchdown is judged where the vehicle really stands. Falls back to the estimate while the "
        "simulator sends no truth.",
        choices=("estimate", "simulator"),
    )
    scene: str = param("builtin", "The scene of the 'scene' source: 'builtin' (the synthetic block, seeded by camera.seed) or a scene manifest.")
    seed: int = param(0, "Seed of the built-in scene.", lo=0)
    origin_ne_m: tuple[float, float] = param(
        (0.0, 0.0), "Where the scene's centre lies in the autopilot's local NED frame (north, east); its EKF origin by default."
    )


@dataclass(frozen=True)
class MemoryConfig:
    resolution_m: float = param(0.1, "Ground size of one cell of the global risk map.", lo=0.01, hi=2.0)
    size_cells: int = param(
        2048,
        "Side of the square scrolling window, in cells; bounds memory to size_cells² bytes (5· with memory.hold_s: a time per cell).",
        lo=64,
        hi=16384,
    )
    hold_s: float = param(
        0.0,
        "How long a remembered level holds against a lower one the camera sees now, after it was last seen; "
        "0 turns expiry off: the paper's pure maximum, under which walking people leave permanent trails and one misread frame raises ground for good.",
        lo=0.0,
    )


@dataclass(frozen=True)
class RiskConfig:
    high_level: int = param(3, "γ_r: risk level counted as high risk by the metrics.", lo=1, hi=4)
    unknown_level: int = param(4, "Risk given to ground never seen; unknown ground is not safe.", lo=0, hi=4)
    safe_max: float = param(
        1.5,
        "Largest expanded risk at the chosen spot for it to count as a safe spot: grass or soil (level 0-1), not paving (2). "
        "2.5 lets open paving count: searches end sooner, but over the busy plaza of hyang_video8 fewer landings succeed.",
        lo=0.0,
        hi=4.0,
    )


@dataclass(frozen=True)
class ExpansionConfig:
    switch_altitude_m: float = param(
        120.0,
        "Above it: large Gaussian only. Below: dilation, then moderate Gaussian. The paper switches at 30 m; the default keeps the margin "
        "up to 120 m (the legal ceiling in most countries), as a spot chosen under the Gaussian alone was lost at 30 m once the margin "
        "showed it next to riskier ground: over three synthetic scenes 58/60 landings in 19.0 s, worst 28.7 s, against 57/60 in 20.2 s, worst 54.2 s.",
        lo=0.0,
        lo_open=True,
    )
    large_sigma_m: float = param(2.0, "σ of the large Gaussian (above the switch altitude).", lo=0.0)
    moderate_sigma_m: float = param(0.5, "σ of the moderate Gaussian (below the switch altitude).", lo=0.0)
    dilation_high_m: float = param(1.5, "k_d at the switch altitude: dilation radius.", lo=0.0)
    dilation_low_m: float = param(
        1.5,
        "k_d at the ground; k_d(z) moves linearly towards it from dilation_high_m. As wide as dilation_high_m by default: a margin that shrank near the ground (0.3 m) let a hedge or planted bed 1.5–2.5 m wide pass for a landing spot over real campus ground.",
        lo=0.0,
    )


@dataclass(frozen=True)
class SelectionConfig:
    alpha: float = param(1.0, "α: weight of the expanded risk in the cost V.", lo=0.0)
    beta_per_m: float = param(0.05, "β: cost per metre of ground distance from the point below the vehicle.", lo=0.0)
    alternatives: int = param(3, "How many next-best distinct spots to report.", lo=0, hi=16)
    separation_m: float = param(3.0, "Least ground distance between reported spots.", lo=0.0, lo_open=True)
    switch_margin: float = param(
        0.15,
        "Hysteresis: a spot away from the current p̄ must cost this much less than the best spot near p̄ "
        "to take its place; 0 is the paper's plain argmin.",
        lo=0.0,
    )
    keep_while_safe: bool = param(
        True,
        "Keep p̄ against any other spot while the best spot near it stays safe (expanded risk at most risk.safe_max); "
        "once it is not, switch_margin decides. Over real campus ground the lawn right below a low vehicle can read riskier "
        "than a lawn 6 m off, and the other way round once the vehicle is there: by the margin alone the choice went back and forth. "
        "Off: the margin alone.",
    )
    keep_out_of_view: bool = param(
        True,
        "While p̄ is out of the camera's view (a body-fixed camera tilts away from the spot it flies to), keep it, at the risk "
        "last seen there, unless the view offers a spot cheaper by switch_margin (and, with keep_while_safe, p̄ is no longer "
        "safe). Off: the paper's choice from the view alone.",
    )


@dataclass(frozen=True)
class StabilizerConfig:
    window: int = param(10, "N: how many recent candidates are averaged into p̄.", lo=1, hi=1000)
    average: str = param(
        "medoid",
        "How p̄ sums them up: 'medoid' (the candidate nearest the others, always a spot that was chosen) or 'median' (per axis) "
        "are deaf to a candidate that flickers to a far spot for a frame or two, which drags the paper's 'mean' past τ and restarts the count.",
        choices=("median", "medoid", "mean"),
    )
    consistency_steps: int = param(10, "M: steps with ‖p̄ − c‖ < τ needed before descending.", lo=1, hi=1000)
    tau_m: float = param(
        2.5,
        "τ: radius on the ground within which p̄ counts as below the vehicle; the horizontal control closes the rest during the descent. "
        "Over the Stanford campus, 2.5 against 1.5 cut the mean landing time by 1.4 s at the same success, judged by the maps (docs/trials.md).",
        lo=0.0, lo_open=True,
    )


@dataclass(frozen=True)
class ControlConfig:
    tilt_limit_deg: float = param(20.0, "Largest commanded roll or pitch.", lo=1.0, hi=45.0)
    horizontal_kp: float = param(0.065, "Tilt per metre of horizontal error (rad/m).", lo=0.0)
    horizontal_kd: float = param(0.11, "Tilt per m/s of horizontal speed (rad·s/m), on the measurement.", lo=0.0)
    horizontal_error_limit_m: float = param(8.0, "Horizontal error is clipped to this, which caps approach speed.", lo=0.0, lo_open=True)
    horizontal_ki: float = param(0.03, "Tilt per metre·second of horizontal error (rad/(m·s)): takes out wind; 0 is the paper's PD.", lo=0.0)
    horizontal_integral_limit_deg: float = param(12.0, "Most tilt the integral may hold (anti-windup); enough for about 7 m/s of wind.", lo=0.0, hi=45.0)
    horizontal_integral_zone_m: float = param(3.0, "The integral only runs within this distance of the target.", lo=0.0)
    horizontal_integral_speed_m_s: float = param(
        0.5, "…and only while the vehicle's velocity, averaged over 1 s, is under this: wind holds it still off its target, a chase does not.", lo=0.0, lo_open=True
    )
    horizontal_integral_leak_s: float = param(
        5.0, "Outside the zone the integral bleeds off with this time constant, so a stale wind estimate cannot hold the vehicle off a new target.", lo=0.0, lo_open=True
    )
    altitude_kp: float = param(1.0, "Climb rate per metre of altitude error (1/s).", lo=0.0)
    altitude_kd: float = param(0.2, "Climb rate per m/s of vertical speed, on the measurement.", lo=0.0)
    derivative_tau_s: float = param(0.1, "Time constant of the low-pass filter on every derivative.", lo=0.0)
    max_climb_m_s: float = param(2.0, "Largest commanded climb rate.", lo=0.0, lo_open=True)
    max_descent_m_s: float = param(4.5, "Largest commanded descent rate; above descent.fast_rate_m_s, or it caps the descent.", lo=0.0, lo_open=True)


@dataclass(frozen=True)
class DescentConfig:
    rate_m_s: float = param(2.0, "Δz per second: how fast the altitude target drops while consistent, low down or near a hazard (the paper's one rate).", lo=0.0, lo_open=True)
    fast_rate_m_s: float = param(
        4.0, "Δz per second high up over clear ground; equal to rate_m_s, the paper's single rate. control.max_descent_m_s must allow it.", lo=0.0, lo_open=True
    )
    slow_below_m: float = param(6.0, "At or below this altitude the target drops at rate_m_s.", lo=0.0)
    fast_above_m: float = param(12.0, "From this altitude up, clear ground gives the whole of fast_rate_m_s; linear in between.", lo=0.0, lo_open=True)
    clear_m: float = param(
        3.0, "Ground counts as clear when the nearest high-risk pixel is this far from the spot; nearer, the extra speed shrinks in proportion.", lo=0.0, lo_open=True
    )
    max_lead_m: float = param(
        5.0, "The altitude target never runs further than this below the vehicle; it must exceed 1.2·fast_rate_m_s/altitude_kp or it caps the descent rate.", lo=0.0, lo_open=True
    )
    hold_lead_m: float = param(
        0.5,
        "While the spot is not consistent, the altitude target stays at most this far below the vehicle, so a lost spot stops the descent near where it was; 0 holds exactly there, which stalls the descent when gusts make consistency flicker.",
        lo=0.0,
    )


@dataclass(frozen=True)
class LanderConfig:
    final_altitude_m: float = param(
        2.0, "Below it control is handed to the autopilot's own land mode; on vision (the position lost), riskland flies these metres itself.", lo=0.0, lo_open=True
    )
    touchdown_rate_m_s: float = param(1.0, "On vision, the sink rate of the last final_altitude_m, held over the spot by the odometry.", lo=0.1, hi=3.0)
    takeover_timeout_s: float = param(3.0, "Abort if offboard control is not confirmed by then.", lo=0.0, lo_open=True)
    frame_timeout_s: float = param(1.0, "Abort after this long without a usable camera frame.", lo=0.0, lo_open=True)
    telemetry_timeout_s: float = param(
        1.0, "Abort after this long without usable telemetry, commanding nothing more: the link may be what failed, so the autopilot's own failsafe acts.", lo=0.0, lo_open=True
    )
    search_timeout_s: float = param(20.0, "T: how long to look for a consistent safe spot before the policy applies.", lo=0.0, lo_open=True)
    no_safe_spot_s: float = param(
        1.0,
        "Apply the no-spot policy before T once the view has offered no safe spot at all (the best, p̄ kept out of view included, above risk.safe_max) "
        "for this long: waiting shows nothing new over ground that is all paving or roofs. 0 waits out T, as the paper does.",
        lo=0.0,
    )
    no_spot_policy: str = param(
        "descend_best",
        "After T without a consistent safe spot: 'descend_best' lands on the best spot seen; "
        "'climb' climbs to widen the view, up to the ceiling, then descends on the best. "
        "A further T without the best spot holding still under the vehicle fixes the target where p̄ is, and lands there at the slow rate.",
        choices=("descend_best", "climb"),
    )
    climb_step_m: float = param(5.0, "Climb per application of the 'climb' policy.", lo=0.0, lo_open=True)
    ceiling_m: float = param(60.0, "Highest altitude the 'climb' policy may reach.", lo=0.0, lo_open=True)
    abort_mode: str = param("land", "Autopilot mode handed control on ABORT (but for lost telemetry) and on a shutdown in control.", choices=("land", "hold"))
    cancel_mode: str = param("hold", "Autopilot mode handed control on an operator cancel.", choices=("land", "hold"))


@dataclass(frozen=True)
class PerceptionConfig:
    risk_table: str = param("", "Class→risk TOML (`class = level`); empty for the built-in table.")
    segmenter: str = param("network", "`network` (the trained U-Net) or `oracle` (the scene's own labels, emulation only).", choices=("network", "oracle"))
    model: str = param("", "Network file (.onnx, .ts or .pt); empty for the shipped models/riskland-unet.onnx.")
    threads: int = param(2, "CPU threads for the network.", lo=1, hi=64)
    min_confidence: float = param(
        0.0,
        "Confidence-aware risk: where the network's top class probability is below this, the pixel's risk is raised to "
        "unsure_level, never lowered; 0 turns it off. Needs a model exported with its confidence (riskland export --with-confidence).",
        lo=0.0, hi=1.0,
    )
    unsure_level: int = param(3, "The risk level at least given to pixels the network is unsure of (see min_confidence).", lo=0, hi=4)


@dataclass(frozen=True)
class HeightConfig:
    enabled: bool = param(
        False,
        "Height from motion: what stands up in the parallax between frames becomes high risk beside the network's risk. "
        "Unknown height (too short a baseline, no texture) changes nothing.",
    )
    source: str = param(
        "motion",
        "'motion': height from the camera's own parallax; 'depth': from a depth camera's frames (in emulation the rendered depth "
        "with a stereo pair's noise); 'both': per pixel the more certain.",
        choices=("motion", "depth", "both"),
    )
    depth_baseline_m: float = param(0.065, "The depth camera's stereo baseline: its depth noise grows as Z² over it.", lo=0.01, hi=1.0)
    depth_range_m: float = param(15.0, "The depth camera's range; beyond it the height is unknown.", lo=0.5, hi=100.0)
    work_width_px: int = param(640, "Frames are resized to this width for the flow: its cost and its resolution.", lo=64, hi=4096)
    solve_stride_px: int = param(
        2, "The flow runs on every pixel of the working size; heights are solved on every this many of each row and column, each for its block.", lo=1, hi=8
    )
    every_frames: int = param(
        2, "Heights are estimated on every this many frames (each is kept for the parallax): the memory keeps what stood up between them.", lo=1, hi=100
    )
    history_s: float = param(3.0, "How far back an earlier frame may be taken from for the parallax.", lo=0.1, hi=30.0)
    min_baseline_m: float = param(
        1.5, "The earlier frame is the latest at least this far from the camera now (else the farthest kept).", lo=0.0, hi=100.0
    )
    sweep_heights_m: tuple[float, ...] = param(
        (0.0,),
        "The planes the earlier frame is warped through before the flow (metres): what stands near one moves little, so its flow holds. "
        "One flow per plane; (0, 6) gains a few points on tall roofs at twice the cost.",
    )
    max_sigma_m: float = param(0.5, "Heights less certain than this (one standard deviation) are unknown.", lo=0.01, hi=10.0)
    flow_sigma_px: float = param(0.35, "The flow's noise at the working size, from which each height's certainty follows.", lo=0.01, hi=10.0)
    elevated_m: float = param(1.0, "What stands at least this high above the fitted ground is high risk.", lo=0.1, hi=50.0)
    step_m: float = param(
        0.5, "Where the height changes by more than this within step_window_m, the ground is a step no vehicle stands on: high risk.", lo=0.05, hi=50.0
    )
    step_window_m: float = param(0.5, "The ground width over which step_m is measured.", lo=0.05, hi=10.0)
    step_noise_sigmas: float = param(
        2.0, "A step must also exceed this many of the largest height σ within step_window_m (a depth camera's σ grows as Z²).", lo=0.0, hi=10.0
    )
    min_width_m: float = param(
        0.8, "What stands up (or steps) narrower than this is taken for the flow's noise, not raised (0: keep every pixel).", lo=0.0, hi=20.0
    )
    max_ground_offset_m: float = param(
        2.0,
        "The ground is fitted, not taken from the altitude; a fit further than this from the altitude's ground plane is refused "
        "(a roof filling the view is not the ground).",
        lo=0.0, hi=100.0,
    )
    surface_radius_m: float = param(
        1.0,
        "The descent flies its altitude over the surface under the spot, the median height seen within this radius of it "
        "(the datum where no estimate saw it): it slows, and hands over to the land mode, over a platform as over the ground.",
        lo=0.1, hi=10.0,
    )


@dataclass(frozen=True)
class OdometryConfig:
    enabled: bool = param(
        False,
        "Visual odometry over the downward camera: with the position lost, the landing goes on, placed by how the ground moves in the "
        "frames (with the autopilot's attitude and altitude) from the last good position, instead of aborting.",
    )
    max_blind_s: float = param(
        2.0, "How long the odometry may go without an ok step (too little texture, blur) before the lander stops steering and descends where it is.", lo=0.0, hi=60.0
    )
    blend_s: float = param(3.0, "When the GPS comes back, the visual position is blended into the autopilot's over this long, without a jump.", lo=0.0, hi=60.0)
    compare_window_s: float = param(
        10.0, "While the GPS is good the odometry runs beside it from a fresh start every this long; the log gives its drift over each window.", lo=1.0, hi=600.0
    )
    min_inliers: int = param(15, "Fewer tracked ground corners than this that agree on the motion: the frame's step is not ok.", lo=3, hi=1000)


@dataclass(frozen=True)
class LinkConfig:
    url: str = param(
        "udpin://127.0.0.1:14540",
        "The autopilot link: tcp://HOST:PORT (ArduPilot SITL), udpin://HOST:PORT (PX4's onboard link), "
        "udpout://HOST:PORT or serial:///dev/DEVICE:BAUD.",
    )
    system_id: int = param(1, "The companion's MAVLink system id: normally the vehicle's own.", lo=1, hi=255)
    component_id: int = param(191, "The companion's component id, the one a ground station addresses its trigger to (191: onboard computer).", lo=1, hi=255)
    setpoint_component_id: int = param(195, "Component id of the MAVSDK core that streams the setpoints; not component_id.", lo=1, hi=255)
    autopilot_system_id: int = param(1, "System id of the autopilot to follow and take over.", lo=1, hi=255)
    connect_timeout_s: float = param(30.0, "How long `serve` waits at start for the autopilot's first HEARTBEAT.", lo=0.0, lo_open=True)
    telemetry_rate_hz: float = param(30.0, "Rate asked of the autopilot for position and attitude.", lo=2.0, hi=200.0)


@dataclass(frozen=True)
class TriggerConfig:
    command: int = param(31010, "COMMAND_LONG id that triggers the emergency landing (MAV_CMD_USER_1).", lo=0, hi=65535)
    cancel_command: int = param(31011, "COMMAND_LONG id that cancels it and hands back (MAV_CMD_USER_2).", lo=0, hi=65535)
    accept_system_ids: tuple[int, ...] = param((255,), "System ids whose commands count, besides the autopilot's (255: the usual ground station).", lo=1, hi=255)
    heartbeat_critical: bool = param(True, "Trigger on the autopilot's HEARTBEAT system_status CRITICAL or EMERGENCY (its failsafes).")
    battery_critical: bool = param(True, "Trigger on BATTERY_STATUS charge_state CRITICAL or EMERGENCY.")
    battery_remaining_pct: int = param(0, "Also trigger at or below this remaining charge (%); 0 disables.", lo=0, hi=100)
    statustext: bool = param(True, "Trigger on STATUSTEXT of severity CRITICAL or worse.")
    statustext_regex: str = param("", "Only STATUSTEXT matching this regular expression triggers; empty for any.")
    land_or_rtl: bool = param(False, "Trigger when the autopilot enters LAND or RTL by itself.")
    position_lost: bool = param(
        False,
        "Trigger when the autopilot loses its position estimate (the GPS fix, ArduPilot's EKF flags). Without odometry.enabled riskland cannot place a spot without one, so the trigger is logged and refused and the autopilot's own failsafe lands; with it, the landing goes on by vision.",
    )
    debounce_samples: int = param(2, "A failsafe state must show in this many messages in a row (commands and texts act at once).", lo=1, hi=100)
    min_altitude_m: float = param(5.0, "No takeover below this altitude: the vehicle must also be armed and in the air.", lo=0.0)
    signing_key: str = param("", "MAVLink 2 signing: 64 hex digits; when set, only signed commands count. Empty: off.")


@dataclass(frozen=True)
class ServiceConfig:
    control_rate_hz: float = param(30.0, "Rate of the control loop, independent of inference.", lo=5.0, hi=200.0)
    perception_rate_hz: float = param(15.0, "Most frames segmented per second during the emergency.", lo=1.0, hi=100.0)
    warm_rate_hz: float = param(
        2.0,
        "Frames segmented per second in STANDBY while the vehicle could be taken over, so hazards seen before a failsafe are already in the risk memory; 0 starts each emergency with an empty memory, as the paper does.",
        lo=0.0,
        hi=100.0,
    )
    stall_timeout_s: float = param(
        0.5, "The watchdog hands back when the control loop, in control, has not stepped for this long (MAVSDK would hold the last setpoint).", lo=0.0, lo_open=True
    )
    status_interval_s: float = param(10.0, "Seconds between status lines in STANDBY.", lo=0.0, lo_open=True)
    state_dir: str = param(
        "",
        "Folder for the emergency record that lets a restarted service resume a landing. systemd's $STATE_DIRECTORY wins; empty: state/ inside log.dir.",
    )
    resume_within_s: float = param(
        120.0,
        "A service that starts and finds an emergency record this fresh takes over again at once, if the vehicle is still armed, in the air and above triggers.min_altitude_m; 0: never resume.",
        lo=0.0,
    )


@dataclass(frozen=True)
class LogConfig:
    dir: str = param("riskland-logs", "Folder for the flight logs (JSON lines) and one landing-<UTC time>.json per emergency.")
    rotate_mb: float = param(64.0, "Start a new flight log once the current one is this large, in STANDBY only (an emergency stays whole in one file); 0: never.", lo=0.0)
    keep_mb: float = param(
        1024.0, "Delete the oldest flight logs once they are this large together (landing records, pictures and videos stay); 0: keep them all.", lo=0.0
    )
    video: bool = param(
        False,
        "Also write landing-<UTC time>.mp4 per emergency: each frame with its risk and the spots chosen, as riskland replay draws them. Costs CPU for the drawing and the H.264 encoder.",
    )


@dataclass(frozen=True)
class GcsConfig:
    statustext: bool = param(
        True,
        "Tell the ground station in STATUSTEXT from the companion's own component: each state change and hand-back with its reason, "
        "progress while landing, refused triggers, a lost camera or telemetry, the landing's outcome.",
    )
    min_severity: str = param(
        "info",
        "The least severe STATUSTEXT sent; QGroundControl speaks warning and worse aloud.",
        choices=("emergency", "alert", "critical", "error", "warning", "notice", "info", "debug"),
    )
    progress_period_s: float = param(5.0, "Seconds between progress texts (altitude, distance to the spot, its risk) while searching and descending; 0: none.", lo=0.0)
    max_texts_per_s: float = param(1.0, "STATUSTEXT rate limit over time (a burst of 8 may go at once), so that no failure floods the link.", lo=0.0, lo_open=True)
    video_url: str = param(
        "",
        "Stream the annotated camera view (the risk tint, p*, p-bar and the tau circle) as H.264 over RTP to udp://HOST:PORT, "
        "the ground station's address; QGroundControl listens on port 5600. Empty: off.",
    )
    video_fps: float = param(5.0, "Most frames a second streamed to video_url.", lo=0.0, hi=30.0, lo_open=True)
    video_kbps: int = param(500, "Bit rate of the stream to video_url.", lo=50, hi=20000)


@dataclass(frozen=True)
class VehicleConfig:
    ardupilot_climb_up_m_s: float = param(2.5, "ArduCopter's climb at full thrust in GUIDED (WP_SPD_UP); read from the autopilot when it answers.", lo=0.0, lo_open=True)
    ardupilot_climb_down_m_s: float = param(1.5, "ArduCopter's sink at zero thrust in GUIDED (WP_SPD_DN); read from the autopilot when it answers.", lo=0.0, lo_open=True)
    px4_hover_thrust: float = param(0.5, "PX4's hover thrust (MPC_THR_HOVER), where the climb loop starts; read from the autopilot when it answers.", lo=0.05, hi=0.95)
    px4_climb_kp: float = param(0.1, "PX4 climb loop: thrust per m/s of climb-rate error.", lo=0.0)
    px4_climb_ki: float = param(0.05, "PX4 climb loop: thrust per metre of integrated climb-rate error (learns the true hover thrust).", lo=0.0)
    min_thrust: float = param(0.1, "Least thrust sent to PX4.", lo=0.0, hi=1.0)
    max_thrust: float = param(0.9, "Most thrust sent to PX4.", lo=0.0, hi=1.0)


@dataclass(frozen=True)
class Config:
    camera: CameraConfig = field(default_factory=CameraConfig)
    memory: MemoryConfig = field(default_factory=MemoryConfig)
    risk: RiskConfig = field(default_factory=RiskConfig)
    expansion: ExpansionConfig = field(default_factory=ExpansionConfig)
    selection: SelectionConfig = field(default_factory=SelectionConfig)
    stabilizer: StabilizerConfig = field(default_factory=StabilizerConfig)
    control: ControlConfig = field(default_factory=ControlConfig)
    descent: DescentConfig = field(default_factory=DescentConfig)
    lander: LanderConfig = field(default_factory=LanderConfig)
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    height: HeightConfig = field(default_factory=HeightConfig)
    odometry: OdometryConfig = field(default_factory=OdometryConfig)
    link: LinkConfig = field(default_factory=LinkConfig)
    triggers: TriggerConfig = field(default_factory=TriggerConfig)
    service: ServiceConfig = field(default_factory=ServiceConfig)
    log: LogConfig = field(default_factory=LogConfig)
    gcs: GcsConfig = field(default_factory=GcsConfig)
    vehicle: VehicleConfig = field(default_factory=VehicleConfig)


def _check_tuple(key: str, value: Any, kind: Any, meta: dict[str, Any]) -> tuple:
    """A TOML array for a `tuple[T, ...]` (any length) or `tuple[T, T]` (that length) field."""
    args = get_args(kind)
    if not isinstance(value, (list, tuple)):
        raise ConfigError(f"{key}: expected an array, got {value!r}")
    if args[-1] is not Ellipsis and len(value) != len(args):
        raise ConfigError(f"{key}: expected {len(args)} values, got {len(value)}")
    return tuple(_check_value(f"{key}[{i}]", v, args[0], meta) for i, v in enumerate(value))


def _check_value(key: str, value: Any, kind: type, meta: dict[str, Any]) -> Any:
    if get_origin(kind) is tuple:
        return _check_tuple(key, value, kind, meta)
    if kind is bool or isinstance(value, bool):
        if kind is not bool or not isinstance(value, bool):
            raise ConfigError(f"{key}: expected {kind.__name__}, got {value!r}")
        return value
    if kind is int:
        if not isinstance(value, int):
            raise ConfigError(f"{key}: expected an integer, got {value!r}")
    elif kind is float:
        if not isinstance(value, (int, float)):
            raise ConfigError(f"{key}: expected a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"{key}: must be finite, got {value!r}")
    elif kind is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key}: expected a string, got {value!r}")
        if meta["choices"] and value not in meta["choices"]:
            raise ConfigError(f"{key}: must be one of {', '.join(meta['choices'])}; got {value!r}")
        return value
    lo, hi = meta["lo"], meta["hi"]
    if lo is not None and (value <= lo if meta["lo_open"] else value < lo):
        raise ConfigError(f"{key}: must be {'>' if meta['lo_open'] else '≥'} {lo}, got {value!r}")
    if hi is not None and value > hi:
        raise ConfigError(f"{key}: must be ≤ {hi}, got {value!r}")
    return value


def _build(cls: type, data: dict[str, Any], prefix: str) -> Any:
    if not isinstance(data, dict):
        raise ConfigError(f"{prefix.rstrip('.') or 'config'}: expected a table, got {data!r}")
    hints = get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(f"{prefix}{unknown[0]}: unknown key (known: {', '.join(sorted(fields))})")
    values: dict[str, Any] = {}
    for name, value in data.items():
        kind = hints[name]
        if dataclasses.is_dataclass(kind):
            values[name] = _build(kind, value, f"{prefix}{name}.")
        else:
            values[name] = _check_value(f"{prefix}{name}", value, kind, fields[name].metadata)
    return cls(**values)


def _cross_checks(config: Config) -> None:
    if config.lander.ceiling_m <= config.lander.final_altitude_m:
        raise ConfigError("lander.ceiling_m: must be above lander.final_altitude_m")
    descent = config.descent
    if descent.fast_rate_m_s < descent.rate_m_s:
        raise ConfigError("descent.fast_rate_m_s: must be at least descent.rate_m_s (equal gives the paper's single rate)")
    if descent.fast_above_m <= descent.slow_below_m:
        raise ConfigError("descent.fast_above_m: must be above descent.slow_below_m")
    if config.link.setpoint_component_id == config.link.component_id:
        raise ConfigError("link.setpoint_component_id: must differ from link.component_id (MAVSDK keeps what is addressed to itself)")
    cam = config.camera
    if cam.source != "scene" and not cam.uri:
        raise ConfigError(f"camera.uri: camera.source {cam.source!r} needs the device, file, URL or pipeline to open")
    if cam.source != "scene" and config.perception.segmenter == "oracle":
        raise ConfigError("perception.segmenter: the oracle reads a scene's labels; a real camera has none (use 'network')")
    if config.vehicle.min_thrust >= config.vehicle.max_thrust:
        raise ConfigError("vehicle.min_thrust: must be below vehicle.max_thrust")
    if config.gcs.video_url and not re.fullmatch(r"udp://[^:/\s]+:\d{1,5}", config.gcs.video_url):
        raise ConfigError(f"gcs.video_url: {config.gcs.video_url!r} is not udp://HOST:PORT (QGroundControl listens on udp port 5600)")
    key = config.triggers.signing_key
    if key and not re.fullmatch(r"[0-9a-fA-F]{64}", key):
        raise ConfigError("triggers.signing_key: must be 64 hex digits (32 bytes), or empty")
    try:
        re.compile(config.triggers.statustext_regex)
    except re.error as err:
        raise ConfigError(f"triggers.statustext_regex: not a regular expression ({err})") from None


def config_from_dict(data: dict[str, Any], source: str = "config") -> Config:
    """Build a validated Config from a TOML-shaped dict; errors name `source` and the key."""
    try:
        config = _build(Config, data, "")
        _cross_checks(config)
    except ConfigError as err:
        raise ConfigError(f"{source}: {err}") from None
    return config


def read_toml(path: str | Path, what: str, error: type[Exception] = ConfigError) -> dict[str, Any]:
    """A TOML file as a dict; an unreadable or invalid file raises `error` naming the file."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as err:
        raise error(f"{path}: cannot read {what} ({err.strerror})") from None
    except UnicodeDecodeError:
        raise error(f"{path}: not valid TOML (not UTF-8 text)") from None
    return parse_toml(text, str(path), error)


def parse_toml(text: str, source: str, error: type[Exception] = ConfigError) -> dict[str, Any]:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise error(f"{source}: not valid TOML ({err})") from None


def redacted(config: Config) -> dict[str, dict[str, Any]]:
    """The configuration as TOML-ready sections for a log, the signing key left out (a log is
    no place for a secret); `config_from_dict` reads it back."""
    data = {f.name: dataclasses.asdict(getattr(config, f.name)) for f in dataclasses.fields(Config)}
    data["triggers"].pop("signing_key")
    return data


def load_config(path: str | Path | None) -> Config:
    """Load a TOML file (None gives the defaults). Any key may be left out."""
    if path is None:
        return Config()
    return config_from_dict(read_toml(path, "config"), str(path))


def _toml_value(value: Any) -> str:
    if isinstance(value, tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value)


def _bounds(meta: dict[str, Any]) -> list[str]:
    bounds = []
    if meta["lo"] is not None:
        bounds.append(f"{'>' if meta['lo_open'] else '≥'} {meta['lo']}")
    if meta["hi"] is not None:
        bounds.append(f"≤ {meta['hi']}")
    if meta["choices"]:
        bounds.append("one of " + ", ".join(meta["choices"]))
    return bounds


def _documented_fields() -> Iterator[tuple[str, dataclasses.Field]]:
    for section in dataclasses.fields(Config):
        for f in dataclasses.fields(section.default_factory()):  # type: ignore[misc]
            yield section.name, f


def defaults_toml() -> str:
    """The default configuration as commented TOML: every key, its meaning and its range."""
    lines = ["# riskland configuration: every key is optional; these are the defaults."]
    current = None
    for section, f in _documented_fields():
        if section != current:
            lines += ["", f"[{section}]"]
            current = section
        bounds = _bounds(f.metadata)
        suffix = f" ({'; '.join(bounds)})" if bounds else ""
        lines.append(f"# {f.metadata['doc']}{suffix}")
        lines.append(f"{f.name} = {_toml_value(f.default)}")
    return "\n".join(lines) + "\n"


# The unit is in the key's name; the longest suffix that matches wins.
_UNITS = {"_m_s": "m/s", "_m": "m", "_s": "s", "_hz": "Hz", "_deg": "°", "_px": "px", "_pct": "%", "_per_m": "1/m", "_ne_m": "m"}


def key_unit(name: str) -> str:
    """The unit a key's name carries (`open_timeout_s`: s), or "" for a plain number or text."""
    matches = [suffix for suffix in _UNITS if name.endswith(suffix)]
    return _UNITS[max(matches, key=len)] if matches else ""


def reference_markdown() -> str:
    """Every key as a Markdown table: key, default, unit, range and meaning (docs/configuration.md's)."""
    lines = ["| key | default | unit | range | meaning |", "|---|---|---|---|---|"]
    for section, f in _documented_fields():
        doc = f.metadata["doc"].replace("|", "\\|")
        lines.append(f"| `{section}.{f.name}` | `{_toml_value(f.default)}` | {key_unit(f.name)} | {'; '.join(_bounds(f.metadata))} | {doc} |")
    return "\n".join(lines) + "\n"
