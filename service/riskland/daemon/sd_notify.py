"""systemd's notify protocol (sd_notify(3)): one datagram of `KEY=value` lines to the socket
that `$NOTIFY_SOCKET` names. A few lines, so the service needs no C library; a no-op when the
variable is unset, as it is outside a `Type=notify` unit."""

from __future__ import annotations

import logging
import os
import socket
from collections.abc import Mapping

log = logging.getLogger("riskland")


class Notifier:
    def __init__(self, environ: Mapping[str, str] = os.environ) -> None:
        path = environ.get("NOTIFY_SOCKET", "")
        # "@name" is a socket in the abstract namespace.
        self._address = "\0" + path[1:] if path.startswith("@") else path
        self._socket: socket.socket | None = None
        if self._address:
            self._socket = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
        usec = environ.get("WATCHDOG_USEC", "")
        for_us = environ.get("WATCHDOG_PID", str(os.getpid())) == str(os.getpid())
        self.watchdog_s = int(usec) / 1e6 if usec.isdigit() and for_us else None
        """systemd's WatchdogSec, when it watches this process; None otherwise."""
        self._failed = False

    @property
    def enabled(self) -> bool:
        return self._socket is not None

    def notify(self, **fields: object) -> None:
        """Send `KEY=value` lines; a failure is logged once and never raised: systemd's
        bookkeeping must not take the service down."""
        if self._socket is None:
            return
        message = "\n".join(f"{key}={str(value).replace(chr(10), ' ')}" for key, value in fields.items())
        try:
            self._socket.sendto(message.encode(), self._address)
        except OSError as err:
            if not self._failed:
                log.warning("cannot notify systemd on %s (%s); carrying on", self._address.replace("\0", "@"), err.strerror)
                self._failed = True

    def ready(self, status: str) -> None:
        self.notify(READY=1, STATUS=status)

    def status(self, status: str) -> None:
        self.notify(STATUS=status)

    def watchdog(self) -> None:
        self.notify(WATCHDOG=1)

    def stopping(self, status: str) -> None:
        self.notify(STOPPING=1, STATUS=status)

    def close(self) -> None:
        if self._socket is not None:
            self._socket.close()
            self._socket = None
