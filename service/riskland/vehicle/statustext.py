"""What riskland tells the ground station, as STATUSTEXT from its own component: each state
change with its reason, progress while it searches and descends, refused triggers, a lost camera
or telemetry, and the landing's outcome. Each text fits the 50 characters of one STATUSTEXT and
starts with `riskland: ` and the state in capitals, as the journal's status lines name it.

Severity follows MAVLink's meaning, because QGroundControl speaks WARNING and worse aloud: a
takeover, a hand-back or a refusal is WARNING, an abort CRITICAL, progress INFO, STANDBY and a
landing NOTICE. `TextLimit` keeps a failure from flooding the link.

Pure: decisions, telemetry and times in, texts out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import all as mavlink

from riskland.config import GcsConfig
from riskland.control.lander import TERMINAL, Command, Event, LanderDecision, State
from riskland.telemetry import Telemetry

TEXT_CHARS = 50  # STATUSTEXT.text: char[50]
PREFIX = "riskland: "
SEVERITY = {name: getattr(mavlink, f"MAV_SEVERITY_{name.upper()}") for name in ("emergency", "alert", "critical", "error", "warning", "notice", "info", "debug")}
WARNING, CRITICAL, NOTICE, INFO = (SEVERITY[n] for n in ("warning", "critical", "notice", "info"))
_BURST = 8  # texts that may go at once: a whole landing's state changes never wait


@dataclass(frozen=True)
class GcsText:
    severity: int  # MAV_SEVERITY: 0 emergency … 7 debug
    text: str


def fit(text: str) -> str:
    """The text as one STATUSTEXT carries it: ASCII (a ground station may not show the rest)
    and at most 50 characters, cut with a '~' where it was longer."""
    text = text.encode("ascii", "replace").decode("ascii")
    return text if len(text) <= TEXT_CHARS else text[: TEXT_CHARS - 1] + "~"


def say(severity: int, text: str) -> GcsText:
    return GcsText(severity, fit(PREFIX + text))


class TextLimit:
    """A token bucket (`rate_hz` texts per second over time, a burst of 8), that also holds
    back a text the same as one sent within `repeat_s`: a flood of one refusal sends one text."""

    def __init__(self, rate_hz: float, repeat_s: float = 10.0) -> None:
        self.rate_hz, self.repeat_s = rate_hz, repeat_s
        self.tokens = float(_BURST)
        self._t = -math.inf
        self._sent: dict[str, float] = {}
        self.held_back = 0

    def allow(self, text: str, now: float) -> bool:
        self.tokens = min(float(_BURST), self.tokens + (now - self._t) * self.rate_hz) if math.isfinite(self._t) else self.tokens
        self._t = now
        if now - self._sent.get(text, -math.inf) < self.repeat_s or self.tokens < 1.0:
            self.held_back += 1
            return False
        self.tokens -= 1.0
        self._sent = {t: when for t, when in self._sent.items() if now - when < self.repeat_s}
        self._sent[text] = now
        return True


_REASONS = {  # an event as the operator reads it
    Event.FAILSAFE: "failsafe",
    Event.CANCEL: "operator cancel",
    Event.TELEMETRY_LOST: "telemetry lost",
    Event.POSITION_LOST: "position lost",
    Event.PILOT_TAKEOVER: "pilot took over",
    Event.FRAME_TIMEOUT: "camera lost",
    Event.TAKEOVER_TIMEOUT: "mode not taken",
    Event.SPOT_LOST: "spot lost",
}


_AFTER = {Command.LAND: " -> land", Command.HOLD: " -> hold"}  # the autopilot's mode it hands back to


class Narrator:
    """Texts from the lander's decisions, one emergency after another."""

    def __init__(self, config: GcsConfig) -> None:
        self.config = config
        self._last_state = State.STANDBY
        self._t_trigger: float | None = None
        self._t_progress = -math.inf
        self._spot_risk: float | None = None
        self._kind = ""

    def trigger(self, kind: str) -> None:
        """The trigger that the next takeover answers (command, battery, heartbeat…)."""
        self._kind = kind

    def decision(self, decision: LanderDecision, telemetry: Telemetry | None) -> list[GcsText]:
        state, texts = decision.state, []
        if decision.frame is not None and decision.frame.spot is not None:
            self._spot_risk = decision.frame.spot.risk
        if state is not self._last_state:
            texts.append(self._change(decision, telemetry))
            self._last_state = state
            self._t_progress = decision.t
        elif state in (State.SEARCH, State.DESCEND) and self.config.progress_period_s > 0 and decision.t - self._t_progress >= self.config.progress_period_s:
            texts.append(say(INFO, f"{state.value} {self._where(decision, telemetry)}"))
            self._t_progress = decision.t
        if state in TERMINAL:  # the daemon starts a new lander: the next emergency starts clean
            self._last_state, self._t_trigger, self._spot_risk, self._kind = State.STANDBY, None, None, ""
        return texts

    def _change(self, decision: LanderDecision, telemetry: Telemetry | None) -> GcsText:
        state, event = decision.state, decision.event
        why = _REASONS.get(event, event.value.replace("_", " ")) if event is not None else ""
        if state is State.TAKEOVER:
            self._t_trigger = decision.t
            return say(WARNING, f"TAKEOVER ({self._kind or why})")
        if state is State.HANDBACK:
            return say(WARNING, f"HANDBACK {why or decision.reason}{_AFTER.get(decision.command, '')}")
        if state is State.ABORT:
            return say(CRITICAL, f"ABORT {why or decision.reason}{_AFTER.get(decision.command, '')}")
        if state is State.LANDED:
            after = f" {decision.t - self._t_trigger:.0f}s after trigger" if self._t_trigger is not None else ""
            return say(NOTICE, f"LANDED{after}")
        if state is State.TOUCHDOWN:
            return say(INFO, f"TOUCHDOWN {self._altitude(telemetry)}")
        return say(INFO, f"{state.value} {self._where(decision, telemetry)}")

    @staticmethod
    def _altitude(telemetry: Telemetry | None) -> str:
        return f"{telemetry.altitude_m:.0f}m" if telemetry is not None else "alt ?"

    def _where(self, decision: LanderDecision, telemetry: Telemetry | None) -> str:
        """`38m spot 12m risk 0`: the altitude, the distance to the chosen spot and its risk."""
        where = self._altitude(telemetry)
        if decision.target_ne is not None and telemetry is not None:
            where += f" spot {math.hypot(decision.target_ne[0] - telemetry.north_m, decision.target_ne[1] - telemetry.east_m):.0f}m"
            if self._spot_risk is not None:
                where += f" risk {self._spot_risk:.0f}"
        elif decision.target_ne is None:
            where += " no spot yet"
        return where


