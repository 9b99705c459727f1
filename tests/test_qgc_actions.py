"""The QGroundControl "MAVLink Actions" file riskland ships: it parses as QGC reads it, and its
two buttons send exactly the trigger and the cancel that riskland is configured to act on. The
landings in tests/sitl.py (the test vehicle and real SITL) send their commands from this file."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from riskland.config import Config, load_config
from riskland.daemon.install_service import QGC_ACTIONS, install_service

REPO = Path(__file__).resolve().parents[1]
LABELS = ("Emergency land (riskland)", "Cancel riskland landing")


def actions() -> dict[str, dict]:
    data = json.loads(QGC_ACTIONS.read_text(encoding="utf-8"))
    assert data["fileType"] == "MavlinkActions" and data["version"] == 1
    for action in data["actions"]:  # QGC's required fields, and only ones it knows
        assert {"label", "description", "mavCmd"} <= set(action) <= {"label", "description", "mavCmd", "compId", *(f"param{i}" for i in range(1, 8))}
    return {a["label"]: a for a in data["actions"]}


@pytest.mark.parametrize("config", [None, "systemd/riskland.toml", "sitl_configs/ardupilot/riskland.toml", "sitl_configs/px4/riskland.toml"])
def test_the_buttons_send_the_configured_trigger_and_cancel_to_the_companion(config: str | None) -> None:
    c = load_config(REPO / config) if config else Config()
    found = actions()
    assert sorted(found) == sorted(LABELS)
    trigger, cancel = (found[label] for label in LABELS)
    assert (trigger["mavCmd"], cancel["mavCmd"]) == (c.triggers.command, c.triggers.cancel_command)
    assert trigger["compId"] == cancel["compId"] == c.link.component_id
    assert 255 in c.triggers.accept_system_ids  # QGroundControl's own system id


def test_install_service_puts_it_beside_the_config(tmp_path: Path) -> None:
    report = install_service(tmp_path)
    installed = tmp_path / "etc/riskland/riskland-qgc-actions.json"
    assert installed.read_text() == QGC_ACTIONS.read_text() and installed.stat().st_mode & 0o777 == 0o644
    assert any(line.startswith("wrote ") and line.endswith("riskland-qgc-actions.json (644)") for line in report)
