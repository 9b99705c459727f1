"""Helpers for the end-to-end tests against real SITL autopilots: start and stop them, fly them
as a ground station would (pymavlink, system 255), and run `riskland serve` beside them.

The autopilots come from `../shared/sitl/` beside this repository, or from the folder that
`RISKLAND_SITL` names (holding `ardupilot/start.sh` and/or `px4/start.sh` with the same
interface: print the run dir, `stop.sh RUN_DIR`). Everything listens on 127.0.0.1 only.
"""

from __future__ import annotations

import json
import math
import os
import signal
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from pymavlink import mavutil

from riskland.config import load_config
from riskland.vehicle.dialect import MODE_MESSAGE, Autopilot, decode_mode
from riskland.vehicle.link import open_mavlink
from riskland.vehicle.simulator_truth import TRUTH_MESSAGES, SimulatorTruth

REPO = Path(__file__).resolve().parents[1]
SITL_ROOT = Path(os.environ.get("RISKLAND_SITL") or Path(__file__).resolve().parents[2] / "shared" / "sitl")
# What QGroundControl sends from the shipped actions file, so every scenario presses its buttons.
QGC_ACTIONS = {a["label"]: a for a in json.loads((REPO / "service/riskland/daemon/deploy/riskland-qgc-actions.json").read_text())["actions"]}
TRIGGER, CANCEL = QGC_ACTIONS["Emergency land (riskland)"]["mavCmd"], QGC_ACTIONS["Cancel riskland landing"]["mavCmd"]
COMPANION = (1, QGC_ACTIONS["Emergency land (riskland)"]["compId"])  # QGC addresses the active vehicle's system


def sitl_folder(name: str) -> Path:
    """The SITL folder, or a skip that says how to provide one."""
    folder = SITL_ROOT / name
    if not (folder / "start.sh").is_file():
        pytest.skip(
            f"no {name} SITL at {folder}: set RISKLAND_SITL to a folder holding {name}/start.sh and {name}/stop.sh "
            "(see ../shared/sitl/README.md for their interface, and sitl_configs/ for your own checkout)"
        )
    return folder


@contextmanager
def running_autopilot(folder: Path, env: dict[str, str] | None = None) -> Iterator[Path]:
    """Start the autopilot; stop exactly that instance afterwards."""
    out = subprocess.run(["bash", str(folder / "start.sh")], check=True, capture_output=True, text=True, env={**os.environ, **(env or {})}, timeout=120)
    run_dir = Path(out.stdout.strip())
    try:
        yield run_dir
    finally:
        subprocess.run(["bash", str(folder / "stop.sh"), str(run_dir)], check=False, capture_output=True, timeout=60)


@dataclass
class Seen:
    """What the ground station has seen of the autopilot (its system 1, component 1)."""

    mode: str = ""
    armed: bool = False
    system_status: int = 0
    landed_state: int = 0
    north: float = math.nan
    east: float = math.nan
    down: float = math.nan
    altitude: float = math.nan  # above home (GLOBAL_POSITION_INT.relative_alt)
    modes: list[tuple[float, str]] = field(default_factory=list)  # (time, mode) at each change
    texts: list[tuple[float, str]] = field(default_factory=list)  # the autopilot's and others'
    companion_texts: list[tuple[float, int, str]] = field(default_factory=list)  # riskland's: (time, severity, text)
    acks: list[tuple[float, int, int, int, int]] = field(default_factory=list)  # (time, command, result, source component, target system)
    companion_heartbeats: int = 0
    true_ne: tuple[float, float] | None = None  # where the simulator says the vehicle is (SITL only)
    true_track: list[tuple[float, ...]] = field(default_factory=list)  # (time, north, east, altitude, roll, pitch, yaw) as it came
    altitudes: list[tuple[float, float]] = field(default_factory=list)  # (time, altitude above home) as it came


