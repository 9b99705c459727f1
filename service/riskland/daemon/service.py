"""`riskland serve`: the companion service. It waits in STANDBY beside the autopilot, takes over
on a failsafe, lands with the core, and hands back when it must.

The asyncio wiring around the pure core:
- the link (`vehicle/link.py`) hands every MAVLink message to the telemetry tracker and the
  trigger monitor as it arrives;
- a fixed-rate control task steps the lander, streams its setpoint through MAVSDK offboard and
  carries out its commands; it never waits on inference, but a new risk frame wakes it early;
- a perception task renders or grabs a frame and segments it in a worker thread, and leaves the
  newest risk frame for the control step: at the perception rate during the emergency, and at
  the low warm rate in STANDBY while the vehicle is flying, so the risk memory already holds
  what was seen before the failsafe;
- the companion's HEARTBEAT at 1 Hz, status lines for journald, and a JSON-lines flight log
  (every decision and telemetry sample of an emergency; events and 1 Hz telemetry otherwise)
  flushed per line and fsynced every second;
- a watchdog thread hands back if the control loop stops stepping while in control;
- under systemd (`Type=notify`), READY=1 once the autopilot, the camera and the model are up,
  STATUS= with each status line, and WATCHDOG=1 from the control task.
On SIGTERM or SIGINT it hands back first (`lander.abort_mode`), then exits. After each
emergency it writes `landing-<UTC time>.json` and returns to STANDBY.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import signal
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import all as mavlink

from riskland.camera.opencv_source import OpenCVSource
from riskland.camera.scene_source import SceneSource, open_scene
from riskland.config import Config, redacted
from riskland.control.descent import within_autopilot_limit
from riskland.control.lander import MODE_COMMAND, CONTROLLING, TERMINAL, Command, Event, Lander, LanderInput, RiskFrame, State
from riskland.daemon.episode import Episode
from riskland.errors import RisklandError
from riskland.geometry import CameraModel
from riskland.perception.classes import load_risk_table, risk_lut
from riskland.records.flight_logs import FlightLogs, unused_path, utc_stamp
from riskland.records.decision_log import plain
from riskland.daemon.sd_notify import Notifier
from riskland.emulation.segmenters import open_segmenter
from riskland.telemetry import Telemetry
from riskland.records.trajectory_plot import plot_trajectory
from riskland.records.video import LandingVideo
from riskland.vehicle.dialect import AUTOPILOT_PARAMS, MODE_MESSAGE, climb_thrust, descent_limit_m_s
from riskland.vehicle.link import AutopilotLink
from riskland.vehicle.offboard import OffboardCommander
from riskland.vehicle.telemetry import PoseHistory, TelemetryTracker
from riskland.vehicle.triggers import Action, Trigger, TriggerMonitor
from riskland.daemon.watchdog import ControlWatchdog

log = logging.getLogger("riskland")

# SYS_STATUS, BATTERY_STATUS, EXTENDED_SYS_STATE and HOME_POSITION as the core and the
# triggers need them; the mode (MODE_MESSAGE) fast enough to see a pilot's change within a few
# control steps.
_MESSAGE_RATES_HZ = {
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: 2.0,
    mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: 2.0,
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0,
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: 1.0,
}
_MODE_RATE_HZ = 10.0


class Daemon:
    def __init__(self, config: Config, clock=time.monotonic, wall=time.time, notifier: Notifier | None = None) -> None:
        self.config = config
        self.clock, self.wall = clock, wall
        self.notifier = notifier or Notifier()
        self.camera_model = CameraModel.from_config(config.camera)
        self.lander = Lander(config, self.camera_model)
        link = config.link
        self.tracker = TelemetryTracker(link.autopilot_system_id)
        self.monitor = TriggerMonitor(config.triggers, link.system_id, link.component_id, link.autopilot_system_id)
        self.lut = risk_lut(load_risk_table(config.perception.risk_table or None))
        # Opened before the link, so a bad scene, camera or model is an error before anything flies.
        self.segmenter = open_segmenter(config.perception)
        self.link = AutopilotLink(link, config.triggers.signing_key)
        self.commander: OffboardCommander | None = None
        self.episode: Episode | None = None
        self.log_dir = Path(config.log.dir)
        try:
            self.log_dir.mkdir(parents=True, exist_ok=True)
            self.logs = FlightLogs(self.log_dir, wall, config.log.rotate_mb, config.log.keep_mb)
        except OSError as err:
            raise RisklandError(f"log.dir: cannot write the flight log in {self.log_dir} ({err.strerror})") from None
        # The camera last: a real one starts its reader thread.
        cam = config.camera
        self.source: SceneSource | OpenCVSource = (
            SceneSource(open_scene(cam), self.camera_model, cam.origin_ne_m, clock())
            if cam.source == "scene"
            else OpenCVSource(cam, (self.camera_model.width_px, self.camera_model.height_px), clock)
        )
        self.scene = self.source.scene if isinstance(self.source, SceneSource) else None
        self._failsafe: Trigger | None = None
        self._cancel = False
        self._seen: tuple[RiskFrame, np.ndarray] | None = None  # the newest risk frame and its image
        self._landing_path: Path | None = None  # landing-<UTC at the trigger>.json
        self._video: LandingVideo | None = None
        self._stop = asyncio.Event()
        self._wake_perception = asyncio.Event()
        self._wake_control = asyncio.Event()
        self._stop_reason = ""
        self._tasks: list[asyncio.Task] = []
        self._inference = ThreadPoolExecutor(max_workers=1, thread_name_prefix="riskland-inference")
        self._watchdog = ControlWatchdog(config.service.stall_timeout_s, self._on_stall, clock)
        self._last_state = self.lander.state
        self._last_telemetry_record = -1.0
        self._last_rates_request = -1e9

    # -- lifecycle ----------------------------------------------------------------------------
    def request_stop(self, reason: str) -> None:
        if not self._stop.is_set():
            self._stop_reason = reason
            log.info("%s: stopping (handing back first if in control)", reason)
            self._stop.set()

    async def run(self) -> None:
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGTERM, signal.SIGINT):
            with contextlib.suppress(NotImplementedError, RuntimeError):  # not on the main thread
                loop.add_signal_handler(sig, self.request_stop, sig.name)
        stop = asyncio.create_task(self._stop.wait())
        try:
            connect = asyncio.create_task(self._connect())
            await asyncio.wait([stop, connect], return_when=asyncio.FIRST_COMPLETED)
            if not connect.done():  # stopped while still connecting
                connect.cancel()
                return
            connect.result()
            self._event("config", header=True, config=redacted(self.config), signed_commands=bool(self.config.triggers.signing_key))
            camera: dict[str, object] = {"camera": self.config.camera.source}
            if isinstance(self.source, OpenCVSource):
                camera.update(uri=self.config.camera.uri, first_frame_t=self.source.started_t)
            else:
                camera.update(scene=self.source.scene.name, scene_t0=self.source.t0)  # the daemon's time at the scene's t = 0
            self._event("ready", header=True, url=str(self.link.url), **camera)
            self._prune_logs()
            status = self.tracker.status
            self.notifier.ready(f"STANDBY; {status.autopilot.value if status else 'autopilot'} on {self.link.url}")
            self._tasks = [
                asyncio.create_task(coro, name=name)
                for name, coro in (
                    ("control", self._control_loop()),
                    ("perception", self._perception_loop()),
                    ("heartbeat", self._heartbeat_loop()),
                    ("housekeeping", self._housekeeping_loop()),
                )
            ]
            self._watchdog.start()
            done, _ = await asyncio.wait([stop, *self._tasks], return_when=asyncio.FIRST_COMPLETED)
            for task in done:
                if task is not stop and task.exception() is not None:
                    raise task.exception()  # type: ignore[misc]
        finally:
            stop.cancel()
            await self._shutdown()

    async def _connect(self) -> None:
        log.info("connecting to the autopilot on %s", self.link.url)
        self.notifier.status(f"waiting for the autopilot on {self.link.url}")
        await self.link.open(self._on_message, self.clock)
        link = self.config.link
        status = self.tracker.status
        deadline = self.clock() + 5.0
        while status is None and self.clock() < deadline:
            await asyncio.sleep(0.05)
            status = self.tracker.status
        if status is None:
            raise RisklandError(f"{self.link.url}: MAVSDK saw the autopilot, but no HEARTBEAT of a PX4 or ArduPilot autopilot reached riskland")
        self._request_rates()
        action, params = self.link.plugins()
        values = await self._read_params(params, AUTOPILOT_PARAMS[status.autopilot])
        self.commander = OffboardCommander(self.link.offboard, action, climb_thrust(status.autopilot, self.config.vehicle, values))
        limit = descent_limit_m_s(status.autopilot, values)
        if limit is not None and limit < self.config.descent.fast_rate_m_s:
            self.config = replace(self.config, descent=within_autopilot_limit(self.config.descent, limit))
            self.lander = Lander(self.config, self.camera_model)  # no frame has reached the old one yet
            log.info("descent: at most %.1f m/s high up, within the autopilot's own descent limit of %.1f m/s", self.config.descent.fast_rate_m_s, limit)
        log.info("connected: %s, system %d, mode %s; climb→thrust from %s", status.autopilot.value, link.autopilot_system_id, status.mode.name, values or "the configuration")

    async def _read_params(self, params: Any, groups: tuple[tuple[str, ...], ...]) -> dict[str, float]:
        """The first group of parameter names the autopilot knows, one at a time (MAVSDK's
        parameter client mixes up concurrent answers); {} when it knows none of them."""
        for names in groups:
            values: dict[str, float] = {}
            for name in names:
                try:
                    values[name] = await asyncio.wait_for(asyncio.to_thread(params.get_param_float, name), 5.0)
                except Exception:  # absent in this autopilot version, or no answer in time
                    break
            if len(values) == len(names):
                return values
        return {}

    async def _shutdown(self) -> None:
        self.notifier.stopping(f"stopping ({self._stop_reason or 'stop'}) in {self.lander.state.value}")
        for task in self._tasks:
            task.cancel()
        if self._tasks:
            # Bounded, so that a task that will not stop cannot keep the hand-back from happening.
            _, pending = await asyncio.wait(self._tasks, timeout=2.0)
            for task in pending:
                log.error("task %s did not stop within 2 s of its cancel; handing back regardless", task.get_name())
        self._watchdog.stop()
        state = self.lander.state
        if state in CONTROLLING and self.commander is not None:
            command = MODE_COMMAND[self.config.lander.abort_mode]
            log.warning("%s during %s: handing back to the autopilot (%s) before exit", self._stop_reason or "stopping", state.value, command.value)
            try:
                error = await asyncio.wait_for(self.commander.execute(command), 5.0)
            except asyncio.TimeoutError:
                error = "no answer within 5 s"
            self._event("handback", state=state.value, command=command.value, why=self._stop_reason or "stop", error=error)
            if self.episode is not None:
                self.episode.notes.append(f"handed back to {command.value} on {self._stop_reason or 'stop'}")
                self._finish_episode(final_state=State.HANDBACK.value)
        elif self.episode is not None:
            self.episode.notes.append(f"service stopped ({self._stop_reason or 'stop'}) in {state.value}")
            self._finish_episode(final_state=state.value)
        self._event("stopped", why=self._stop_reason)
        if isinstance(self.source, OpenCVSource):
            self.source.close()
        self.logs.close()
        self.link.close()
        self.notifier.close()
        self._inference.shutdown(wait=False, cancel_futures=True)

    # -- messages -----------------------------------------------------------------------------
    def _on_message(self, msg: Any, t: float) -> None:
        problem = self.tracker.feed(msg, t)
        if problem and str(self.tracker.rejected).rstrip("0") == "1":  # the 1st, 10th, 100th…: a flood stays readable
            log.warning("refused telemetry (%d so far): %s", self.tracker.rejected, problem)
        if msg.get_type() == "STATUSTEXT" and self.tracker.from_autopilot(msg):
            log.info("autopilot says: %s", msg.text)
        trigger = self.monitor.feed(msg, t)
        if trigger is not None:
            self._on_trigger(trigger)

    def _on_trigger(self, trigger: Trigger) -> None:
        state = self.lander.state
        result = mavlink.MAV_RESULT_ACCEPTED
        if trigger.action is Action.REFUSE:
            result = mavlink.MAV_RESULT_DENIED
            log.warning("ignored: %s", trigger.describe())
        elif trigger.action is Action.CANCEL:
            if state in CONTROLLING or state is State.TOUCHDOWN:
                self._cancel = True
                log.warning("cancel: %s", trigger.describe())
            else:
                log.info("cancel with nothing to cancel (%s): %s", state.value, trigger.describe())
        elif state is State.STANDBY and self._failsafe is None:
            refusal = self.tracker.takeover_refusal(trigger.t, self.config.triggers.min_altitude_m, self.config.lander.telemetry_timeout_s)
            if refusal:
                result = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
                log.warning("no takeover (%s): %s", refusal, trigger.describe())
            else:
                self._failsafe = trigger
                log.warning("failsafe: %s", trigger.describe())
        self._event("trigger", action=trigger.action.value, trigger_kind=trigger.kind, source=list(trigger.source), detail=trigger.detail, state=state.value, result=result)
        if trigger.command is not None:
            self.link.send_ack(trigger.command, result, trigger.source)

    # -- control ------------------------------------------------------------------------------
    async def _control_loop(self) -> None:
        """A step every period, and one at once when a new risk frame is ready, so the frame's
        setpoint does not wait for the next tick; the period then counts from that step."""
        period = 1.0 / self.config.service.control_rate_hz
        # systemd's watchdog hears from this task, so a stuck control loop gets the process
        # restarted; the in-process watchdog has handed back long before.
        ping_s = self.notifier.watchdog_s / 3 if self.notifier.watchdog_s else None
        next_t = last_ping = self.clock()
        while True:
            self._wake_control.clear()
            self._control_step()
            self._watchdog.beat(self.lander.state in CONTROLLING)
            if ping_s is not None and self.clock() - last_ping >= ping_s:
                self.notifier.watchdog()
                last_ping = self.clock()
            next_t += period
            if next_t < self.clock() - period:
                next_t = self.clock()  # fell behind: step on from now, no burst
            if await self._sleep(next_t - self.clock(), self._wake_control):
                next_t = self.clock()

    def _control_step(self) -> None:
        now = self.clock()
        telemetry = self.tracker.latest()
        seen, self._seen = self._seen, None
        frame, image = seen if seen is not None else (None, None)
        failsafe, self._failsafe = self._failsafe, None
        cancel, self._cancel = self._cancel, False
        if failsafe is not None and self.lander.state is State.STANDBY:
            status = self.tracker.status
            self.episode = Episode(now, {"kind": failsafe.kind, "source": list(failsafe.source), "detail": failsafe.detail}, status.autopilot.value if status else "", telemetry)
            self._landing_path = unused_path(self.log_dir, f"landing-{utc_stamp(self.wall())}", ".json")
            if self.config.log.video:
                self._video = LandingVideo(self._landing_path.with_suffix(".mp4"), self.camera_model, self.config.stabilizer.tau_m, self.config.service.perception_rate_hz)
            if self.lander.warm_frames:
                seen, high = self.lander.pipeline.memory.coverage_m2(self.config.risk.high_level)
                self.episode.warm_memory = {"frames": self.lander.warm_frames, "seen_m2": round(seen, 1), "high_m2": round(high, 1)}
            if isinstance(self.source, SceneSource) and telemetry is not None and not self.source.covers(telemetry.north_m, telemetry.east_m):
                note = "the vehicle is outside the camera's scene: its frames show no ground (check camera.origin_ne_m)"
                log.warning("%s", note)
                self.episode.notes.append(note)
        decision = self.lander.step(LanderInput(now, telemetry, frame, failsafe=failsafe is not None, cancel=cancel))
        if decision.event is Event.FAILSAFE:
            self._wake_perception.set()  # the emergency's first frame now, not at the next warm one
        if self.episode is not None:
            self.episode.observe(decision, telemetry)
            if self._video is not None and decision.frame is not None and seen is not None:
                self._video.add(image, frame.risk, decision, frame.pose, decision.t - self.episode.t_trigger)
        commander, sent_t = self.commander, None
        if commander is not None and telemetry is not None and decision.setpoint is not None and not self._watchdog.fired:
            commander.stream(decision.setpoint, telemetry, now)
            sent_t = self.clock()
        self._record(decision, telemetry, now, sent_t, frame.pose if decision.frame is not None and seen is not None else None)
        if decision.state is not self._last_state:
            self._status_line(decision.state, decision.event.value if decision.event else "", telemetry)
            self._last_state = decision.state
            if decision.event is Event.TELEMETRY_LOST:
                log.warning("telemetry lost for %g s: riskland stops commanding, and the autopilot's own failsafe acts", self.config.lander.telemetry_timeout_s)
        if commander is not None and decision.command is not Command.NONE:
            asyncio.get_running_loop().create_task(self._execute(decision.command))
        if decision.state in TERMINAL:
            self._finish_episode()

    async def _execute(self, command: Command) -> None:
        assert self.commander is not None
        error = await self.commander.execute(command)
        self._event("command", command=command.value, error=error)

    def _on_stall(self, age_s: float) -> None:
        """From the watchdog thread: the loop is stuck while in control, so hand back from here."""
        assert self.commander is not None
        command = MODE_COMMAND[self.config.lander.abort_mode]
        log.error("control loop silent for %.2f s while in control: handing back (%s) from the watchdog", age_s, command.value)
        error = self.commander.hand_back_blocking(command)
        if self.episode is not None:
            self.episode.notes.append(f"watchdog: control loop silent {age_s:.2f} s, handed back to {command.value}" + (f" ({error})" if error else ""))

    # -- perception ---------------------------------------------------------------------------
    async def _perception_loop(self) -> None:
        """At `perception_rate_hz` in control; at `warm_rate_hz` in STANDBY while the vehicle
        could be taken over (the warm memory). A failsafe wakes it at once."""
        service = self.config.service
        loop = asyncio.get_running_loop()
        while True:
            started = self.clock()
            self._wake_perception.clear()
            controlling = self.lander.state in CONTROLLING
            warm = service.warm_rate_hz > 0 and self.lander.state is State.STANDBY and self._failsafe is None
            warm = warm and self.tracker.takeover_refusal(started, self.config.triggers.min_altitude_m, self.config.lander.telemetry_timeout_s) is None
            if controlling or warm:
                try:
                    # The worker gets copies: the event loop keeps feeding the tracker meanwhile.
                    seen = await loop.run_in_executor(self._inference, self._perceive, started, self.tracker.latest(), self.tracker.history())
                except Exception:
                    log.exception("perception failed; the lander's frame timeout decides")
                else:
                    if seen is not None:
                        self._seen = seen
                        self._wake_control.set()
            period = 1.0 / (service.perception_rate_hz if controlling else service.warm_rate_hz or service.perception_rate_hz)
            await self._sleep(period - (self.clock() - started), self._wake_perception)

    @staticmethod
    async def _sleep(seconds: float, wake: asyncio.Event) -> bool:
        """Sleep, or less if `wake` is set meanwhile; whether it was."""
        # Not asyncio.wait_for: on Python 3.11 it returns instead of raising when the task is
        # cancelled just as `wake` is set (CPython gh-86296), and a loop that swallowed its
        # cancel kept the daemon from handing back on SIGTERM.
        with contextlib.suppress(TimeoutError):
            async with asyncio.timeout(max(seconds, 0.0)):
                await wake.wait()
        return wake.is_set()

    def _perceive(self, t: float, latest: Telemetry | None, history: PoseHistory) -> tuple[RiskFrame, np.ndarray] | None:
        """The newest frame, segmented, with the pose at its capture time from the telemetry's
        ring buffer (the scene source renders its frame at that very pose), and its image;
        None without a new frame or recent telemetry."""
        if latest is None or t - latest.t > self.config.lander.telemetry_timeout_s:
            return None
        view = self.source.grab(t, history.pose_at)
        if view is None:
            return None
        return RiskFrame(view.t, self.segmenter.risk(view), view.pose), view.image

    def _plot(self, source: SceneSource, episode: Episode, summary: dict, path: Path) -> None:
        track = np.array(episode.track)
        track[:, 1:3] -= source.origin  # into the scene's frame
        touchdown = summary["touchdown_xy_m"] and source.to_scene(*summary["touchdown_xy_m"])
        verdict = {True: "success", False: "FAILED", None: "no labels to judge by"}[summary["success"]] if summary["landed"] else summary["final_state"]
        title = f"{summary['autopilot']}, {summary['scene']}: {verdict}, {summary['time_s'] or float('nan'):.1f} s after the {summary['trigger']['kind']} trigger"
        try:
            plot_trajectory(source.scene, track, touchdown, summary["success"], path, title)
        except Exception:
            log.exception("could not draw %s", path)

    # -- the companion's own messages and records ---------------------------------------------
    async def _heartbeat_loop(self) -> None:
        while True:
            busy = self.lander.state in CONTROLLING or self.lander.state is State.TOUCHDOWN
            self.link.send_heartbeat(mavlink.MAV_STATE_ACTIVE if busy else mavlink.MAV_STATE_STANDBY)
            await asyncio.sleep(1.0)

    async def _housekeeping_loop(self) -> None:
        """fsync the flight log every second; status lines; re-ask for telemetry that stopped
        (an autopilot that rebooted has forgotten the rates)."""
        last_status = self.clock()
        while True:
            await asyncio.sleep(1.0)
            await asyncio.to_thread(self.logs.current.sync)
            if self.lander.state is State.STANDBY and self.episode is None and self.logs.rotate_if_due() is not None:
                log.info("flight log continues in %s (log.rotate_mb %g)", self.logs.current.path, self.config.log.rotate_mb)
                self._prune_logs()
            now = self.clock()
            telemetry = self.tracker.latest()
            stale = telemetry is None or now - telemetry.t > 2.0
            if stale and now - self._last_rates_request > 5.0:
                self._request_rates()
            if self.lander.state is State.STANDBY and now - last_status >= self.config.service.status_interval_s:
                self._status_line(State.STANDBY, "", telemetry)
                last_status = now

    def _request_rates(self) -> None:
        assert self.tracker.status is not None
        hz = self.config.link.telemetry_rate_hz
        mode = MODE_MESSAGE[self.tracker.status.autopilot]
        self.link.request_message_rates({**_MESSAGE_RATES_HZ, mode: _MODE_RATE_HZ, mavlink.MAVLINK_MSG_ID_ATTITUDE: hz, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: hz})
        self._last_rates_request = self.clock()

    def _status_line(self, state: State, event: str, telemetry: Telemetry | None) -> None:
        status = self.tracker.status
        parts = [state.value + (f" ({event})" if event else "")]
        if status is not None:
            parts.append(f"{status.autopilot.value} {status.mode.name}{', armed' if status.armed else ''}")
            if status.battery_remaining_pct is not None:
                parts.append(f"battery {status.battery_remaining_pct}%")
        if telemetry is not None:
            age = self.clock() - telemetry.t
            parts.append(f"at ({telemetry.north_m:.1f}, {telemetry.east_m:.1f}) m, {telemetry.altitude_m:.1f} m up" + (f", telemetry {age:.1f} s old" if age > 1.0 else ""))
        else:
            parts.append("no position yet")
        log.info("%s", "; ".join(parts))
        self.notifier.status("; ".join(parts))

    def _record(self, decision, telemetry: Telemetry | None, now: float, sent_t: float | None, frame_pose) -> None:
        in_emergency = self.episode is not None
        if in_emergency or decision.event is not None:
            self.logs.current.write(decision, sent_t=sent_t, frame_pose=frame_pose)
        if telemetry is not None and (in_emergency or now - self._last_telemetry_record >= 1.0):
            self.logs.current.write_record({"kind": "telemetry", "t_now": now, **plain(telemetry)})
            self._last_telemetry_record = now

    def _event(self, what: str, header: bool = False, **fields: object) -> None:
        """A record of the flight log; a `header` one also starts every later flight log."""
        record = {"kind": "event", "t": self.clock(), "what": what, **fields}
        (self.logs.write_header if header else self.logs.current.write_record)(record)

    def _prune_logs(self) -> None:
        for path in self.logs.prune():
            log.info("deleted the old flight log %s (log.keep_mb %g)", path, self.config.log.keep_mb)

    def _finish_episode(self, final_state: str | None = None) -> None:
        episode, self.episode = self.episode, None
        self.lander = Lander(self.config, self.camera_model)
        self._last_state = State.STANDBY
        if episode is None:
            return
        truth = None
        if episode.touchdown is not None and isinstance(self.source, SceneSource):
            t = episode.touchdown
            truth = self.source.truth((t.north_m, t.east_m), episode.t_touchdown or self.clock(), self.lut, self.config.risk.high_level)
        summary = {
            **episode.summary(truth, judged=self.scene is not None and self.scene.labels is not None),
            "scene": self.scene.name if self.scene else None,
            "camera": self.config.camera.source,
            "dynamic": self.scene.dynamic if self.scene else None,
            "controlled": True,
            "segmenter": self.segmenter.name,
            "seed": self.config.camera.seed,
        }
        if final_state is not None:  # the service stopped before the lander finished
            summary["final_state"], summary["reason"] = final_state, self._stop_reason or "stop"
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
        self._event("landing", path=str(path), **summary)
        verdict = {True: "safely", False: "on a hazard", None: "(no labels to judge by)"}[summary["success"]] if summary["landed"] else "did not land"
        log.info("%s %s: %s; wrote %s", summary["final_state"], verdict, summary.get("reason") or "", path)

