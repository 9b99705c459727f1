"""The flight recorder: the JSON-lines flight log (every decision and telemetry sample of an
emergency; events and 1 Hz telemetry otherwise), flushed per line, fsynced every second,
rotated and pruned in STANDBY; and, per emergency, its episode and the landing record it leaves,
`landing-<UTC time>.json`, with the trajectory plot over a scene and the optional video; and the
live view for the ground station (`gcs.video_url`), from every frame segmented, in STANDBY too."""

from __future__ import annotations

import asyncio
import json
import logging
import math
import os
import threading
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np

from riskland.camera.opencv_source import OpenCVSource
from riskland.camera.scene_source import SceneSource
from riskland.config import Config, redacted
from riskland.control.lander import LanderDecision, RiskFrame, State
from riskland.daemon.episode import Episode
from riskland.daemon.emergency_record import EmergencyFile, EmergencyRecord, state_dir
from riskland.errors import RisklandError
from riskland.geometry import CameraModel, Pose
from riskland.perception.classes import load_risk_table, risk_lut
from riskland.perception.visual_position import PositionState
from riskland.records.decision_log import plain
from riskland.records.flight_logs import FlightLogs, unused_path, utc_stamp
from riskland.records.video import LandingVideo, LiveStream
from riskland.telemetry import Telemetry
from riskland.vehicle.triggers import Trigger

log = logging.getLogger("riskland")


def open_flight_logs(config: Config, wall: Callable[[], float]) -> FlightLogs:
    """The flight logs in `log.dir`, which is made if need be; a clear error if it cannot be."""
    folder = Path(config.log.dir)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        return FlightLogs(folder, wall, config.log.rotate_mb, config.log.keep_mb)
    except OSError as err:
        raise RisklandError(f"log.dir: cannot write the flight log in {folder} ({err.strerror})") from None


def position_record(position: PositionState) -> dict[str, object]:
    """What the position rests on, as the flight log keeps it: with the GPS, how far the
    odometry drifted from it over the comparison window; without, the odometry's newest step."""
    step = position.step
    odometry = None
    if step is not None:
        odometry = {"north_m": round(step.north_m, 3), "east_m": round(step.east_m, 3), "ok": step.ok, "reason": step.reason, "inliers": step.inliers,
                    "sigma_m": round(step.sigma_m, 4) if math.isfinite(step.sigma_m) else None, "height_bias_m": round(step.height_bias_m, 3)}
    drift = position.drift_m
    return {"source": position.source, "without_gps_s": round(position.without_gps_s, 3), "drift_m": None if drift is None else round(drift, 3), "odometry": odometry}