class GroundStation:
    """A pymavlink ground station (255/190) with a reader thread."""

    def __init__(self, url: str, autopilot: Autopilot, source_system: int = 255) -> None:
        self.autopilot = autopilot
        self.conn = open_mavlink(url, source_system=source_system, source_component=190, autoreconnect=True)
        self.seen = Seen()
        self.truth = SimulatorTruth(1)  # read from the simulator's own messages, beside riskland's reading
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._rc = threading.Event()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        self._beat = threading.Thread(target=self._heartbeat, daemon=True)
        self._beat.start()

    def _read(self) -> None:
        while not self._stop.is_set():
            msg = self.conn.recv_match(blocking=True, timeout=0.2)
            if msg is None:
                continue
            t = time.monotonic()
            kind, src = msg.get_type(), (msg.get_srcSystem(), msg.get_srcComponent())
            with self._lock:
                s = self.seen
                if kind in ("HOME_POSITION", "HIL_STATE_QUATERNION", "SIMSTATE", "SIM_STATE"):
                    self.truth.feed(msg, t)
                    true = self.truth.pose_at(t)
                    if true is not None and kind != "HOME_POSITION":
                        s.true_ne = (true.north_m, true.east_m)
                        s.true_track.append((t, *s.true_ne, true.altitude_m, true.roll_rad, true.pitch_rad, true.yaw_rad))
                if kind in ("HEARTBEAT", "CURRENT_MODE") and src == (1, 1):
                    # CURRENT_MODE: PX4 sends it on each change, its HEARTBEAT only at 1 Hz.
                    mode = decode_mode(self.autopilot, getattr(msg, "base_mode", 1), msg.custom_mode).name
                    if mode != s.mode:
                        s.modes.append((t, mode))
                    s.mode = mode
                    if kind == "HEARTBEAT":
                        s.armed, s.system_status = bool(msg.base_mode & 128), msg.system_status
                elif kind == "HEARTBEAT" and src == COMPANION:
                    s.companion_heartbeats += 1
                elif kind == "LOCAL_POSITION_NED" and src == (1, 1):
                    s.north, s.east, s.down = msg.x, msg.y, msg.z
                elif kind == "GLOBAL_POSITION_INT" and src == (1, 1):
                    s.altitude = msg.relative_alt / 1000
                    s.altitudes.append((t, s.altitude))
                elif kind == "EXTENDED_SYS_STATE" and src == (1, 1):
                    s.landed_state = msg.landed_state
                elif kind == "STATUSTEXT" and src == COMPANION:
                    s.companion_texts.append((t, msg.severity, msg.text))
                elif kind == "STATUSTEXT":
                    s.texts.append((t, msg.text))
                elif kind == "COMMAND_ACK":
                    s.acks.append((t, msg.command, msg.result, src[1], msg.target_system))

    def _heartbeat(self) -> None:
        while not self._stop.wait(0.2):
            self.conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            if self._rc.is_set():  # a pilot with centred sticks (ArduPilot's LOITER follows them)
                self.conn.mav.rc_channels_override_send(1, 1, 1500, 1500, 1500, 1500, 0, 0, 0, 0)

    def close(self) -> None:
        self._stop.set()
        self._reader.join(timeout=2)
        self._beat.join(timeout=2)
        self.conn.close()

    # -- waiting ------------------------------------------------------------------------------
    def snapshot(self) -> Seen:
        with self._lock:
            s = self.seen
            return Seen(**{**s.__dict__, "modes": list(s.modes), "texts": list(s.texts), "companion_texts": list(s.companion_texts), "acks": list(s.acks),
                           "altitudes": list(s.altitudes), "true_track": list(s.true_track)})

    def wait(self, what: str, predicate: Callable[[Seen], bool], timeout_s: float) -> Seen:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            seen = self.snapshot()
            if predicate(seen):
                return seen
            time.sleep(0.05)
        seen = self.snapshot()
        raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}; mode {seen.mode}, armed {seen.armed}, "
                             f"altitude {seen.altitude:.1f} m, last texts {[t for _, t in seen.texts[-5:]]}")

    # -- commanding ---------------------------------------------------------------------------
    def command(self, command: int, *params: float, target: tuple[int, int] = (1, 1)) -> float:
        """Send a COMMAND_LONG; returns the time it left."""
        p = list(params) + [0.0] * (7 - len(params))
        t = time.monotonic()
        self.conn.mav.command_long_send(target[0], target[1], command, 0, *p)
        return t

    def command_acked(self, command: int, *params: float, timeout_s: float = 5.0, target: tuple[int, int] = (1, 1)) -> int:
        for _ in range(3):
            t = self.command(command, *params, target=target)
            try:
                seen = self.wait(f"COMMAND_ACK of {command}", lambda s: any(self._answers(a, t, command) for a in s.acks), timeout_s / 3)
            except AssertionError:
                continue
            return next(a[2] for a in seen.acks if self._answers(a, t, command))
        raise AssertionError(f"no COMMAND_ACK of {command} within {timeout_s} s")

    def _answers(self, ack: tuple[float, int, int, int, int], t: float, command: int) -> bool:
        return ack[0] >= t and ack[1] == command and ack[4] == self.conn.mav.srcSystem

    def set_rates(self, rates_hz: dict[int, float]) -> None:
        for msg_id, hz in rates_hz.items():
            self.command(511, msg_id, 1e6 / hz)

    def set_param(self, name: str, value: float) -> None:
        self.conn.mav.param_set_send(1, 1, name.encode(), value, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)

    def set_param_int(self, name: str, value: int) -> None:
        as_float = struct.unpack("<f", struct.pack("<i", value))[0]
        self.conn.mav.param_set_send(1, 1, name.encode(), as_float, mavutil.mavlink.MAV_PARAM_TYPE_INT32)

    def hold_sticks(self, on: bool) -> None:
        (self._rc.set if on else self._rc.clear)()

    def trigger(self, command: int = TRIGGER, source_system: int | None = None) -> float:
        """Send the companion its trigger (or another command); as another system if asked."""
        mav = self.conn.mav
        own = mav.srcSystem
        if source_system is not None:
            mav.srcSystem = source_system
        try:
            return self.command(command, target=COMPANION)
        finally:
            mav.srcSystem = own


def mode_after(seen: Seen, t: float, modes: set[str]) -> float | None:
    """When, after t, the autopilot first reported one of these modes."""
    return next((tm for tm, m in seen.modes if tm >= t and m in modes), None)


@contextmanager
def riskland_serve(config_path: Path, log_path: Path, cwd: Path | None = None) -> Iterator[subprocess.Popen]:
    """`riskland serve` in its own process, its output in a file; ended with SIGINT at the end
    unless the test ended it itself."""
    with log_path.open("w") as out:
        proc = subprocess.Popen([sys.executable, "-m", "riskland.cli", "serve", "--config", str(config_path)], stdout=out, stderr=subprocess.STDOUT, cwd=cwd)
        try:
            yield proc
        finally:
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
                try:
                    proc.wait(timeout=15)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()


# -- flying ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class Profile:
    """What an autopilot calls its modes, and how MAV_CMD_DO_SET_MODE selects them."""

    autopilot: Autopilot
    gcs_url: str  # where the ground station connects
    companion_url: str  # riskland's link.url
    offboard: str  # the mode riskland flies in
    hover: str  # the mode the vehicle waits in before the failsafe
    land: str
    hold: str  # where a cancel hands back (riskland's lander.cancel_mode "hold")
    set_mode: dict[str, tuple[float, ...]]  # DO_SET_MODE params 2.. by mode name


