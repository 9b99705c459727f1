"""The daemon reads the autopilot's own limits at connect and keeps to them: here the MAVLink
test vehicle as PX4, whose MPC_Z_VEL_MAX_DN (1.5 m/s) is below the fast descent's 4 m/s."""

from __future__ import annotations

import json
from pathlib import Path

from riskland.config import Config
from riskland.control.descent import SINK_MARGIN
from riskland.daemon.service import Daemon


def test_the_fast_descent_keeps_within_the_autopilots_descent_limit(tmp_path: Path) -> None:
    from inprocess import land_once

    async def rates(daemon: Daemon) -> tuple[float, float]:
        return daemon.config.descent.fast_rate_m_s, daemon.control.lander.config.descent.fast_rate_m_s

    assert Config().descent.fast_rate_m_s > Config().descent.rate_m_s > 1.5
    landing, (configured, flown) = land_once(tmp_path / "logs", after=rates)
    assert landing["landed"], landing
    # The paper's rate is the floor: the limit only takes away the extra speed high up.
    assert configured == flown == Config().descent.rate_m_s
    (flight_log,) = (tmp_path / "logs").glob("flight-*.jsonl")
    records = [json.loads(line) for line in flight_log.read_text().splitlines()]
    header = next(r for r in records if r["kind"] == "event" and r["what"] == "config")
    assert header["config"]["descent"]["fast_rate_m_s"] == configured  # the log says what was flown
    sinks = [-r["setpoint"]["climb_m_s"] for r in records if r["kind"] == "decision" and r.get("setpoint")]
    assert sinks and max(sinks) <= SINK_MARGIN * configured + 1e-6
