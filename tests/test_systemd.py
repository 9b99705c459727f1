"""The systemd deployment: the unit (verified, and rated by systemd's own security analysis),
`riskland install-service`, and the notify protocol, down to a daemon landing the test vehicle
under a fake NOTIFY_SOCKET whose watchdog pings stop when the control task stalls."""

from __future__ import annotations

import asyncio
import re
import shutil
import socket
import stat
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from riskland.errors import RisklandError
from riskland.daemon.install_service import install_service
from riskland.daemon.sd_notify import Notifier

REPO = Path(__file__).resolve().parents[1]
MAX_EXPOSURE = 2.0


def mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def installed(tmp_path: Path) -> Path:
    install_service(tmp_path)
    return tmp_path / "etc/systemd/system/riskland.service"


# -- the unit -------------------------------------------------------------------------------
needs_systemd_analyze = pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="systemd-analyze is not installed here (Debian/Ubuntu: the systemd package)")


@needs_systemd_analyze
def test_the_installed_unit_verifies(tmp_path: Path) -> None:
    unit = installed(tmp_path)
    out = subprocess.run(["systemd-analyze", "verify", str(unit)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and "riskland.service" not in out.stderr, out.stderr


@needs_systemd_analyze
def test_systemd_rates_the_unit_at_most_2(tmp_path: Path) -> None:
    unit = installed(tmp_path)
    out = subprocess.run(["systemd-analyze", "security", "--offline=true", str(unit)], capture_output=True, text=True, timeout=60)
    match = re.search(r"Overall exposure level for riskland\.service: (\d+\.\d+)", out.stdout + out.stderr)
    assert match, out.stdout[-2000:] + out.stderr[-2000:]
    assert float(match.group(1)) <= MAX_EXPOSURE, out.stdout


def test_the_unit_is_a_watched_notify_service_that_cannot_restart_forever() -> None:
    text = (REPO / "systemd" / "riskland.service").read_text()
    for line in ("Type=notify", "Restart=on-failure", "User=riskland", "SupplementaryGroups=video dialout", "CapabilityBoundingSet=", "UMask=0077",
                 "ProtectSystem=strict", "StateDirectory=riskland", "LogsDirectory=riskland", "SystemCallFilter=@system-service"):  # fmt: skip
        assert re.search(rf"^{re.escape(line)}$", text, re.M), line
    assert re.search(r"^WatchdogSec=\d+s$", text, re.M) and re.search(r"^StartLimitBurst=\d+$", text, re.M)
    assert "--config /etc/riskland/riskland.toml" in text


# -- install-service ------------------------------------------------------------------------
def test_install_service_lays_out_the_tree_with_private_modes(tmp_path: Path) -> None:
    report = install_service(tmp_path)
    config = tmp_path / "etc/riskland/riskland.toml"
    assert mode(config) == 0o600 and mode(config.parent) == 0o700
    assert mode(tmp_path / "var/lib/riskland") == 0o700 and mode(tmp_path / "var/log/riskland") == 0o700
    assert (tmp_path / "usr/lib/sysusers.d/riskland.conf").read_text().startswith("u riskland ")
    unit = (tmp_path / "etc/systemd/system/riskland.service").read_text()
    executable = re.search(r"^ExecStart=(\S+) serve ", unit, re.M).group(1)  # type: ignore[union-attr]
    assert Path(executable).is_file() and Path(executable).name == "riskland"
    assert config.read_text() == (REPO / "systemd" / "riskland.toml").read_text()
    assert any(line.startswith("wrote ") and line.endswith("riskland.toml (600)") for line in report)


def test_install_service_is_idempotent_and_keeps_an_edited_config(tmp_path: Path) -> None:
    install_service(tmp_path)
    config = tmp_path / "etc/riskland/riskland.toml"
    config.write_text('[link]\nurl = "udpin://0.0.0.0:14540"\n')
    unit = tmp_path / "etc/systemd/system/riskland.service"
    unit.write_text("stale\n")
    (tmp_path / "var/lib/riskland").chmod(0o755)
    report = install_service(tmp_path)
    assert config.read_text() == '[link]\nurl = "udpin://0.0.0.0:14540"\n'  # the user's edit is not lost
    assert "Type=notify" in unit.read_text() and mode(tmp_path / "var/lib/riskland") == 0o700
    assert any(line.startswith("replaced ") for line in report) and any(line.startswith("kept ") for line in report)
    again = install_service(tmp_path)
    assert all(line.startswith(("unchanged", "kept", "the riskland user")) for line in again), again


def test_a_dry_run_changes_nothing_and_says_what_it_would_do(tmp_path: Path) -> None:
    report = install_service(tmp_path / "root", dry_run=True)
    assert not (tmp_path / "root").exists()
    assert sum(line.startswith("would ") for line in report) == 7, report


def test_install_service_into_a_file_is_an_error(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("")
    with pytest.raises(RisklandError, match="is not a folder"):
        install_service(tmp_path / "file")


def test_the_cli_prints_what_it_did(tmp_path: Path) -> None:
    out = subprocess.run([sys.executable, "-m", "riskland.cli", "install-service", "--prefix", str(tmp_path), "--dry-run"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and "would write" in out.stdout and "nothing was changed" in out.stdout
    assert not (tmp_path / "etc").exists()


# -- the notify protocol --------------------------------------------------------------------
class NotifySocket:
    """A stand-in for systemd's notify socket: collects (time, message) datagrams."""

    def __init__(self, path: Path) -> None:
        self.path = str(path)
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(self.path)
        self.sock.settimeout(0.2)
        self.messages: list[tuple[float, dict[str, str]]] = []
        self._stop = False
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        while not self._stop:
            try:
                data = self.sock.recv(4096)
            except TimeoutError:
                continue
            fields = dict(line.split("=", 1) for line in data.decode().splitlines())
            self.messages.append((time.monotonic(), fields))

    def close(self) -> None:
        self._stop = True
        self._thread.join()
        self.sock.close()

    def times(self, key: str) -> list[float]:
        return [t for t, m in self.messages if key in m]


def test_the_notifier_is_silent_without_a_socket() -> None:
    notifier = Notifier({})
    assert not notifier.enabled and notifier.watchdog_s is None
    notifier.ready("x")  # nothing to send to, nothing raised


def test_the_notifier_sends_key_value_lines_and_reads_the_watchdog(tmp_path: Path) -> None:
    sink = NotifySocket(tmp_path / "notify")
    try:
        notifier = Notifier({"NOTIFY_SOCKET": sink.path, "WATCHDOG_USEC": "6000000"})
        assert notifier.watchdog_s == 6.0
        notifier.ready("STANDBY\nsecond line")
        notifier.watchdog()
        deadline = time.monotonic() + 2
        while len(sink.messages) < 2 and time.monotonic() < deadline:
            time.sleep(0.01)
    finally:
        sink.close()
    assert [m for _, m in sink.messages] == [{"READY": "1", "STATUS": "STANDBY second line"}, {"WATCHDOG": "1"}]


def test_a_watchdog_meant_for_another_process_is_not_ours() -> None:
    assert Notifier({"NOTIFY_SOCKET": "/nowhere", "WATCHDOG_USEC": "6000000", "WATCHDOG_PID": "1"}).watchdog_s is None


def test_an_unreachable_socket_is_logged_once_and_never_raised(caplog: pytest.LogCaptureFixture, tmp_path: Path) -> None:
    notifier = Notifier({"NOTIFY_SOCKET": str(tmp_path / "gone")})
    for _ in range(3):
        notifier.status("STANDBY")
    assert sum("cannot notify systemd" in r.message for r in caplog.records) == 1


def test_the_daemon_notifies_systemd_through_a_landing_and_its_pings_stop_when_the_control_task_stalls(tmp_path: Path) -> None:
    """Against the test vehicle: READY=1 once the link is up, STATUS= at each state of the
    landing, WATCHDOG=1 every WatchdogSec/3 from the control task, and none while it is stuck."""
    from inprocess import land_once

    watchdog_s, stall_s = 0.6, 1.5
    sink = NotifySocket(tmp_path / "notify")

    async def stall(daemon) -> tuple[float, float]:
        await asyncio.sleep(1.0)
        step = daemon.control.step

        def stuck() -> None:  # one control step that never ends in time: a hung pipeline
            daemon.control.step = step
            time.sleep(stall_s)

        stalled_at = time.monotonic()
        daemon.control.step = stuck
        await asyncio.sleep(stall_s + 1.5)
        return stalled_at, stalled_at + stall_s

    try:
        _, (stall_from, stall_to) = land_once(tmp_path / "logs", notifier=Notifier({"NOTIFY_SOCKET": sink.path, "WATCHDOG_USEC": str(int(watchdog_s * 1e6))}), after=stall)
    finally:
        sink.close()
    messages = [m for _, m in sink.messages]
    assert "STATUS" in messages[0] and "waiting for the autopilot" in messages[0]["STATUS"]
    ready = next(i for i, m in enumerate(messages) if m.get("READY") == "1")
    assert not any("WATCHDOG" in m for m in messages[:ready])
    statuses = [m["STATUS"].split(" ")[0].rstrip(";") for m in messages if "STATUS" in m]
    for state in ("TAKEOVER", "SEARCH", "DESCEND", "TOUCHDOWN", "LANDED"):
        assert state in statuses, statuses
    assert statuses.index("TAKEOVER") < statuses.index("SEARCH") < statuses.index("DESCEND") < statuses.index("LANDED")
    pings = sink.times("WATCHDOG")
    steady = [b - a for a, b in zip(pings, pings[1:]) if b < stall_from]
    assert len(steady) > 20 and max(steady) < watchdog_s, max(steady)  # never near WatchdogSec while healthy
    assert not any(stall_from + 0.1 < t < stall_to - 0.05 for t in pings), "a watchdog ping came from a stuck control task"
    assert any(t > stall_to for t in pings), "the pings did not come back after the stall"
    assert messages[-1].get("STOPPING") == "1"