ARDUPILOT = Profile(
    Autopilot.ARDUPILOT, "tcp:127.0.0.1:5760", "tcp://127.0.0.1:5762", "GUIDED", "LOITER", "LAND", "BRAKE",
    {"GUIDED": (4,), "LOITER": (5,), "LAND": (9,), "BRAKE": (17,)},
)
PX4 = Profile(
    Autopilot.PX4, "udpin:127.0.0.1:14550", "udpin://127.0.0.1:14540", "OFFBOARD", "AUTO.LOITER", "AUTO.LAND", "AUTO.LOITER",
    {"AUTO.LOITER": (4, 3), "AUTO.LAND": (4, 6)},
)
RATES_HZ = {32: 10, 33: 10, 245: 5}  # positions, EXTENDED_SYS_STATE; and the mode at 10 Hz


class Flight:
    """A ground station flying one autopilot through the tests' scenarios."""

    def __init__(self, profile: Profile) -> None:
        self.profile = profile
        self.gcs = GroundStation(profile.gcs_url, profile.autopilot)
        self.gcs.wait("the autopilot's HEARTBEAT", lambda s: s.mode != "", 30)
        truth = dict.fromkeys(TRUTH_MESSAGES[profile.autopilot], 10)  # where SITL streams them: the judge of a landing on vision
        self.gcs.set_rates({**RATES_HZ, MODE_MESSAGE[profile.autopilot]: 10, **truth, 242: 1})
        self.gcs.wait("a position estimate", lambda s: not math.isnan(s.north) and not math.isnan(s.altitude), 90)

    def close(self) -> None:
        self.gcs.close()

    def set_mode(self, mode: str) -> None:
        result = self.gcs.command_acked(176, 1, *self.profile.set_mode[mode])
        assert result == 0, f"the autopilot refused mode {mode} (MAV_RESULT {result})"
        self.gcs.wait(f"mode {mode}", lambda s: s.mode == mode, 5)

    def cut_gps(self, cut: bool) -> None:
        """The simulator's GPS off or on again: ArduCopter 4.7 `SIM_GPS1_ENABLE`, PX4 SIH
        `SIM_GPS_USED` (satellites; an INT32, sent bytewise as PX4 reads it)."""
        if self.profile.autopilot is Autopilot.ARDUPILOT:
            self.gcs.set_param("SIM_GPS1_ENABLE", 0.0 if cut else 1.0)
        else:
            self.gcs.set_param_int("SIM_GPS_USED", 3 if cut else 10)

    def wind(self, speed_m_s: float, from_deg: float) -> None:
        """A steady wind where the simulator has one (ArduPilot's SIM_WIND_*; PX4's SIH has none)."""
        if self.profile.autopilot is Autopilot.ARDUPILOT:
            self.gcs.set_param("SIM_WIND_DIR", from_deg)
            self.gcs.set_param("SIM_WIND_SPD", speed_m_s)

    def where(self, seen: Seen) -> tuple[float, float]:
        """Where the vehicle really is: the simulator's truth once it has been heard, else the
        autopilot's estimate (the test vehicle's is its truth)."""
        return seen.true_ne or (seen.north, seen.east)

    def land_when_it_can(self, timeout_s: float = 180.0) -> None:
        """On the ground and disarmed: the autopilot's land mode once it takes it again (PX4
        refuses it until its estimator has a position back)."""
        deadline = time.monotonic() + timeout_s
        while self.gcs.snapshot().armed:
            assert time.monotonic() < deadline, f"still flying {timeout_s:g} s after the GPS came back; modes {self.gcs.snapshot().modes[-5:]}"
            if self.gcs.snapshot().mode != self.profile.land:
                self.gcs.command_acked(176, 1, *self.profile.set_mode[self.profile.land])
            time.sleep(1.0)

    def hover_at(self, altitude_m: float) -> None:
        """Armed and waiting at about `altitude_m` in the hover mode, taking off if need be."""
        seen = self.gcs.snapshot()
        if not (seen.armed and seen.altitude > altitude_m - 5):
            self.gcs.wait("the vehicle on the ground, disarmed", lambda s: not s.armed, 150)
            self._take_off(altitude_m)
        if self.profile.autopilot is Autopilot.ARDUPILOT:
            self.gcs.hold_sticks(True)  # LOITER follows the sticks; SITL's own RC holds throttle low
        self.set_mode(self.profile.hover)

    def _take_off(self, altitude_m: float) -> None:
        gcs, ardupilot = self.gcs, self.profile.autopilot is Autopilot.ARDUPILOT
        gcs.hold_sticks(False)
        self.set_mode("GUIDED" if ardupilot else "AUTO.LOITER")  # PX4 may sit in OFFBOARD after a landing
        if not ardupilot:
            gcs.set_param("MIS_TAKEOFF_ALT", altitude_m)
        deadline = time.monotonic() + 90  # GPS and EKF allow arming about 40 s after a start
        while gcs.command_acked(400, 1) != 0:
            assert time.monotonic() < deadline, f"arming refused for 90 s; last texts {[t for _, t in gcs.snapshot().texts[-5:]]}"
            time.sleep(2)
        takeoff = (0, 0, 0, 0, 0, 0, altitude_m) if ardupilot else (math.nan,) * 7
        assert gcs.command_acked(22, *takeoff) == 0, "takeoff refused"
        gcs.wait(f"{altitude_m:g} m", lambda s: s.altitude > altitude_m - 1.5, 60)
        if not ardupilot:
            gcs.wait("Hold after the takeoff", lambda s: s.mode == "AUTO.LOITER", 20)


def read_flight_log(log_dir: Path) -> list[dict]:
    """Every record of the newest flight log in `log_dir`; each line must parse."""
    logs = sorted(log_dir.glob("flight-*.jsonl"))
    if not logs:
        return []
    return [json.loads(line) for line in logs[-1].read_text().splitlines() if line.strip()]


def _records(log_dir: Path) -> list[dict]:
    """The flight log so far; nothing while its last line is still being written."""
    try:
        return read_flight_log(log_dir)
    except ValueError:
        return []


