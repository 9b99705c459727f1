"""`riskland bench --e2e`: what it computes from a flight log, and one real run against the
test vehicle (its numbers are the benchmark's business; here only that it measures a landing)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from riskland.bench.e2e import flight_log_latencies


def decision(state: str, t: float, sent_t: float | None, frame_t: float | None = None) -> dict:
    return {"kind": "decision", "state": state, "t": t, "sent_t": sent_t, "frame": None if frame_t is None else {"t": frame_t}}


def test_latencies_come_from_the_frames_capture_and_the_setpoints_send_times() -> None:
    records = [
        decision("STANDBY", 0.0, None),
        {"kind": "telemetry", "t": 0.01},
        decision("TAKEOVER", 0.033, 0.034),
        decision("SEARCH", 0.066, 0.070, frame_t=0.050),  # 20 ms from capture to setpoint
        decision("SEARCH", 0.100, 0.101),
        decision("DESCEND", 0.133, 0.140, frame_t=0.130),  # 10 ms
        decision("TOUCHDOWN", 0.166, None),
        decision("LANDED", 0.5, None),
    ]
    got = flight_log_latencies(records)
    assert got["frames"] == 2 and got["frame_to_setpoint_ms_p50"] == pytest.approx(15.0)
    assert got["setpoints"] == 4
    assert got["setpoint_interval_ms_max"] == pytest.approx(39.0)  # 0.101 → 0.140
    assert got["setpoint_interval_ms_p50"] == pytest.approx(36.0)  # 0.034 → 0.070, 0.070 → 0.101 (31), 39


def test_an_empty_log_gives_no_numbers_rather_than_made_up_ones() -> None:
    got = flight_log_latencies([])
    assert got["frames"] == 0 and got["frame_to_setpoint_ms_p95"] is None and got["setpoint_interval_ms_p99"] is None


def test_the_e2e_bench_flies_a_landing_and_reports_its_numbers() -> None:
    out = subprocess.run([sys.executable, "-m", "riskland.cli", "bench", "--e2e", "--json", "--standby-s", "1"], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    report = json.loads(out.stdout)
    assert report["landing"]["final_state"] == "LANDED" and report["landing"]["success"] is True
    assert report["frames"] > 50 and report["setpoints"] > 300
    assert 0 < report["frame_to_setpoint_ms_p50"] <= report["frame_to_setpoint_ms_p95"]
    assert 0 < report["setpoint_interval_ms_p50"] <= report["setpoint_interval_ms_p99"] <= report["setpoint_interval_ms_max"]
    assert report["landing"]["warm_memory"]["frames"] >= 1
    assert report["standby_cpu_pct_cold"] > 0 and report["standby_cpu_pct_warm"] > 0


def test_a_bad_standby_window_is_an_error() -> None:
    out = subprocess.run([sys.executable, "-m", "riskland.cli", "bench", "--e2e", "--standby-s", "0"], capture_output=True, text=True, timeout=60)
    assert out.returncode != 0 and "--standby-s: must be > 0" in out.stderr


def test_the_soak_bench_waits_in_standby_then_lands_and_reports_what_it_holds() -> None:
    out = subprocess.run([sys.executable, "-m", "riskland.cli", "bench", "--soak", "0.25", "--json"], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    report = json.loads(out.stdout)
    assert report["landing_success"] is True and report["landing"]["final_state"] == "LANDED"
    assert 0.2 <= report["minutes"] < 0.4
    assert report["rss_start_mb"] > 50 and report["threads_start"] > 3 and report["fds_start"] > 3
    assert report["log_bytes_per_h"] > 0 and report["log_rotations"] == 0 and report["cpu_pct"] > 0
    assert report["landing"]["warm_memory"]["frames"] >= 10  # 15 s at 2 Hz went into the memory


def test_a_soak_of_no_time_is_an_error() -> None:
    out = subprocess.run([sys.executable, "-m", "riskland.cli", "bench", "--soak", "0"], capture_output=True, text=True, timeout=60)
    assert out.returncode != 0 and "--soak: must be > 0 minutes" in out.stderr


def test_the_soak_reports_memory_growth_as_a_slope_after_the_warm_up() -> None:
    from riskland.bench.soak import Sample, soak_report

    # 10 minutes sampled every 10 s: a warm-up jump in the first minute, then 12 MB/h of growth
    samples = [Sample(t, 300.0 + (40.0 if t >= 30 else 0.0) + 12.0 * t / 3600, 20, 30, 0.05 * t, int(500 * t), 1) for t in np.arange(0.0, 601.0, 10.0)]
    report = soak_report(samples, {"final_state": "LANDED", "success": True})
    assert report["rss_slope_mb_per_h"] == pytest.approx(12.0, abs=0.01)  # the jump is not a leak
    assert report["cpu_pct"] == pytest.approx(5.0) and report["log_bytes_per_h"] == pytest.approx(500 * 3600, rel=1e-6)
    assert report["minutes"] == 10.0 and report["landing_success"] is True
