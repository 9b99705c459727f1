"""`riskland bench --e2e`: the real daemon, in this process, flown against the MAVLink test
vehicle (`riskland sim-vehicle`, a separate process, like an autopilot), on loopback.

Two sessions against one hovering vehicle:
1. STANDBY with the warm memory off: the CPU the daemon costs while it only waits;
2. STANDBY at the configured warm rate, then the trigger command from a ground-station link,
   and a whole landing.

From the second session's flight log come the two numbers the control loop is judged by:
- frame → setpoint: from a frame's capture time to the moment the first setpoint computed from
  it went to MAVSDK (`sent_t`); it holds the render or grab, the segmentation, the core and any
  wait for the control step;
- the interval between setpoints while riskland is in control.
CPU shares are of one core, from the process's CPU time over a wall-clock window: the daemon's
threads (MAVSDK's core, inference, the event loop, the live view's drawing) together. With
`gcs.video_url`, the stream's FFmpeg encoder, a child process, is reported on its own over the
second session's whole life.
"""

from __future__ import annotations

import asyncio
import dataclasses
import json
import logging
import resource
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from tqdm import tqdm

from riskland.config import Config
from riskland.control.lander import CONTROLLING, State
from riskland.errors import RisklandError

if TYPE_CHECKING:
    from riskland.daemon.service import Daemon

TRIGGER_COMMAND, TRIGGER_COMMAND_TARGET = 31010, (1, 191)
_READY_TIMEOUT_S = 30.0
_LANDING_TIMEOUT_S = 240.0


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that nothing holds right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _percentiles(values: list[float], *qs: float) -> list[float | None]:
    return [round(float(np.percentile(values, q)), 2) if values else None for q in qs]


def flight_log_latencies(records: list[dict]) -> dict[str, float | int | None]:
    """Frame→setpoint latencies and setpoint intervals, in ms, from a flight log's decisions."""
    decisions = [r for r in records if r.get("kind") == "decision"]
    latencies = [(r["sent_t"] - r["frame"]["t"]) * 1e3 for r in decisions if r.get("sent_t") is not None and r["frame"] is not None]
    sent = [r["sent_t"] for r in decisions if r.get("sent_t") is not None and State(r["state"]) in CONTROLLING]
    intervals = list(np.diff(sent) * 1e3)
    p50, p95 = _percentiles(latencies, 50, 95)
    i50, i99, imax = _percentiles(intervals, 50, 99, 100)
    return {
        "frames": len(latencies),
        "frame_to_setpoint_ms_p50": p50,
        "frame_to_setpoint_ms_p95": p95,
        "setpoints": len(sent),
        "setpoint_interval_ms_p50": i50,
        "setpoint_interval_ms_p99": i99,
        "setpoint_interval_ms_max": imax,
    }


@contextmanager
def test_vehicle(autopilot: str, folder: Path, duration_s: float = 900.0) -> Iterator[tuple[str, str]]:
    """`riskland sim-vehicle` hovering 40 m over the scene's centre, in its own process as an
    autopilot would be; yields the companion's and a ground station's link URLs (listening on
    loopback). Its output goes to `folder`/vehicle.out, and is quoted when something fails."""
    companion, gcs = free_udp_port(), free_udp_port()
    output = folder / "vehicle.out"
    with output.open("w") as out:
        vehicle = subprocess.Popen(
            [sys.executable, "-m", "riskland.cli", "sim-vehicle", "--autopilot", autopilot, "--out", f"udpout://127.0.0.1:{companion}",
             "--gcs", f"udpout://127.0.0.1:{gcs}", "--start", "0", "0", "40", "--duration", f"{duration_s:g}"],
            stdout=out, stderr=subprocess.STDOUT,
        )  # fmt: skip
    try:
        yield f"udpin://127.0.0.1:{companion}", f"udpin://127.0.0.1:{gcs}"
    except RisklandError as err:
        raise RisklandError(f"{err}; the test vehicle said: {output.read_text()[-600:]}") from None
    finally:
        vehicle.terminate()
        vehicle.wait(timeout=10)


async def _until(run: asyncio.Task, done: Callable[[], object], timeout_s: float, stopped: str, late: str) -> object:
    """Poll `done` until it gives something true, which is returned; the daemon's own error if
    it stops first, or `late` after `timeout_s`."""
    deadline = time.monotonic() + timeout_s
    while not (result := done()):
        if run.done():
            run.result()
            raise RisklandError(stopped)
        if time.monotonic() > deadline:
            raise RisklandError(late)
        await asyncio.sleep(0.1)
    return result


async def until_ready(daemon: Daemon, run: asyncio.Task) -> None:
    """Until the daemon could take the vehicle over."""

    def ready() -> bool:
        return daemon.control.commander is not None and daemon.tracker.takeover_refusal(daemon.clock(), daemon.config.triggers.min_altitude_m, 1.0) is None

    late = f"the daemon was not ready to take over the test vehicle within {_READY_TIMEOUT_S:g} s"
    await _until(run, ready, _READY_TIMEOUT_S, "the daemon stopped before it was ready", late)


async def until_landed(run: asyncio.Task, log_dir: Path) -> dict:
    """Until the daemon writes its landing record; the record."""
    late = f"no landing record within {_LANDING_TIMEOUT_S:g} s of the trigger"
    records = await _until(run, lambda: sorted(log_dir.glob("landing-*.json")), _LANDING_TIMEOUT_S, "the daemon stopped during the landing", late)
    return json.loads(records[-1].read_text())  # type: ignore[index]


