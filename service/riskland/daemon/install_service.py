"""`riskland install-service`: lay out what the systemd unit expects, idempotently, and say
exactly what was done (or, with `--dry-run`, what would be).

Under `prefix` (/ by default):
- `usr/lib/sysusers.d/riskland.conf`: the system user and group `riskland`, declared for
  systemd-sysusers; on the live system (prefix /, as root) the user is created at once;
- `etc/riskland/` (0700) and `etc/riskland/riskland.toml` (0600), the example configuration,
  never overwritten once there; beside it `riskland-qgc-actions.json`, the QGroundControl
  actions file to copy to the ground station;
- `var/lib/riskland/` and `var/log/riskland/` (0700): state and logs;
- `etc/systemd/system/riskland.service`, with ExecStart pointing at this installation's
  `riskland`; replaced when it differs.
The folders and the configuration go to the riskland user when run as root.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

from riskland.errors import RisklandError

USER = "riskland"
_DEPLOY = Path(__file__).resolve().parent / "deploy"
UNIT_TEMPLATE = _DEPLOY / "riskland.service"
EXAMPLE_CONFIG = _DEPLOY / "riskland.toml"
QGC_ACTIONS = _DEPLOY / "riskland-qgc-actions.json"  # QGroundControl's "MAVLink Actions": the trigger and the cancel
SYSUSERS = f'u {USER} - "riskland emergency-landing service" /var/lib/riskland /usr/sbin/nologin\n'
_TEMPLATE_EXEC = "ExecStart=/usr/local/bin/riskland "


def riskland_executable() -> Path:
    """The `riskland` entry point of this installation (beside this Python)."""
    beside = Path(sys.executable).with_name("riskland")
    found = beside if beside.is_file() else shutil.which("riskland")
    if found is None:
        raise RisklandError("cannot find the riskland executable of this installation: install the package (pip install .) first")
    return Path(found).absolute()


def unit_text(executable: Path) -> str:
    template = UNIT_TEMPLATE.read_text(encoding="utf-8")
    if _TEMPLATE_EXEC not in template:
        raise RisklandError(f"{UNIT_TEMPLATE}: no '{_TEMPLATE_EXEC.strip()}' line to point at {executable}")
    return template.replace(_TEMPLATE_EXEC, f"ExecStart={executable} ")


@dataclass
class Installer:
    prefix: Path
    dry_run: bool = False
    executable: Path = field(default_factory=riskland_executable)
    report: list[str] = field(default_factory=list)

    @property
    def live(self) -> bool:
        """Installing onto the running system as root: users and ownership can be set."""
        return self.prefix.resolve() == Path("/") and os.geteuid() == 0

    def _say(self, done: str, would: str) -> None:
        self.report.append(would if self.dry_run else done)

    def path(self, absolute: str) -> Path:
        return self.prefix / absolute.lstrip("/")

    def _own(self, path: Path) -> None:
        if self.live and not self.dry_run:
            shutil.chown(path, USER, USER)

    def directory(self, absolute: str, mode: int = 0o700, owned: bool = True) -> None:
        path = self.path(absolute)
        if path.is_dir():
            if (path.stat().st_mode & 0o777) != mode:
                self._say(f"chmod {mode:o} {path}", f"would chmod {mode:o} {path}")
                if not self.dry_run:
                    path.chmod(mode)
            else:
                self.report.append(f"unchanged {path}/")
        else:
            self._say(f"created {path}/ ({mode:o})", f"would create {path}/ ({mode:o})")
            if not self.dry_run:
                path.mkdir(parents=True, exist_ok=True)
                path.chmod(mode)
        if owned and not self.dry_run and path.is_dir():
            self._own(path)

    def file(self, absolute: str, text: str, mode: int, replace: bool, owned: bool = False) -> None:
        """Write `text`; an existing file is kept unless `replace` and it differs."""
        path = self.path(absolute)
        if path.exists() and (not replace or path.read_text(encoding="utf-8") == text):
            self.report.append(f"kept {path}" if not replace else f"unchanged {path}")
            return
        done, would = ("replaced", "replace") if path.exists() else ("wrote", "write")
        self._say(f"{done} {path} ({mode:o})", f"would {would} {path} ({mode:o})")
        if self.dry_run:
            return
        path.parent.mkdir(parents=True, exist_ok=True)
        # Created with its mode, so the configuration is never readable by others, not even briefly.
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, mode)
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        path.chmod(mode)
        if owned:
            self._own(path)

    def user(self) -> None:
        self.file("/usr/lib/sysusers.d/riskland.conf", SYSUSERS, 0o644, replace=True)
        if not self.live:
            self.report.append(f"the {USER} user: declared in sysusers.d, created by systemd-sysusers at the target's next boot")
            return
        try:
            import pwd

            pwd.getpwnam(USER)
            self.report.append(f"unchanged user {USER}")
            return
        except KeyError:
            pass
        self._say(f"created user {USER}", f"would create user {USER}")
        if not self.dry_run:
            conf = self.path("/usr/lib/sysusers.d/riskland.conf")
            result = subprocess.run(["systemd-sysusers", str(conf)], capture_output=True, text=True)
            if result.returncode != 0:
                raise RisklandError(f"systemd-sysusers could not create the {USER} user: {result.stderr.strip()}")

    def run(self) -> list[str]:
        self.user()
        self.directory("/etc/riskland")
        self.file("/etc/riskland/riskland.toml", EXAMPLE_CONFIG.read_text(encoding="utf-8"), 0o600, replace=False, owned=True)
        self.file("/etc/riskland/riskland-qgc-actions.json", QGC_ACTIONS.read_text(encoding="utf-8"), 0o644, replace=True)
        self.directory("/var/lib/riskland")
        self.directory("/var/log/riskland")
        self.file("/etc/systemd/system/riskland.service", unit_text(self.executable), 0o644, replace=True)
        return self.report


def install_service(prefix: str | Path = "/", dry_run: bool = False) -> list[str]:
    """Lay out the service under `prefix`; one line per thing done (or that would be)."""
    prefix = Path(prefix)
    if prefix.exists() and not prefix.is_dir():
        raise RisklandError(f"--prefix: {prefix} is not a folder")
    installer = Installer(prefix, dry_run)
    try:
        return installer.run()
    except PermissionError as err:
        raise RisklandError(f"cannot write {err.filename}: run as root to install onto this system, or give --prefix a folder you own") from None
