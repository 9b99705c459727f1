"""Failsafe triggers: which MAVLink messages start the emergency landing, and which cancel it.

- A COMMAND_LONG (or COMMAND_INT) addressed to the companion's own system and component id:
  `triggers.command` (MAV_CMD_USER_1) starts the landing, `triggers.cancel_command`
  (MAV_CMD_USER_2) hands back. Only accepted senders count: the autopilot's system and
  `triggers.accept_system_ids` (255, the usual ground station). With a signing key, only
  commands signed with it count.
- The autopilot's own failsafe states: HEARTBEAT system_status CRITICAL or EMERGENCY, and
  BATTERY_STATUS charge_state CRITICAL or EMERGENCY (or a remaining-charge threshold), each held
  for `debounce_samples` messages in a row; a STATUSTEXT of severity CRITICAL or worse,
  optionally matching a regular expression; optionally, entering LAND or RTL.

A state fires once as it sets in and not again until it has cleared, so an operator's cancel
sticks while the autopilot stays in failsafe. Whether the vehicle may be taken over (armed, in
the air, high enough) is the daemon's call, and so is the COMMAND_ACK's result.

Pure: messages and times in, decisions out.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from enum import Enum

from pymavlink.dialects.v20 import all as mavlink

from riskland.config import TriggerConfig
from riskland.telemetry import FlightMode
from riskland.vehicle.dialect import RETURN_MODES, Autopilot, decode_mode
from riskland.vehicle.telemetry import UNKNOWN_MODE



class Action(str, Enum):
    FAILSAFE = "failsafe"
    CANCEL = "cancel"
    REFUSE = "refuse"  # a command from a sender that does not count: acknowledged DENIED, not acted on


@dataclass(frozen=True)
class Trigger:
    t: float
    action: Action
    kind: str  # "command", "heartbeat", "battery", "statustext", "mode"
    source: tuple[int, int]  # sender's (system id, component id)
    detail: str
    command: int | None = None  # the command to acknowledge; None for a passive trigger

    def describe(self) -> str:
        return f"{self.kind} from {self.source[0]}/{self.source[1]}: {self.detail}"


class _Debounced:
    """A condition that fires once after holding for `samples` messages in a row, and re-arms
    only once it has cleared."""

    def __init__(self, samples: int) -> None:
        self.samples = samples
        self.count = 0

    def update(self, active: bool) -> bool:
        self.count = self.count + 1 if active else 0
        return self.count == self.samples


class TriggerMonitor:
    def __init__(self, config: TriggerConfig, own_system_id: int, own_component_id: int, autopilot_system_id: int) -> None:
        self.config = config
        self.own = (own_system_id, own_component_id)
        self.autopilot_system_id = autopilot_system_id
        self.senders = frozenset({autopilot_system_id, *config.accept_system_ids})
        self._regex = re.compile(config.statustext_regex) if config.statustext_regex else None
        self._heartbeat = _Debounced(config.debounce_samples)
        self._battery = _Debounced(config.debounce_samples)
        self._mode = ""

    def feed(self, msg, t: float) -> Trigger | None:
        """The trigger this message makes, if any."""
        kind = msg.get_type()
        source = (msg.get_srcSystem(), msg.get_srcComponent())
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            return self._command(msg, t, source)
        if source != (self.autopilot_system_id, mavlink.MAV_COMP_ID_AUTOPILOT1):
            return None
        if kind == "HEARTBEAT":
            return self._on_heartbeat(msg, t, source)
        if kind == "BATTERY_STATUS":
            return self._on_battery(msg, t, source)
        if kind == "STATUSTEXT":
            return self._on_statustext(msg, t, source)
        return None

    def _command(self, msg, t: float, source: tuple[int, int]) -> Trigger | None:
        if (msg.target_system, msg.target_component) != self.own:
            return None
        c = self.config
        if msg.command not in (c.command, c.cancel_command):
            return None
        action = Action.FAILSAFE if msg.command == c.command else Action.CANCEL
        name = "trigger" if action is Action.FAILSAFE else "cancel"
        if source[0] not in self.senders:
            return Trigger(t, Action.REFUSE, "command", source, f"{name} command {msg.command} from system {source[0]}, which is not an accepted sender", msg.command)
        if c.signing_key and not msg.get_signed():
            return Trigger(t, Action.REFUSE, "command", source, f"{name} command {msg.command} is not signed with the configured key", msg.command)
        return Trigger(t, action, "command", source, f"{name} command {msg.command}", msg.command)

    def _on_heartbeat(self, msg, t: float, source: tuple[int, int]) -> Trigger | None:
        critical = msg.system_status in (mavlink.MAV_STATE_CRITICAL, mavlink.MAV_STATE_EMERGENCY)
        fired = self._heartbeat.update(critical) and self.config.heartbeat_critical
        autopilot = Autopilot.from_heartbeat(msg.autopilot)
        decoded = decode_mode(autopilot, msg.base_mode, msg.custom_mode) if autopilot else UNKNOWN_MODE
        mode = decoded.name
        entered, self._mode = mode != self._mode, mode
        if fired:
            state = "CRITICAL" if msg.system_status == mavlink.MAV_STATE_CRITICAL else "EMERGENCY"
            return Trigger(t, Action.FAILSAFE, "heartbeat", source, f"system_status {state} (mode {mode})")
        if self.config.land_or_rtl and entered and (mode in RETURN_MODES or decoded.flight_mode is FlightMode.LAND):
            return Trigger(t, Action.FAILSAFE, "mode", source, f"the autopilot entered {mode}")
        return None

    def _on_battery(self, msg, t: float, source: tuple[int, int]) -> Trigger | None:
        c = self.config
        state = getattr(msg, "charge_state", 0)
        critical = c.battery_critical and state in (mavlink.MAV_BATTERY_CHARGE_STATE_CRITICAL, mavlink.MAV_BATTERY_CHARGE_STATE_EMERGENCY)
        low = c.battery_remaining_pct > 0 and 0 <= msg.battery_remaining <= c.battery_remaining_pct
        if self._battery.update(critical or low):
            why = f"charge_state {'CRITICAL' if state == mavlink.MAV_BATTERY_CHARGE_STATE_CRITICAL else 'EMERGENCY'}" if critical else f"{msg.battery_remaining}% remaining"
            return Trigger(t, Action.FAILSAFE, "battery", source, why)
        return None

    def _on_statustext(self, msg, t: float, source: tuple[int, int]) -> Trigger | None:
        text = msg.text if isinstance(msg.text, str) else msg.text.decode("utf-8", "replace")
        if not self.config.statustext or msg.severity > mavlink.MAV_SEVERITY_CRITICAL:
            return None
        if self._regex is not None and not self._regex.search(text):
            return None
        return Trigger(t, Action.FAILSAFE, "statustext", source, f"severity {msg.severity}: {text!r}")
