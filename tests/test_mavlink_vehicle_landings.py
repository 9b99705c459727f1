"""`riskland serve` end to end against the project's own MAVLink test vehicle, in both
dialects: the real daemon process, the real MAVSDK core and pymavlink, no SITL. The scenarios
are the ones the real autopilots fly (tests/sitl.py); a pymavlink ground station on the
vehicle's second link sends the triggers and judges by the vehicle's telemetry. Loopback only."""

from __future__ import annotations

import dataclasses
import json
import math
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from riskland.bench.e2e import free_udp_port
from riskland.emulation.mavlink_vehicle import DROP_COMPANION_LINK, LOSE_POSITION
from riskland.vehicle.dialect import Autopilot
from sitl import ARDUPILOT, CANCEL, PX4, Flight, FlightScenarios, descending, landings, mode_after, read_flight_log, serving, take_over, wait_for_state

PROFILES = {"px4": PX4, "ardupilot": ARDUPILOT}



class SimFlight(Flight):
    """The test vehicle loses its position on MAV_CMD_USER_4, for as long as param1 says."""

    def cut_gps(self, cut: bool) -> None:
        assert self.gcs.command_acked(LOSE_POSITION, 600.0 if cut else 0.01) == 0


@pytest.fixture(scope="module", params=["px4", "ardupilot"])
def flight(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Flight]:
    companion, gcs = free_udp_port(), free_udp_port()
    # As PX4 SITL does: the vehicle sends to where the companion and the ground station listen.
    log = tmp_path_factory.mktemp(f"sim-{request.param}") / "vehicle.out"
    with log.open("w") as out:
        vehicle = subprocess.Popen(
            [sys.executable, "-m", "riskland.cli", "sim-vehicle", "--autopilot", request.param,
             "--out", f"udpout://127.0.0.1:{companion}", "--gcs", f"udpout://127.0.0.1:{gcs}", "--duration", "900"],
            stdout=out, stderr=subprocess.STDOUT,
        )
    profile = dataclasses.replace(PROFILES[request.param], gcs_url=f"udpin:127.0.0.1:{gcs}", companion_url=f"udpin://127.0.0.1:{companion}")
    try:
        f = SimFlight(profile)
        try:
            yield f
        finally:
            f.close()
    finally:
        vehicle.terminate()
        vehicle.wait(timeout=10)


CLIP_S, CLIP_FPS = 10.0, 15.0
PEOPLE_SEEN_S = 12.0  # scene time for which the people on the lawn are in view
FUZZ_DATAGRAMS = 3000


def nadir_clip(path: Path) -> Path:
    """What the camera sees hovering 40 m over the built-in scene's centre, as a video file."""
    import cv2

    from riskland.emulation.scene_camera import SceneCamera
    from riskland.emulation.synthetic import generate_scene
    from riskland.geometry import CameraModel, Pose

    camera = SceneCamera(generate_scene(0), CameraModel())
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), CLIP_FPS, (640, 360))
    for i in range(int(CLIP_S * CLIP_FPS)):
        writer.write(camera.render(Pose.at(0.0, 0.0, 40.0), i / CLIP_FPS).image)
    writer.release()
    return path


def lawn_with_people(folder: Path, centre_ne: tuple[float, float]) -> tuple[Path, np.ndarray]:
    """A 200 m lawn with a group of people in a 3 m square around `centre_ne`, in view for the
    first PEOPLE_SEEN_S s of scene time and hidden after (under a canopy, as far as the camera
    knows). Returns the manifest and the group's ground box (north min, north max, east min,
    east max)."""
    from riskland.emulation.agents import AgentTracks
    from riskland.emulation.scene import Scene
    from riskland.perception.classes import Cls

    mpp, n = 0.1, 2000
    background = np.full((n, n, 3), (60, 140, 70), np.uint8)
    labels = np.full((n, n), int(Cls.GRASS), np.uint8)
    scene = Scene("lawn", background, mpp, labels)
    col, row = scene.grid.to_cell(np.array(centre_ne, float))
    half = 15  # px
    frames = np.arange(int(PEOPLE_SEEN_S * 30))
    box = [col - half, row - half, col + half, row + half]
    scene.agents = AgentTracks(frames, np.tile(box, (len(frames), 1)), np.full(len(frames), int(Cls.PERSON)), np.zeros(len(frames)), 30.0)
    ground = [scene.grid.to_ground(np.array(c, float)) for c in ((box[0], box[1]), (box[2], box[3]))]
    norths, easts = sorted(g[0] for g in ground), sorted(g[1] for g in ground)
    return scene.save(folder), np.array([*norths, *easts])