async def trigger_and_land(run: asyncio.Task, gcs_url: str, log_dir: Path) -> dict:
    """The trigger command from the ground station's link, then until the landing record; the record."""
    from riskland.vehicle.ground_station import result_name, send_command

    answer = await asyncio.to_thread(send_command, gcs_url, TRIGGER_COMMAND, TRIGGER_COMMAND_TARGET)
    if answer != 0:
        raise RisklandError(f"the daemon answered the trigger {result_name(answer)}")
    return await until_landed(run, log_dir)


@contextmanager
def quiet_daemon() -> Iterator[None]:
    """The daemon's status lines held back: they would break a progress bar."""
    riskland_log = logging.getLogger("riskland")
    level = riskland_log.level
    riskland_log.setLevel(logging.ERROR)
    try:
        yield
    finally:
        riskland_log.setLevel(level)


def beside(config: Config, companion_url: str, log_dir: Path) -> Config:
    """`config` flown beside the test vehicle, logging to `log_dir`."""
    return dataclasses.replace(config, link=dataclasses.replace(config.link, url=companion_url), log=dataclasses.replace(config.log, dir=str(log_dir)))


async def _session(config: Config, standby_s: float, gcs_url: str | None, bar: tqdm) -> dict[str, object]:
    """One daemon: ready, `standby_s` of STANDBY measured, then (with `gcs_url`) a landing."""
    from riskland.daemon.service import Daemon

    children = resource.getrusage(resource.RUSAGE_CHILDREN)  # the stream's encoder is a child, counted once it exits
    started = time.monotonic()
    daemon = Daemon(config)
    run = asyncio.create_task(daemon.run())
    result: dict[str, object] = {}
    try:
        await until_ready(daemon, run)
        await asyncio.sleep(1.0)  # past the first warm frames and the parameter reads
        cpu, wall = time.process_time(), time.monotonic()
        await asyncio.sleep(standby_s)
        result["standby_cpu_pct"] = round(100 * (time.process_time() - cpu) / (time.monotonic() - wall), 1)
        bar.update()
        if gcs_url is None:
            return result
        result["landing"] = await trigger_and_land(run, gcs_url, Path(config.log.dir))
        bar.update()
        return result
    finally:
        daemon.request_stop("bench done")
        await run
        if config.gcs.video_url:
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu_s = after.ru_utime + after.ru_stime - children.ru_utime - children.ru_stime
            result["stream_encoder_cpu_pct"] = round(100 * cpu_s / (time.monotonic() - started), 1)


def run_e2e_bench(config: Config, autopilot: str = "px4", standby_s: float = 20.0, progress: bool = True) -> dict[str, object]:
    """The daemon against the test vehicle hovering 40 m over the built-in scene: STANDBY CPU
    (warm memory off, then at the configured rate) and one landing's latencies."""
    with tempfile.TemporaryDirectory(prefix="riskland-e2e-") as tmp, test_vehicle(autopilot, Path(tmp)) as (companion_url, gcs_url):
        cold_log, warm_log = Path(tmp) / "cold", Path(tmp) / "warm"
        cold = dataclasses.replace(beside(config, companion_url, cold_log), service=dataclasses.replace(config.service, warm_rate_hz=0.0))
        warm = beside(config, companion_url, warm_log)
        with quiet_daemon(), tqdm(total=3, desc="e2e bench", unit="phase", disable=not progress, leave=False) as bar:
            cold_result = asyncio.run(_session(cold, standby_s, None, bar))
            warm_result = asyncio.run(_session(warm, standby_s, gcs_url, bar))
        records = [json.loads(line) for path in sorted(warm_log.glob("flight-*.jsonl")) for line in path.read_text().splitlines() if line.strip()]
    landing = warm_result["landing"]
    assert isinstance(landing, dict)
    return {
        "autopilot": autopilot,
        "segmenter": landing["segmenter"],
        "control_rate_hz": config.service.control_rate_hz,
        "perception_rate_hz": config.service.perception_rate_hz,
        "warm_rate_hz": config.service.warm_rate_hz,
        **flight_log_latencies(records),
        "standby_cpu_pct_cold": cold_result["standby_cpu_pct"],
        "standby_cpu_pct_warm": warm_result["standby_cpu_pct"],
        "landing": {k: landing[k] for k in ("final_state", "success", "touchdown_xy_m", "time_s", "takeover_latency_s", "warm_memory")},
        **({"stream_url": config.gcs.video_url, "stream_encoder_cpu_pct": warm_result["stream_encoder_cpu_pct"]} if config.gcs.video_url else {}),
    }


def format_e2e_report(report: dict[str, object]) -> str:
    landing = report["landing"]
    assert isinstance(landing, dict)
    return "\n".join(
        [
            f"end to end: riskland serve against the test vehicle ({report['autopilot']}), {report['segmenter']}",
            f"  frame → setpoint      p50 {report['frame_to_setpoint_ms_p50']} ms   p95 {report['frame_to_setpoint_ms_p95']} ms   ({report['frames']} frames; target p95 ≤ 50 ms)",
            f"  setpoint interval     p50 {report['setpoint_interval_ms_p50']} ms   p99 {report['setpoint_interval_ms_p99']} ms   max {report['setpoint_interval_ms_max']} ms   ({report['setpoints']} setpoints; target p99 ≤ 60 ms)",
            f"  STANDBY CPU (of one core)   warm memory off {report['standby_cpu_pct_cold']}%   at {report['warm_rate_hz']} Hz {report['standby_cpu_pct_warm']}%",
            *([f"  live stream to {report['stream_url']}: its encoder {report['stream_encoder_cpu_pct']}% of one core over the warm session"] if "stream_url" in report else []),
            f"  the landing: {landing['final_state']}, success {landing['success']}, {landing['time_s']} s, takeover {landing['takeover_latency_s']} s",
        ]
    )