def wait_for_state(log_dir: Path, state: str, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        records = _records(log_dir)
        if any(r.get("kind") == "decision" and r.get("state") == state for r in records):
            return
        time.sleep(0.2)
    raise AssertionError(f"riskland did not reach {state} within {timeout_s:g} s")


def landings(log_dir: Path) -> list[dict]:
    return [json.loads(p.read_text()) for p in sorted(log_dir.glob("landing-*.json"))]


def write_config(path: Path, profile: Profile, log_dir: Path, camera: str = 'source = "scene"\nscene = "builtin"\nseed = 0', extra: str = "") -> Path:
    """`extra`: more TOML sections, as text."""
    path.write_text(f'[link]\nurl = "{profile.companion_url}"\n[camera]\n{camera}\n[log]\ndir = "{log_dir}"\n{extra}', encoding="utf-8")
    return path


# -- the scenarios both autopilots fly --------------------------------------------------------
TAKEOVER_LIMIT_S = 1.0


def shipped_config(profile: Profile) -> Path | None:
    """sitl_configs/<autopilot>/riskland.toml, when its link is where this autopilot sends."""
    path = REPO / "sitl_configs" / profile.autopilot.value.lower() / "riskland.toml"
    return path if load_config(path).link.url == profile.companion_url else None


@contextmanager
def serving(flight: Flight, tmp: Path, name: str, shipped: Path | None = None, **config: str) -> Iterator[tuple[subprocess.Popen, Path]]:
    """`riskland serve` beside the autopilot, ready once the ground station sees its HEARTBEAT:
    with the `shipped` configuration file as it is (its relative log folder under tmp/name),
    or with one written for the test."""
    output = tmp / f"{name}.out"
    before = flight.gcs.snapshot().companion_heartbeats
    if shipped is not None:
        cwd = tmp / name
        cwd.mkdir(parents=True, exist_ok=True)
        config_path, log_dir = shipped, cwd / load_config(shipped).log.dir
    else:
        cwd, log_dir = None, tmp / name
        config_path = write_config(tmp / f"{name}.toml", flight.profile, log_dir, **config)
    with riskland_serve(config_path, output, cwd) as proc:
        deadline = time.monotonic() + 60
        # Ready: the ground station sees its HEARTBEAT, and it has the vehicle's position.
        while flight.gcs.snapshot().companion_heartbeats <= before or not any(r["kind"] == "telemetry" for r in _records(log_dir)):
            assert proc.poll() is None, f"riskland serve exited with {proc.returncode}:\n{output.read_text()[-3000:]}"
            assert time.monotonic() < deadline, f"riskland not ready within 60 s:\n{output.read_text()[-3000:]}"
            time.sleep(0.1)
        yield proc, log_dir


@contextmanager
def descending(flight: Flight, tmp: Path, name: str) -> Iterator[tuple[subprocess.Popen, Path]]:
    """`riskland serve`, triggered over a 40 m hover; it yields once riskland descends."""
    flight.hover_at(40)
    with serving(flight, tmp, name) as (proc, log_dir):
        take_over(flight)
        wait_for_state(log_dir, "DESCEND", 40)
        yield proc, log_dir


def take_over(flight: Flight, **trigger: int | None) -> float:
    """Send the trigger; returns how long the autopilot took to report riskland's mode."""
    gcs, mode = flight.gcs, flight.profile.offboard
    t = gcs.trigger(**trigger)
    seen = gcs.wait(f"{mode} after the trigger", lambda s: mode_after(s, t, {mode}) is not None, 5)
    return mode_after(seen, t, {mode}) - t  # type: ignore[operator]


def ack_of(seen: Seen, command: int, after: float) -> int | None:
    """The companion's answer to a command sent at `after` (None if it has not answered)."""
    return next((a[2] for a in seen.acks if a[0] >= after and a[1] == command and a[3] == COMPANION[1]), None)


def static_truth(touchdown_ne: tuple[float, float]):
    """What a touchdown at a local NED point hits in the built-in scene's labels (no agents)."""
    from riskland.emulation.synthetic import generate_scene
    from riskland.emulation.truth import touchdown_truth
    from riskland.perception.classes import load_risk_table, risk_lut

    scene = generate_scene(0).static()
    return touchdown_truth(scene, 0.0, touchdown_ne, risk_lut(load_risk_table(None)), 3)


def fly_nominal_landing(flight: Flight, tmp: Path) -> dict:
    """From a 40 m hover, the trigger from the ground station: riskland takes over within 1 s
    and lands where the scene's labels say it is safe, and the ground station hears it in
    riskland's STATUSTEXT (TAKEOVER within 1 s, the landing's outcome after touchdown). Against
    SITL it runs with the shipped sitl_configs/ file as it is. Returns the landing record."""
    flight.hover_at(40)
    shipped = shipped_config(flight.profile)
    with serving(flight, tmp, "nominal", shipped=shipped) as (_, log_dir):
        t = flight.gcs.trigger()
        seen = flight.gcs.wait("takeover", lambda s: mode_after(s, t, {flight.profile.offboard}) is not None, 5)
        takeover_s = mode_after(seen, t, {flight.profile.offboard}) - t
        assert ack_of(seen, TRIGGER, t) == 0, "the trigger was not acknowledged ACCEPTED"
        seen = flight.gcs.wait("touchdown and disarm", lambda s: not s.armed, 180)
        t_disarm = time.monotonic()
        deadline = time.monotonic() + 10
        while not landings(log_dir) and time.monotonic() < deadline:
            time.sleep(0.2)
        heard = flight.gcs.wait("riskland's LANDED text", lambda s: any(" LANDED" in text for _, _, text in s.companion_texts), 5).companion_texts
    assert takeover_s < TAKEOVER_LIMIT_S, f"takeover took {takeover_s:.2f} s"
    texts = check_landing_texts(heard, t)
    assert_disarmed_on_the_ground(flight.gcs, seen, t_disarm)
    record = landings(log_dir)[-1]
    touchdown = (seen.north, seen.east)
    assert record["landed"] and record["final_state"] == "LANDED", record
    assert record["autopilot"] == flight.profile.autopilot.value and record["trigger"]["kind"] == "command"
    assert math.dist(record["touchdown_xy_m"], touchdown) < 0.5, (record["touchdown_xy_m"], touchdown)
    assert record["success"] is True, record
    truth = static_truth(touchdown)
    assert truth.success, f"touchdown at {touchdown} is {truth.nearest_hazard_m} m from a hazard in the scene's labels"
    assert 0 < record["takeover_latency_s"] < TAKEOVER_LIMIT_S
    measured = {**record, "takeover_s": takeover_s, "config": str(shipped or "written for the test"), "statustext": texts}
    (tmp / "measured.json").write_text(json.dumps(measured, indent=1))  # what docs/sitl.md reports
    return measured


def check_landing_texts(heard: list[tuple[float, int, str]], t_trigger: float) -> list[str]:
    """riskland's texts as the ground station heard them: STANDBY before the trigger, TAKEOVER
    (WARNING) within 1 s of it, the states in the lander's order with progress (INFO) between,
    and LANDED (NOTICE) last. Returns them as `+T.T s  SEVERITY  text` lines, from the trigger."""
    from riskland.vehicle.statustext import SEVERITY

    names = {v: k.upper() for k, v in SEVERITY.items()}
    before = [text for when, _, text in heard if when < t_trigger]
    assert any(text.startswith("riskland: STANDBY") for text in before), before
    after = [(when, severity, text) for when, severity, text in heard if when >= t_trigger]
    assert after, "no text from riskland after the trigger"
    when, severity, text = after[0]
    assert text == "riskland: TAKEOVER (command)" and severity == SEVERITY["warning"], after[:3]
    assert when - t_trigger < TAKEOVER_LIMIT_S, f"TAKEOVER heard {when - t_trigger:.2f} s after the trigger"
    from riskland.control.lander import TRANSITIONS

    states = [text.split()[1] for _, _, text in after]
    legal = {(a.value, b.value) for a, out in TRANSITIONS.items() for b in out.values()}
    assert all(a == b or (a, b) in legal for a, b in zip(states, states[1:])), states  # the lander's own order
    assert "DESCEND" in states and states[-1] == "LANDED" and after[-1][1] == SEVERITY["notice"], after[-1]
    assert any(severity == SEVERITY["info"] and " spot " in text for _, severity, text in after), after
    assert all(len(text) <= 50 for _, _, text in heard)
    return [f"{when - t_trigger:+5.1f} s  {names[severity]:<7}  {text}" for when, severity, text in heard if when >= t_trigger - 60]


def fly_foreign_trigger_then_cancel(flight: Flight, tmp: Path) -> None:
    """A trigger from a foreign system is refused and ignored; the right one takes over, and the
    cancel command hands back to the autopilot's hold mode."""
    gcs, profile = flight.gcs, flight.profile
    flight.hover_at(40)
    with serving(flight, tmp, "cancel") as (_, log_dir):
        t = gcs.trigger(source_system=77)
        time.sleep(2.0)
        seen = gcs.snapshot()
        assert mode_after(seen, t, {profile.offboard}) is None and seen.mode == profile.hover, seen.modes[-3:]
        assert any(a[0] >= t and a[1] == TRIGGER and a[2] == 2 and a[4] == 77 for a in seen.acks), "no DENIED answer to system 77"
        assert any(w >= t and text == "riskland: trigger refused: foreign sender" for w, _, text in seen.companion_texts), seen.companion_texts
        take_over(flight)
        wait_for_state(log_dir, "SEARCH", 5)
        t_cancel = gcs.trigger(CANCEL)
        seen = gcs.wait(f"{profile.hold} after the cancel", lambda s: mode_after(s, t_cancel, {profile.hold}) is not None, 3)
        assert mode_after(seen, t_cancel, {profile.hold}) - t_cancel < 1.0  # type: ignore[operator]
        assert ack_of(seen, CANCEL, t_cancel) == 0
        gcs.wait("riskland's HANDBACK text", lambda s: any(w >= t_cancel and text == "riskland: HANDBACK operator cancel -> hold" for w, _, text in s.companion_texts), 3)
        deadline = time.monotonic() + 5
        while not landings(log_dir) and time.monotonic() < deadline:
            time.sleep(0.1)
    record = landings(log_dir)[-1]
    assert record["final_state"] == "HANDBACK" and record["reason"] == "operator_cancel" and not record["landed"], record


def fly_sigterm_during_descent(flight: Flight, tmp: Path) -> None:
    """SIGTERM while descending: riskland hands back to the autopilot's land mode before it
    exits, and its flight log is whole up to its last second."""
    gcs, profile = flight.gcs, flight.profile
    with descending(flight, tmp, "sigterm") as (proc, log_dir):
        time.sleep(1.0)
        t_term = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=15) == 0
        t_exit = time.monotonic()
    seen = gcs.wait(f"{profile.land} after SIGTERM", lambda s: mode_after(s, t_term, {profile.land}) is not None, 3)
    handed_back = mode_after(seen, t_term, {profile.land})
    # The autopilot's HEARTBEAT reaches the ground station up to 0.1 s after the switch.
    assert handed_back is not None and handed_back < t_exit + 0.3, (handed_back - t_term, t_exit - t_term)
    assert seen.armed and seen.altitude > 5, "handed back only after the descent ended"
    records = read_flight_log(log_dir)  # every line parses
    events = [r for r in records if r["kind"] == "event"]
    handback = next(r for r in events if r["what"] == "handback")
    assert handback["command"] == "land" and handback["error"] is None and handback["state"] == "DESCEND"
    assert events[-1]["what"] == "stopped" and events[-1]["why"] == "SIGTERM"
    decisions = [r for r in records if r["kind"] == "decision"]
    assert decisions[-1]["state"] == "DESCEND" and handback["t"] - decisions[-1]["t"] < 1.0
    telemetry = [r for r in records if r["kind"] == "telemetry"]
    assert events[-1]["t"] - telemetry[-1]["t_now"] < 1.0
    record = landings(log_dir)[-1]
    assert record["final_state"] == "HANDBACK" and any("SIGTERM" in n for n in record["notes"]), record
    gcs.wait("the autopilot's own landing", lambda s: not s.armed, 180)