def standby(autopilot: str) -> GcsText:
    return say(NOTICE, f"STANDBY, watching {autopilot}" if autopilot else "STANDBY")


def refused(why: str) -> GcsText:
    """A trigger that was not taken, with the reason the journal gives, shortened."""
    return say(WARNING, f"trigger refused: {_short_refusal(why)}")


def _short_refusal(why: str) -> str:
    for words, short in (("not armed", "not armed"), ("on the ground", "on the ground"), ("below the", "too low"), ("s old", "stale telemetry"),
                         ("not an accepted sender", "foreign sender"), ("not signed", "not signed"), ("no HEARTBEAT", "no autopilot yet"), ("no position", "no position yet"),
                         ("lost its position", "position lost"), ("let go of this flight", "let go until landed")):
        if words in why:
            return short
    return why


def camera(lost: bool) -> GcsText:
    return say(CRITICAL, "camera lost, cannot land") if lost else say(NOTICE, "camera back")


def vision(corners: int) -> GcsText:
    """The position is lost and the landing goes on by visual odometry: how many ground corners agree."""
    return say(CRITICAL, f"position lost, landing on vision ({corners} corners)")


def telemetry(lost: bool) -> GcsText:
    return say(WARNING, "telemetry lost") if lost else say(NOTICE, "telemetry back")


def shutdown_handback(why: str, command: Command) -> GcsText:
    """A hand-back outside the lander's decisions: at a stop, or from the watchdog."""
    return say(CRITICAL, f"HANDBACK {why}{_AFTER.get(command, '')}")
