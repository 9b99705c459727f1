"""One link to the autopilot, shared by the MAVSDK core and pymavlink.

MAVSDK owns the autopilot's port (serial, UDP or TCP) and streams the offboard setpoints. With
forwarding on, it also relays every message between that port and a second, loopback-only UDP
connection, where pymavlink reads telemetry and triggers and sends the companion's own messages
(HEARTBEAT, COMMAND_ACK, message-interval requests). A serial port has room for one owner, and
two sockets bound to one UDP port leave one of them deaf, so this is the way to share it.

MAVSDK keeps what is addressed to its own system and component id, so it runs under a
component id of its own (`link.setpoint_component_id`), and commands addressed to the
companion (`link.component_id`) travel on to pymavlink.
"""

from __future__ import annotations

import asyncio
import logging
import os
import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pymavlink import mavutil
from pymavlink.dialects.v20 import all as mavlink

from riskland.config import LinkConfig
from riskland.errors import ConfigError, RisklandError
from riskland.vehicle.dialect import Autopilot, set_mode_params

log = logging.getLogger("riskland.link")


_URL = re.compile(r"(?P<scheme>tcp|udpin|udpout)://(?P<host>[^:/\s]+):(?P<port>\d{1,5})|serial://(?P<device>/[^:\s]+)(?::(?P<baud>\d+))?")


class LinkError(RisklandError):
    """The autopilot cannot be reached, or its link cannot be opened."""


@dataclass(frozen=True)
class LinkUrl:
    scheme: str  # tcp, udpin, udpout or serial
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 57600

    def mavsdk(self) -> str:
        """The same link in MAVSDK 4's spelling: `tcp://` connects out (`tcpout://`)."""
        if self.scheme == "serial":
            return f"serial://{self.device}:{self.baud}"
        return f"{'tcpout' if self.scheme == 'tcp' else self.scheme}://{self.host}:{self.port}"

    def pymavlink(self) -> tuple[str, int]:
        """The same link as pymavlink's `mavlink_connection` takes it: (device, baud)."""
        return (self.device, self.baud) if self.scheme == "serial" else (f"{self.scheme}:{self.host}:{self.port}", 0)

    def __str__(self) -> str:
        return f"serial://{self.device}:{self.baud}" if self.scheme == "serial" else f"{self.scheme}://{self.host}:{self.port}"


def parse_link_url(url: str) -> LinkUrl:
    """`tcp://HOST:PORT`, `udpin://HOST:PORT`, `udpout://HOST:PORT` or `serial:///dev/X[:BAUD]`;
    anything else is an error that names `link.url`."""
    m = _URL.fullmatch(url.strip())
    if m is None:
        raise ConfigError(f"link.url: {url!r} is not tcp://HOST:PORT, udpin://HOST:PORT, udpout://HOST:PORT or serial:///dev/DEVICE:BAUD")
    if m["device"]:
        return LinkUrl("serial", device=m["device"], baud=int(m["baud"] or 57600))
    port = int(m["port"])
    if not 0 < port < 65536:
        raise ConfigError(f"link.url: port {port} is outside 1..65535")
    return LinkUrl(m["scheme"], m["host"], port)


def open_mavlink(device: str, **kwargs: Any) -> Any:
    """A pymavlink connection speaking MAVLink 2 from its first message, in the dialect that
    knows every message either autopilot sends (CURRENT_MODE included). Without MAVLINK20,
    pymavlink starts in MAVLink 1, whose COMMAND_ACK has no target and which cannot sign."""
    os.environ["MAVLINK20"] = "1"
    return mavutil.mavlink_connection(device, dialect="all", **kwargs)


def _forward_mavsdk_log(clock: Callable[[], float], quiet_s: float = 10.0) -> None:
    """MAVSDK's core prints its own log to stdout; riskland's log takes its warnings instead,
    each text at most once per `quiet_s` with a count of the repeats, so a noisy link cannot
    flood the journal."""
    import threading

    from mavsdk.logging import LogLevel, log_subscribe

    levels = {LogLevel.WARN: logging.WARNING, LogLevel.ERROR: logging.ERROR}
    last: dict[str, tuple[float, int]] = {}  # text: (when last logged, repeats since)
    lock = threading.Lock()

    def forward(level: LogLevel, message: str, file: str | None, line: int) -> bool:
        if level not in levels:
            return True
        now = clock()
        with lock:
            when, repeats = last.get(message, (-quiet_s, 0))
            if now - when < quiet_s:
                last[message] = (when, repeats + 1)
                return True
            last[message] = (now, 0)
        logging.getLogger("riskland.mavsdk").log(levels[level], "%s%s", message, f" (and {repeats} more in {quiet_s:g} s)" if repeats else "")
        return True

    log_subscribe(forward)