def fly_pilot_override(flight: Flight, tmp: Path) -> None:
    """A mode change away from riskland's during the descent: it stops commanding within 0.5 s
    and reports HANDBACK, and the pilot's mode stands."""
    gcs, profile = flight.gcs, flight.profile
    with descending(flight, tmp, "override") as (proc, log_dir):
        t_switch = time.monotonic()  # the autopilot cannot switch before it is asked
        flight.set_mode(profile.hover)
        wait_for_state(log_dir, "HANDBACK", 5)
        time.sleep(2.0)
        assert gcs.snapshot().mode == profile.hover, "riskland took the vehicle back"
        assert proc.poll() is None
    records = read_flight_log(log_dir)
    handback = next(r for r in records if r["kind"] == "decision" and r["state"] == "HANDBACK")
    assert handback["event"] == "pilot_takeover" and handback["command"] == "release"
    assert handback["t"] - t_switch < 0.5, f"handed back {handback['t'] - t_switch:.2f} s after the switch"
    after = [r for r in records if r["kind"] == "decision" and r["t"] >= handback["t"]]
    assert all(r["setpoint"] is None for r in after)
    release = next(r for r in records if r["kind"] == "event" and r["what"] == "command" and r["command"] == "release")
    assert release["error"] is None
    assert landings(log_dir)[-1]["final_state"] == "HANDBACK" and landings(log_dir)[-1]["reason"] == "pilot_takeover"


