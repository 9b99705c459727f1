"""`riskland bench --soak MINUTES`: the hours a companion computer waits, in minutes. The real
daemon, in this process, waits in STANDBY beside the MAVLink test vehicle hovering 40 m up, with
the warm memory at its configured rate, for the given time, then lands it on the trigger command.

It samples the process every `sample_s` from /proc: resident memory, threads (the native ones
too: MAVSDK's, onnxruntime's) and open file descriptors, and reports them at the start and the
end with memory's slope per hour (a least-squares line over the samples after the first minute's
warm-up, or all of them in a shorter soak), the CPU share of one core, the flight log's bytes per
hour, how often it rotated, and the landing's outcome. Memory that keeps growing is a defect to
find, not a number to report: the slope is what says so.
"""

from __future__ import annotations

import asyncio
import dataclasses
import os
import tempfile
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from riskland.bench.e2e import beside, quiet_daemon, test_vehicle, trigger_and_land, until_ready
from riskland.config import Config
from riskland.errors import RisklandError

_WARM_UP_S = 60.0  # the first frames, the model's arenas, MAVSDK's buffers: not a leak


@dataclasses.dataclass(frozen=True)
class Sample:
    t: float
    rss_mb: float
    threads: int
    fds: int
    cpu_s: float
    log_bytes: int
    logs: int


def sample(log_dir: Path) -> Sample:
    """This process now, from /proc/self, and the flight logs in `log_dir`."""
    status = dict(line.split(":", 1) for line in Path("/proc/self/status").read_text().splitlines() if ":" in line)
    logs = sorted(log_dir.glob("flight-*.jsonl"))
    return Sample(
        time.monotonic(), int(status["VmRSS"].split()[0]) / 1024, int(status["Threads"]), len(os.listdir("/proc/self/fd")),
        time.process_time(), sum(p.stat().st_size for p in logs), len(logs),
    )


def rss_slope_mb_per_h(samples: list[Sample]) -> float | None:
    """Resident memory's least-squares slope, after the warm-up where the soak is long enough."""
    settled = [s for s in samples if s.t - samples[0].t >= _WARM_UP_S]
    use = settled if len(settled) >= 3 else samples
    if len(use) < 3:
        return None
    t = np.array([s.t for s in use])
    return round(float(np.polyfit(t - t[0], [s.rss_mb for s in use], 1)[0]) * 3600.0, 2)


def soak_report(samples: list[Sample], landing: dict) -> dict[str, object]:
    first, last = samples[0], samples[-1]
    hours = (last.t - first.t) / 3600.0
    return {
        "minutes": round(hours * 60.0, 2),
        "rss_start_mb": round(first.rss_mb, 1),
        "rss_end_mb": round(last.rss_mb, 1),
        "rss_slope_mb_per_h": rss_slope_mb_per_h(samples),
        "threads_start": first.threads,
        "threads_end": last.threads,
        "fds_start": first.fds,
        "fds_end": last.fds,
        "cpu_pct": round(100.0 * (last.cpu_s - first.cpu_s) / (last.t - first.t), 1),
        "log_bytes_per_h": round((last.log_bytes - first.log_bytes) / hours) if hours > 0 else None,
        "log_rotations": last.logs - first.logs,
        "landing_success": landing.get("success"),
        "landing": {k: landing.get(k) for k in ("final_state", "success", "time_s", "warm_memory")},
    }


async def _soak(config: Config, seconds: float, gcs_url: str, sample_s: float, bar: tqdm) -> tuple[list[Sample], dict]:
    from riskland.daemon.service import Daemon

    log_dir = Path(config.log.dir)
    daemon = Daemon(config)
    run = asyncio.create_task(daemon.run())
    try:
        await until_ready(daemon, run)
        samples = [sample(log_dir)]
        end = samples[0].t + seconds
        while (now := time.monotonic()) < end:
            await asyncio.sleep(min(sample_s, end - now))
            if run.done():
                raise RisklandError("the daemon stopped during the soak")
            samples.append(sample(log_dir))
            bar.update(round(samples[-1].t - samples[-2].t))
        return samples, await trigger_and_land(run, gcs_url, log_dir)
    finally:
        daemon.request_stop("soak done")
        await run


def run_soak_bench(config: Config, minutes: float, autopilot: str = "px4", sample_s: float = 10.0, progress: bool = True) -> dict[str, object]:
    seconds = minutes * 60.0
    with tempfile.TemporaryDirectory(prefix="riskland-soak-") as tmp, test_vehicle(autopilot, Path(tmp), duration_s=seconds + 600) as (companion_url, gcs_url):
        soaked = beside(config, companion_url, Path(tmp) / "logs")
        with quiet_daemon(), tqdm(total=round(seconds), desc="soak in STANDBY", unit="s", disable=not progress, leave=False) as bar:
            samples, landing = asyncio.run(_soak(soaked, seconds, gcs_url, min(sample_s, max(seconds / 3, 0.5)), bar))
    return {"autopilot": autopilot, "warm_rate_hz": config.service.warm_rate_hz, **soak_report(samples, landing)}


def format_soak_report(report: dict[str, object]) -> str:
    slope = report["rss_slope_mb_per_h"]
    return "\n".join([
        f"soak: riskland serve in STANDBY for {report['minutes']} min beside the test vehicle ({report['autopilot']}), warm memory at {report['warm_rate_hz']} Hz, then a landing",
        f"  resident memory   {report['rss_start_mb']} → {report['rss_end_mb']} MB, slope {slope if slope is not None else '-'} MB/h",
        f"  threads           {report['threads_start']} → {report['threads_end']}",
        f"  file descriptors  {report['fds_start']} → {report['fds_end']}",
        f"  CPU               {report['cpu_pct']}% of one core",
        f"  flight log        {report['log_bytes_per_h']} bytes/h, {report['log_rotations']} rotations",
        f"  landing           {report['landing']['final_state']}, success {report['landing_success']}",  # type: ignore[index]
    ])