class AutopilotLink:
    """The open link: MAVSDK's system and plugins, and pymavlink's connection beside them."""

    def __init__(self, config: LinkConfig, signing_key: str = "") -> None:
        self.config = config
        self.url = parse_link_url(config.url)
        self._signing_key = signing_key
        self.mavsdk: Any = None
        self.system: Any = None
        self.conn: Any = None
        self.bad_packets = 0
        self._loop: asyncio.AbstractEventLoop | None = None

    async def open(self, on_message: Callable[[Any, float], None], clock: Callable[[], float]) -> None:
        """Connect, wait for the autopilot's first HEARTBEAT, and start handing every message
        pymavlink decodes to `on_message` with the time it arrived."""
        from mavsdk.asyncio import ForwardingOption
        from mavsdk.component_type import ComponentType
        from mavsdk.mavsdk import Configuration, Mavsdk

        c = self.config
        _forward_mavsdk_log(clock)
        # Port 0: the system picks a free loopback port, so no two services collide on one.
        self.conn = open_mavlink("udpin:127.0.0.1:0", source_system=c.system_id, source_component=c.component_id, robust_parsing=True)
        if self._signing_key:
            # Unsigned messages still parse; the trigger monitor lets only signed commands act.
            self.conn.setup_signing(bytes.fromhex(self._signing_key), sign_outgoing=True, allow_unsigned_callback=lambda mav, msg_id: True)
        local_port = self.conn.port.getsockname()[1]
        configuration = Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER)
        configuration.system_id, configuration.component_id = c.system_id, c.setpoint_component_id
        self.mavsdk = Mavsdk(configuration)
        for url in (self.url.mavsdk(), f"udpout://127.0.0.1:{local_port}"):
            try:
                self.mavsdk.add_any_connection_with_handle_and_forwarding(url, ForwardingOption.ON)
            except Exception as err:  # MAVSDK raises its own types, and RuntimeError for a bad device
                raise LinkError(f"link.url: cannot open {url}: {err}") from None
        self._loop = loop = asyncio.get_running_loop()
        loop.add_reader(self.conn.port.fileno(), self._readable, on_message, clock)
        found: asyncio.Future = loop.create_future()

        def on_result(system: Any) -> None:  # on MAVSDK's callback thread
            loop.call_soon_threadsafe(lambda: found.done() or found.set_result(system))

        # The callback form, so that a SIGTERM while waiting can cancel the wait.
        handle = self.mavsdk.first_autopilot_async(c.connect_timeout_s, on_result)
        try:
            self.system = await found
        finally:
            self.mavsdk.cancel_first_autopilot(handle)
        if self.system is None:
            raise LinkError(f"no autopilot HEARTBEAT on {self.url} within {c.connect_timeout_s:g} s (link.connect_timeout_s)")

    def _readable(self, on_message: Callable[[Any, float], None], clock: Callable[[], float]) -> None:
        t = clock()
        for _ in range(10_000):  # a flood cannot hold the event loop for ever
            try:
                msg = self.conn.recv_msg()
            except Exception as err:  # a malformed datagram must never stop the service
                self.bad_packets += 1
                log.debug("dropped an undecodable datagram: %s", err)
                continue
            if msg is None:
                return
            if msg.get_type() == "BAD_DATA":
                self.bad_packets += 1
                continue
            try:
                on_message(msg, t)
            except Exception:
                log.exception("while handling %s", msg.get_type())

    # -- what the companion sends itself --------------------------------------------------------
    def send_heartbeat(self, system_status: int) -> None:
        self.conn.mav.heartbeat_send(mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, system_status)

    def send_statustext(self, severity: int, text: str) -> None:
        """A STATUSTEXT of at most 50 characters (`vehicle.statustext.fit`), in one chunk."""
        self.conn.mav.statustext_send(severity, text.encode("ascii", "replace")[:50])

    def send_ack(self, command: int, result: int, target: tuple[int, int]) -> None:
        self.conn.mav.command_ack_send(command, result, 0, 0, target[0], target[1])

    def set_mode(self, autopilot: Autopilot, name: str) -> None:
        """MAV_CMD_DO_SET_MODE for a mode MAVSDK has no name for (ArduCopter's GUIDED_NOGPS);
        the autopilot's HEARTBEAT tells whether it took it."""
        main, sub = set_mode_params(autopilot, name)
        self.conn.mav.command_long_send(self.config.autopilot_system_id, mavlink.MAV_COMP_ID_AUTOPILOT1, mavlink.MAV_CMD_DO_SET_MODE, 0,
                                        mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub, 0, 0, 0, 0)

    def request_message_rates(self, rates_hz: dict[int, float]) -> None:
        """mavlink.MAV_CMD_SET_MESSAGE_INTERVAL per message: ArduPilot streams nothing it is not asked for."""
        for msg_id, hz in rates_hz.items():
            self.conn.mav.command_long_send(
                self.config.autopilot_system_id, mavlink.MAV_COMP_ID_AUTOPILOT1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id, 1e6 / hz, 0, 0, 0, 0, 0
            )

    def offboard(self) -> Any:
        """A new MAVSDK Offboard plugin on the autopilot."""
        from mavsdk.plugins.offboard import Offboard

        return Offboard(self.system)

    def plugins(self) -> tuple[Any, Any]:
        """MAVSDK's Action and Param plugins on the autopilot. The blocking calls run in
        threads, so the watchdog can use them while the event loop stands still."""
        from mavsdk.plugins.action import Action
        from mavsdk.plugins.param import Param

        return Action(self.system), Param(self.system)

    def close(self) -> None:
        if self._loop is not None and self.conn is not None:
            self._loop.remove_reader(self.conn.port.fileno())
        if self.mavsdk is not None:
            self.mavsdk.destroy()
        if self.conn is not None:
            self.conn.close()