RESUME_LIMIT_S = 3.0  # from the new process's start to its first setpoint


def assert_disarmed_on_the_ground(gcs: GroundStation, disarmed: Seen, t_disarm: float) -> None:
    """The vehicle disarmed on the ground, not in the air. Judged by the simulator's truth where
    it streams one: its height when the disarm was seen, against where it rests 2 s later (the
    truth's datum is the estimate's origin, which moves). PX4 SIH's own estimate still reads
    1–1.5 m at touchdown and settles only after, so the estimate at the disarm is a race."""
    if not disarmed.true_track:
        assert disarmed.altitude < 0.5, f"disarmed {disarmed.altitude:.1f} m above home"
        return
    later = gcs.wait("the simulator's truth 2 s after the disarm", lambda s: bool(s.true_track) and s.true_track[-1][0] >= t_disarm + 2.0, 10)
    at_disarm = min(later.true_track, key=lambda sample: abs(sample[0] - t_disarm))[3]
    above = at_disarm - later.true_track[-1][3]
    assert above < 0.5, f"disarmed {above:.1f} m above where it came to rest (the autopilot said {disarmed.altitude:.1f} m above home)"


def altitude_at(seen: Seen, t: float) -> float:
    """The altitude the autopilot reported last before `t`."""
    return next(a for when, a in reversed(seen.altitudes) if when <= t)


def fly_killed_and_resumed(flight: Flight, tmp: Path) -> dict:
    """SIGKILL during the descent, below 25 m, after a command trigger, and the same service
    started again 2 s later, as systemd would: the new process takes over again within 3 s of
    its start and lands where the scene's labels say it is safe, and the killed one's flight
    log reads back whole up to its last second. From the autopilot's telemetry: the mode it
    fell back to in the gap, and the altitude lost. Returns what it measured."""
    from riskland.records.decision_log import read_decisions

    gcs, profile = flight.gcs, flight.profile
    with descending(flight, tmp, "killed") as (proc, log_dir):
        gcs.wait("the descent below 25 m", lambda s: s.altitude < 25.0, 60)
        t_kill = time.monotonic()
        proc.kill()
        proc.wait(timeout=10)
    assert (log_dir / "state" / "emergency.json").is_file(), "the killed process left no emergency record"
    killed_log = sorted(log_dir.glob("flight-*.jsonl"))[-1]
    time.sleep(2.0)
    t_start = time.monotonic()
    with riskland_serve(tmp / "killed.toml", tmp / "resumed.out") as resumed:
        seen = gcs.wait("touchdown and disarm", lambda s: not s.armed, 180)
        t_disarm = time.monotonic()
        deadline = time.monotonic() + 10
        while not landings(log_dir) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert resumed.poll() is None, (tmp / "resumed.out").read_text()[-3000:]
    decisions = [r for r in read_flight_log(log_dir) if r["kind"] == "decision"]
    t_control = next(r["sent_t"] for r in decisions if r.get("sent_t"))
    assert decisions[0]["state"] == "TAKEOVER" and decisions[0]["event"] == "failsafe"
    in_control_s = t_control - t_start
    assert in_control_s < RESUME_LIMIT_S, f"the new process first commanded {in_control_s:.2f} s after its start"
    killed = list(read_decisions(killed_log))  # a torn last line is left out, the rest reads
    assert killed and t_kill - killed[-1].t < 1.0, "the killed process's log does not reach its last second"
    # The autopilot's own fallback while nobody commanded it: PX4 leaves OFFBOARD for Hold once
    # its setpoints stop (COM_OF_LOSS_T, COM_OBL_RC_ACT); ArduCopter levels and holds in GUIDED.
    gap_modes = [next(m for t, m in reversed(seen.modes) if t <= t_kill)] + [m for t, m in seen.modes if t_kill < t <= t_control]
    assert gap_modes == ([profile.offboard, "AUTO.LOITER"] if profile.autopilot is Autopilot.PX4 else [profile.offboard]), gap_modes
    record = landings(log_dir)[-1]
    assert record["landed"] and record["final_state"] == "LANDED" and record["trigger"]["kind"] == "resume", record
    assert record["resumed_from"]["trigger"]["kind"] == "command" and 2.0 <= record["resumed_from"]["gap_s"] < 2.0 + RESUME_LIMIT_S + 1.0
    assert_disarmed_on_the_ground(gcs, seen, t_disarm)
    touchdown = (seen.north, seen.east)
    truth = static_truth(touchdown)
    assert truth.success and record["success"] is True, f"touchdown at {touchdown}: {truth}"
    assert not (log_dir / "state" / "emergency.json").exists()
    measured = {
        "autopilot": profile.autopilot.value, "in_control_s": round(in_control_s, 2), "gap_s": record["resumed_from"]["gap_s"],
        "altitude_at_kill_m": round(altitude_at(seen, t_kill), 1), "altitude_at_resume_m": round(altitude_at(seen, t_control), 1),
        "modes_in_gap": gap_modes, "nearest_hazard_m": truth.nearest_hazard_m,
        "time_s": record["time_s"],
    }
    (tmp / "measured.json").write_text(json.dumps(measured, indent=1))
    return measured