def distance_to_box(point: tuple[float, float], box: np.ndarray) -> float:
    north = max(box[0] - point[0], 0.0, point[0] - box[1])
    east = max(box[2] - point[1], 0.0, point[1] - box[3])
    return math.hypot(north, east)


class TestSimVehicle(FlightScenarios):
    def test_the_warm_memory_avoids_people_seen_only_before_the_failsafe(self, flight: Flight, tmp_path: Path) -> None:
        """Hovering at 40 m over a lawn, the camera sees people below, who are then hidden from
        it before the failsafe. The cold daemon (warm_rate_hz = 0) knows nothing of them and
        lands among them; the warm one (the default, 2 Hz) remembers them and lands clear."""
        if flight.profile.autopilot is not Autopilot.PX4:
            pytest.skip("the warm memory is the daemon's, not the dialect's: the PX4 dialect shows it")
        measured = {}
        for name, rate in (("cold", 0.0), ("warm", 2.0)):
            flight.hover_at(40)
            seen = flight.gcs.snapshot()
            manifest, people = lawn_with_people(tmp_path / f"{name}-scene", (seen.north, seen.east))
            extra = f"[perception]\nsegmenter = \"oracle\"\n[service]\nwarm_rate_hz = {rate}\n"
            with serving(flight, tmp_path, name, camera=f'source = "scene"\nscene = "{manifest}"', extra=extra) as (_, log_dir):
                ready = next(r for r in read_flight_log(log_dir) if r["kind"] == "event" and r["what"] == "ready")
                hidden_at = ready["scene_t0"] + PEOPLE_SEEN_S
                assert time.monotonic() < hidden_at - 3.0, "riskland took too long to get ready to see the people"
                time.sleep(hidden_at + 1.0 - time.monotonic())
                take_over(flight)
                seen = flight.gcs.wait("touchdown and disarm", lambda s: not s.armed, 180)
                deadline = time.monotonic() + 10
                while not landings(log_dir) and time.monotonic() < deadline:
                    time.sleep(0.2)
            record = landings(log_dir)[-1]
            assert record["landed"], record
            measured[name] = {"clearance_m": distance_to_box((seen.north, seen.east), people), "warm_memory": record["warm_memory"]}
        (tmp_path / "measured.json").write_text(json.dumps(measured, indent=1))
        cold, warm = measured["cold"], measured["warm"]
        assert cold["warm_memory"] is None and cold["clearance_m"] == 0.0, measured  # among them
        assert warm["warm_memory"]["frames"] >= 10 and warm["warm_memory"]["high_m2"] >= 9.0, measured
        assert warm["clearance_m"] > 1.0, measured


    def test_garbage_on_its_link_neither_stops_it_nor_blocks_a_later_trigger(self, flight: Flight, tmp_path: Path) -> None:
        """Random datagrams, truncated frames and fuzzed MAVLink straight into the port riskland's
        MAVSDK listens on: it keeps running, and a valid trigger afterwards still takes over."""
        from hypothesis import HealthCheck, given, settings

        from mavlink_fuzz import datagram

        flight.hover_at(40)
        port = int(flight.profile.companion_url.rsplit(":", 1)[1])
        sent = []
        with serving(flight, tmp_path, "fuzz") as (proc, log_dir), socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:

            @settings(max_examples=FUZZ_DATAGRAMS, deadline=None, database=None, suppress_health_check=list(HealthCheck))
            @given(datagram())
            def send(data: bytes) -> None:
                sock.sendto(data, ("127.0.0.1", port))
                sent.append(len(data))

            send()
            time.sleep(1.0)
            assert proc.poll() is None, "riskland serve died of the noise"
            take_over(flight)  # the valid trigger still works
            wait_for_state(log_dir, "SEARCH", 5)
            flight.gcs.trigger(CANCEL)
            wait_for_state(log_dir, "HANDBACK", 5)
        (tmp_path / "measured.json").write_text(json.dumps({"datagrams": len(sent), "bytes": sum(sent)}))
        assert len(sent) == FUZZ_DATAGRAMS
        assert any(r["kind"] == "decision" and r["state"] == "TAKEOVER" for r in read_flight_log(log_dir))

    def test_a_lost_link_aborts_leaving_the_vehicle_to_its_own_failsafe(self, flight: Flight, tmp_path: Path) -> None:
        gcs, profile = flight.gcs, flight.profile
        with descending(flight, tmp_path, "linkloss") as (proc, log_dir):
            t_drop = time.monotonic()
            assert gcs.command_acked(DROP_COMPANION_LINK, 3.0) == 0  # the companion's link goes silent for 3 s
            wait_for_state(log_dir, "ABORT", 5)
            time.sleep(4.0)  # the link is back
            assert proc.poll() is None, "riskland serve died with its link"
            if profile.autopilot is Autopilot.PX4:  # the test vehicle keeps COM_OBL_RC_ACT 5
                assert gcs.snapshot().mode == "AUTO.LOITER"
        records = read_flight_log(log_dir)
        abort = next(r for r in records if r["kind"] == "decision" and r["state"] == "ABORT")
        assert abort["event"] == "telemetry_lost" and abort["command"] == "release"
        # telemetry_timeout_s (1 s) after the last sample, which came at most a few frames before the drop
        assert 0.9 <= abort["t"] - t_drop < 2.0
        assert not any(r["kind"] == "event" and r["what"] == "command" and r["command"] in ("land", "hold") for r in records)
        record = landings(log_dir)[-1]
        assert record["final_state"] == "ABORT" and record["reason"] == "telemetry_lost"

    def test_a_camera_that_stops_hands_back_to_the_land_mode(self, flight: Flight, tmp_path: Path) -> None:
        """A real camera source (a video file through OpenCV) whose frames stop during the
        emergency: the lander's frame timeout (1 s) hands back to the autopilot's land mode."""
        gcs, profile = flight.gcs, flight.profile
        clip = nadir_clip(tmp_path / "camera.avi")
        flight.hover_at(40)
        with serving(flight, tmp_path, "camera", camera=f'source = "file"\nuri = "{clip}"') as (proc, log_dir):
            ready = next(r for r in read_flight_log(log_dir) if r["kind"] == "event" and r["what"] == "ready")
            t_end = ready["first_frame_t"] + CLIP_S  # when the file runs out
            assert time.monotonic() < t_end - 3.0, "riskland took too long to get ready for this clip"
            time.sleep(t_end - 2.5 - time.monotonic())
            take_over(flight)
            wait_for_state(log_dir, "ABORT", 6)
            seen = gcs.wait(f"{profile.land} after the camera stopped", lambda s: mode_after(s, t_end, {profile.land}) is not None, 3)
            assert proc.poll() is None
        records = read_flight_log(log_dir)
        abort = next(r for r in records if r["kind"] == "decision" and r["state"] == "ABORT")
        assert abort["event"] == "frame_timeout" and abort["command"] == "land"
        frames = [r for r in records if r["kind"] == "decision" and r["frame"] is not None]
        assert frames and frames[-1]["t"] < t_end + 0.2  # the last frame came from the file
        assert 1.0 <= abort["t"] - frames[-1]["t"] < 1.5
        assert mode_after(seen, t_end, {profile.land}) - abort["t"] < 1.0  # type: ignore[operator]
        record = landings(log_dir)[-1]
        assert record["final_state"] == "ABORT" and record["reason"] == "frame_timeout"
        assert record["success"] is None and record["camera"] == "file"  # no labels to judge a real camera by