class FlightRecorder:
    def __init__(self, config: Config, camera_model: CameraModel, logs: FlightLogs, source: SceneSource | OpenCVSource, segmenter_name: str,
                 clock: Callable[[], float], wall: Callable[[], float]) -> None:
        self.config, self.camera_model, self.logs, self.source, self.segmenter_name = config, camera_model, logs, source, segmenter_name
        self.clock, self.wall = clock, wall
        self.scene = source.scene if isinstance(source, SceneSource) else None
        self.lut = risk_lut(load_risk_table(config.perception.risk_table or None))
        self.log_dir = Path(config.log.dir)
        self.episode: Episode | None = None
        self._landing_path: Path | None = None  # landing-<UTC at the trigger>.json
        self._video: LandingVideo | None = None
        self._last_telemetry_record = -1.0
        self.live = self._open_live_stream(config)
        # The emergency record, for a restarted process to resume from (daemon/resumption.py).
        self.emergency_file = EmergencyFile(state_dir(config))
        self.resumable = config.service.resume_within_s > 0 and self.emergency_file.open()
        self.resumed_from: dict[str, object] | None = None  # set by the resumption before its failsafe
        self._record: EmergencyRecord | None = None
        self._record_lock = threading.Lock()

    def _open_live_stream(self, config: Config) -> LiveStream | None:
        gcs = config.gcs
        if not gcs.video_url:
            return None
        log.info("streaming the annotated camera view to %s (H.264 over RTP, %g fps, %d kbit/s)", gcs.video_url, gcs.video_fps, gcs.video_kbps)
        return LiveStream(gcs.video_url, self.camera_model, config.stabilizer.tau_m, gcs.video_fps, gcs.video_kbps)

    # -- the flight log -----------------------------------------------------------------------
    def event(self, what: str, header: bool = False, **fields: object) -> None:
        """A record of the flight log; a `header` one also starts every later flight log."""
        record = {"kind": "event", "t": self.clock(), "what": what, **fields}
        (self.logs.write_header if header else self.logs.current.write_record)(record)

    def started(self, config: Config, url: str) -> None:
        """The headers of every flight log: the configuration flown, the link and the camera."""
        self.event("config", header=True, config=redacted(config), signed_commands=bool(config.triggers.signing_key))
        camera: dict[str, object] = {"camera": config.camera.source}
        if isinstance(self.source, OpenCVSource):
            camera.update(uri=config.camera.uri, first_frame_t=self.source.started_t)
        else:
            camera.update(scene=self.source.scene.name, scene_t0=self.source.t0)  # the daemon's time at the scene's t = 0
        self.event("ready", header=True, url=url, **camera)
        self.prune()

    def record(self, decision: LanderDecision, telemetry: Telemetry | None, now: float, sent_t: float | None, frame_pose: Pose | None,
               position: PositionState | None = None) -> None:
        """A control step: every one in an emergency, those with an event otherwise, and the
        telemetry (and what its position rests on, with odometry) at 1 Hz in STANDBY."""
        in_emergency = self.episode is not None
        if in_emergency or decision.event is not None:
            self.logs.current.write(decision, sent_t=sent_t, frame_pose=frame_pose)
        if telemetry is not None and (in_emergency or now - self._last_telemetry_record >= 1.0):
            self.logs.current.write_record({"kind": "telemetry", "t_now": now, **plain(telemetry)})
            if position is not None:
                self.logs.current.write_record({"kind": "position", "t_now": now, **position_record(position)})
            self._last_telemetry_record = now

    def prune(self) -> None:
        for path in self.logs.prune():
            log.info("deleted the old flight log %s (log.keep_mb %g)", path, self.config.log.keep_mb)

    async def run(self, state: Callable[[], State]) -> None:
        """fsync every second, and refresh the emergency record; rotate only in STANDBY, so an
        emergency stays whole in one file."""
        while True:
            await asyncio.sleep(1.0)
            await asyncio.to_thread(self.logs.current.sync)
            if self._record is not None:
                self._record = replace(self._record, updated_utc=self.wall())
                await asyncio.to_thread(self._write_record)
            if state() is State.STANDBY and self.episode is None and self.logs.rotate_if_due() is not None:
                log.info("flight log continues in %s (log.rotate_mb %g)", self.logs.current.path, self.config.log.rotate_mb)
                self.prune()

    def close(self) -> None:
        if self.live is not None:
            self.live.close()
        self.logs.close()

    # -- the emergency ------------------------------------------------------------------------
    def begin(self, now: float, failsafe: Trigger, autopilot: str, telemetry: Telemetry | None, warm_memory: dict[str, float] | None,
              home_down_m: float | None = None) -> None:
        self.episode = Episode(now, {"kind": failsafe.kind, "source": list(failsafe.source), "detail": failsafe.detail}, autopilot, telemetry)
        self.episode.warm_memory = warm_memory
        resumed, self.resumed_from = self.resumed_from, None
        self.episode.resumed_from = resumed
        self._landing_path = unused_path(self.log_dir, f"landing-{utc_stamp(self.wall())}", ".json")
        if self.resumable:
            first = resumed or {"trigger": self.episode.trigger, "trigger_utc": self.wall()}
            self._record = EmergencyRecord(first["trigger"], first["trigger_utc"], self.wall(), autopilot, home_down_m, os.getpid(), self._landing_path.name)  # type: ignore[arg-type]
            self._save_record()
        if self.config.log.video:
            self._video = LandingVideo(self._landing_path.with_suffix(".mp4"), self.camera_model, self.config.stabilizer.tau_m, self.config.service.perception_rate_hz)
        if isinstance(self.source, SceneSource) and telemetry is not None and not self.source.covers(telemetry.north_m, telemetry.east_m):
            self.note("the vehicle is outside the camera's scene: its frames show no ground (check camera.origin_ne_m)", warn=True)

    def observe(self, decision: LanderDecision, telemetry: Telemetry | None, seen: tuple[RiskFrame, np.ndarray] | None) -> None:
        if self.live is not None and seen is not None:  # in STANDBY too: the warm frames
            elapsed = decision.t - self.episode.t_trigger if self.episode is not None else 0.0
            try:
                self.live.offer(seen[1], seen[0].risk, decision, seen[0].pose, elapsed, decision.t)
            except Exception as err:  # the picture is the operator's help, never a reason not to land
                log.error("gcs.video_url: cannot stream to %s (%s); going on without the live view", self.live.url, err)
                self.live = None
        if self.episode is None:
            return
        self.episode.observe(decision, telemetry)
        if self._video is not None and decision.frame is not None and seen is not None:
            frame, image = seen
            self._video.add(image, frame.risk, decision, frame.pose, decision.t - self.episode.t_trigger)

    def note(self, text: str, warn: bool = False) -> None:
        """A line in the landing record's notes (and the journal's, with `warn`)."""
        if warn:
            log.warning("%s", text)
        if self.episode is not None:
            self.episode.notes.append(text)

    def _save_record(self) -> None:
        """Off the event loop where there is one: the fsyncs must not delay the takeover's setpoints."""
        try:
            asyncio.get_running_loop().run_in_executor(None, self._write_record)
        except RuntimeError:
            self._write_record()

    def _write_record(self) -> None:
        with self._record_lock:  # a write that comes after the emergency ended must not bring the record back
            record = self._record
            if record is None:
                return
            try:
                self.emergency_file.write(record)
            except OSError as err:
                log.error("cannot write the emergency record %s (%s): a restart could not resume this landing", self.emergency_file.path, err.strerror)

    def finish(self, final_state: str | None = None, reason: str = "") -> None:
        """The landing record, once the lander is done or the service stops before it is
        (`final_state`, `reason`); nothing without an emergency. The emergency record goes:
        it ended on purpose."""
        with self._record_lock:
            if self._record is not None:
                self._record = None
                self.emergency_file.remove()
        episode, self.episode = self.episode, None
        if episode is None:
            return
        truth, true_ne = None, None
        if episode.touchdown is not None and isinstance(self.source, SceneSource):
            t, when = episode.touchdown, episode.t_touchdown or self.clock()
            true_ne = self.source.true_ne(when)  # judged where the vehicle really stands, where the simulator says
            truth = self.source.truth(true_ne or (t.north_m, t.east_m), when, self.lut, self.config.risk.high_level)
        summary = {
            **episode.summary(truth, judged=self.scene is not None and self.scene.labels is not None, true_ne=true_ne),
            "scene": self.scene.name if self.scene else None,
            "camera": self.config.camera.source,
            "dynamic": self.scene.dynamic if self.scene else None,
            "controlled": True,
            "segmenter": self.segmenter_name,
            "seed": self.config.camera.seed,
        }
        if final_state is not None:
            summary["final_state"], summary["reason"] = final_state, reason or "stop"
        path, self._landing_path = self._landing_path, None
        assert path is not None  # chosen at the trigger, with the episode
        video, self._video = self._video, None
        if video is not None:
            summary["video"] = {"path": str(video.path), "dropped_frames": video.dropped}
            asyncio.get_running_loop().run_in_executor(None, video.close)  # the last frames are still being encoded
        path.write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
        if len(episode.track) >= 2 and isinstance(self.source, SceneSource):
            # The picture takes a few hundred ms: off the event loop.
            asyncio.get_running_loop().run_in_executor(None, self._plot, self.source, episode, summary, path.with_suffix(".png"))
        self.event("landing", path=str(path), **summary)
        verdict = {True: "safely", False: "on a hazard", None: "(no labels to judge by)"}[summary["success"]] if summary["landed"] else "did not land"
        log.info("%s %s: %s; wrote %s", summary["final_state"], verdict, summary.get("reason") or "", path)

    @staticmethod
    def _plot(source: SceneSource, episode: Episode, summary: dict, path: Path) -> None:
        track = np.array(episode.track)
        track[:, 1:3] -= source.origin  # into the scene's frame
        touchdown = summary["touchdown_xy_m"] and source.to_scene(*summary["touchdown_xy_m"])
        verdict = {True: "success", False: "FAILED", None: "no labels to judge by"}[summary["success"]] if summary["landed"] else summary["final_state"]
        title = f"{summary['autopilot']}, {summary['scene']}: {verdict}, {summary['time_s'] or float('nan'):.1f} s after the {summary['trigger']['kind']} trigger"
        from riskland.records.trajectory_plot import plot_trajectory  # matplotlib: half a second a restart need not wait

        try:
            plot_trajectory(source.scene, track, touchdown, summary["success"], path, title)
        except Exception:
            log.exception("could not draw %s", path)