def fly_gps_cut_without_vision(flight: Flight, tmp: Path) -> dict:
    """The GPS cut during the descent, below 35 m (SITL: the simulator's GPS; the test vehicle:
    MAV_CMD_USER_4). Without vision riskland cannot place a spot, so it aborts once, to the
    autopilot's land mode, and says why. Whatever the autopilot's failsafe then does (PX4
    refuses LAND without a position, flies ALTCTL and reports CRITICAL), riskland must not take
    the vehicle back: on PX4 SITL it once did so every 3 s for 40 s. The GPS comes back after
    12 s and the autopilot lands. Returns the mode timeline after the cut."""
    gcs, profile = flight.gcs, flight.profile
    with descending(flight, tmp, "gpscut") as (proc, log_dir):
        gcs.wait("the descent below 35 m", lambda s: s.altitude < 35.0, 60)
        t_cut = time.monotonic()
        flight.cut_gps(True)
        try:
            wait_for_state(log_dir, "ABORT", 5)
            gcs.wait("riskland's ABORT text", lambda s: any(w >= t_cut and text == "riskland: ABORT position lost -> land" for w, _, text in s.companion_texts), 5)
            time.sleep(max(0.0, t_cut + 12.0 - time.monotonic()))  # the autopilot's failsafe flies on
            assert proc.poll() is None
            seen = gcs.snapshot()
        finally:
            flight.cut_gps(False)
        flight.land_when_it_can()
    records = read_flight_log(log_dir)
    abort = next(r for r in records if r["kind"] == "decision" and r["state"] == "ABORT")
    assert abort["event"] == "position_lost" and abort["command"] == "land"
    assert not any(r["kind"] == "decision" and r["t"] > abort["t"] and r["state"] != "STANDBY" for r in records), "riskland took the vehicle back"
    offboard_again = [m for t, m in seen.modes if t > t_cut + 1.5 and m == profile.offboard]
    assert not offboard_again, f"the vehicle went back to {profile.offboard} after the abort: {seen.modes}"
    refused = [r for r in records if r["kind"] == "event" and r["what"] == "trigger" and r["t"] > abort["t"]]
    assert all(r["result"] == 1 for r in refused)  # MAV_RESULT_TEMPORARILY_REJECTED, each one
    record = landings(log_dir)[-1]
    assert record["final_state"] == "ABORT" and record["reason"] == "position_lost"
    measured = {"abort_after_cut_s": round(abort["t"] - t_cut, 3), "refused_triggers": [r["detail"] for r in refused],
                "modes_after_cut": [(round(t - t_cut, 2), m) for t, m in seen.modes if t >= t_cut]}
    (tmp / "measured.json").write_text(json.dumps(measured, indent=1))
    return measured


OWN_MODES = {"OFFBOARD", "GUIDED", "GUIDED_NOGPS"}
FOREIGN_MODE_LIMIT_S = 2.0  # above 3 m, at most this long in a mode not riskland's
# Where riskland believes it touched down, from where it did: the target, 1.5 m, where it is met
# (ArduCopter SITL 0.08-0.40 m, the test vehicle 0.2 m). PX4 SIH's attitude without GPS lags the
# truth by degrees: 0.32-1.85 m in 9 flights, and 5.1 m in one whose lander swung ±18° for 3 s
# after the cut (docs/gps-denied.md).
VISION_TOUCHDOWN_LIMIT_M = {Autopilot.ARDUPILOT: 1.5, Autopilot.PX4: 6.0}


def foreign_mode_spells(seen: Seen, t0: float, t1: float) -> list[tuple[float, float, str]]:
    """(start, length, mode) of each spell between t0 and t1 in a mode not riskland's, while
    the vehicle was above 3 m."""
    spells, start = [], None
    changes = [(t, m) for t, m in seen.modes if t0 <= t <= t1] + [(t1, "")]
    current = next((m for t, m in reversed(seen.modes) if t < t0), "")
    for t, mode in changes:
        if current not in OWN_MODES and start is not None:
            high = [a for when, a in seen.altitudes if start <= when <= t]
            if high and max(high) > 3.0:
                spells.append((start, t - start, current))
        start, current = t, mode
    return spells


def fly_gps_cut_on_vision(flight: Flight, tmp: Path) -> dict:
    """`[odometry] enabled`, over the scene rendered where the simulator says the vehicle is:
    the GPS is cut during the descent, below 35 m (ArduPilot: a 4 m/s wind from the west rises
    with it). riskland keeps the vehicle (above 3 m, no spell over 2 s in a mode not its own;
    ArduCopter: GUIDED_NOGPS), tells the operator, and lands; its landing record says success,
    judged where the vehicle really stands, and it touched down near where riskland believes
    (VISION_TOUCHDOWN_LIMIT_M). Returns what it measured."""
    gcs, profile = flight.gcs, flight.profile
    flight.hover_at(40)
    camera = 'source = "scene"\nscene = "builtin"\nseed = 0\nrender_at = "simulator"'
    with serving(flight, tmp, "vision", camera=camera, extra="[odometry]\nenabled = true\n") as (proc, log_dir):
        take_over(flight)
        wait_for_state(log_dir, "DESCEND", 40)
        gcs.wait("the descent below 35 m", lambda s: s.altitude < 35.0, 60)
        t_cut = time.monotonic()
        flight.cut_gps(True)
        flight.wind(4.0, 270.0)
        try:
            seen = gcs.wait("touchdown and disarm", lambda s: not s.armed, 150)
            t_down = time.monotonic()
            gcs.wait("riskland's vision text", lambda s: any(w >= t_cut and text.startswith("riskland: position lost, landing on vision") for w, _, text in s.companion_texts), 5)
            deadline = time.monotonic() + 10
            while not landings(log_dir) and time.monotonic() < deadline:
                time.sleep(0.2)
            assert proc.poll() is None
        finally:
            flight.wind(0.0, 0.0)
            flight.cut_gps(False)
    records = read_flight_log(log_dir)
    spells = foreign_mode_spells(seen, t_cut, t_down)
    record = landings(log_dir)[-1]
    true_ne = flight.where(seen)
    error = math.dist(record["touchdown_xy_m"], true_ne) if record["touchdown_xy_m"] else math.inf
    measured = {
        "autopilot": profile.autopilot.value, "position_error_m": round(error, 2), "record_position_error_m": record.get("position_error_m"),
        "time_s": record["time_s"], "cut_at_m": round(altitude_at(seen, t_cut), 1), "flown_without_gps_s": round(t_down - t_cut, 1),
        "modes_after_cut": [(round(t - t_cut, 2), m) for t, m in seen.modes if t >= t_cut], "foreign_spells": spells,
        "nearest_hazard_m": record["nearest_hazard_m"], "error_track": vision_error_track(records, seen.true_track, t_cut),
    }
    (tmp / "true_track.json").write_text(json.dumps(seen.true_track))
    (tmp / "measured.json").write_text(json.dumps(measured, indent=1))
    assert not any(r["kind"] == "decision" and r["state"] in ("ABORT", "HANDBACK") for r in records), [r for r in records if r.get("state") in ("ABORT", "HANDBACK")][:1]
    assert all(length <= FOREIGN_MODE_LIMIT_S for _, length, _ in spells), spells
    assert record["final_state"] == "LANDED" and record["success"] is True, record
    assert error < VISION_TOUCHDOWN_LIMIT_M[profile.autopilot], (record["touchdown_xy_m"], true_ne)
    return measured


def vision_error_track(records: list[dict], true_track: list[tuple[float, ...]], t_cut: float) -> list[tuple[float, float, float, float]]:
    """(seconds after the cut, altitude riskland flew by, believed minus true north, east), once a second."""
    track, next_t = [], t_cut
    for r in records:
        if r["kind"] != "telemetry" or r["t_now"] < next_t or not true_track:
            continue
        true = min(true_track, key=lambda s: abs(s[0] - r["t_now"]))
        if abs(true[0] - r["t_now"]) < 0.2:
            track.append((round(r["t_now"] - t_cut, 1), round(-r["down_m"], 1), round(r["north_m"] - true[1], 2), round(r["east_m"] - true[2], 2)))
            next_t = r["t_now"] + 1.0
    return track


class FlightScenarios:
    """The scenarios every vehicle flies; a test module subclasses this as `Test…` and gives a
    module-scoped `flight` fixture."""

    def test_the_trigger_command_lands_it_safely(self, flight: Flight, tmp_path: Path) -> None:
        fly_nominal_landing(flight, tmp_path)

    def test_a_foreign_trigger_is_ignored_and_the_cancel_hands_back(self, flight: Flight, tmp_path: Path) -> None:
        fly_foreign_trigger_then_cancel(flight, tmp_path)

    def test_sigterm_during_the_descent_hands_back_before_exit(self, flight: Flight, tmp_path: Path) -> None:
        fly_sigterm_during_descent(flight, tmp_path)

    def test_a_pilots_mode_change_during_the_descent_hands_back(self, flight: Flight, tmp_path: Path) -> None:
        fly_pilot_override(flight, tmp_path)

    def test_a_service_killed_during_the_descent_resumes_the_landing_when_it_starts_again(self, flight: Flight, tmp_path: Path) -> None:
        fly_killed_and_resumed(flight, tmp_path)

    def test_with_the_gps_cut_it_aborts_once_and_never_takes_the_vehicle_back(self, flight: Flight, tmp_path: Path) -> None:
        fly_gps_cut_without_vision(flight, tmp_path)  # the estimator recovers, and it lands, before what follows

    def test_with_the_gps_cut_it_lands_on_vision(self, flight: Flight, tmp_path: Path) -> None:
        fly_gps_cut_on_vision(flight, tmp_path)  # last of these: the GPS comes back on the ground


@contextmanager
def sitl_flight(name: str, profile: Profile, tmp: Path, params_env: str, test_params: str) -> Iterator[Flight]:
    """The autopilot `name` of the SITL folder, started with riskland's shipped parameter file
    (as a user loads it) plus `test_params`, and a ground station flying it."""
    folder = sitl_folder(name)
    shipped = next((REPO / "sitl_configs" / name).glob("riskland.par*"))
    params = tmp / f"riskland-test{shipped.suffix}"
    params.write_text(shipped.read_text() + "\n" + test_params + "\n")
    with running_autopilot(folder, {params_env: str(params), "RUN_DIR": ""}):
        flight = Flight(profile)
        try:
            yield flight
        finally:
            flight.close()
