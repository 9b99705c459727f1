"""The hand-back (`daemon/handback.py`): what a shutdown and a stalled control loop leave the
autopilot with, and what the landing record says of it.

Pinned because this is the last thing riskland does with the vehicle: in control, a stop must
command `lander.abort_mode` (and not hang on an autopilot that does not answer), and the record
must say HANDBACK and why; outside control it must command nothing, yet still close an open
emergency's record so it is not lost."""

from __future__ import annotations

import asyncio
from dataclasses import replace

import pytest

from riskland.config import Config
from riskland.control.lander import CONTROLLING, Command, State
from riskland.daemon import handback
from riskland.daemon.handback import HandBack


class Commander:
    def __init__(self, error: str | None = None, answers: bool = True) -> None:
        self.error, self.answers = error, answers
        self.executed: list[Command] = []
        self.blocking: list[Command] = []

    async def execute(self, command: Command) -> str | None:
        self.executed.append(command)
        if not self.answers:
            await asyncio.Event().wait()
        return self.error

    def hand_back_blocking(self, command: Command) -> str | None:
        self.blocking.append(command)
        return self.error


class Recorder:
    def __init__(self, episode: object | None = None) -> None:
        self.episode = episode
        self.events: list[tuple[str, dict[str, object]]] = []
        self.notes: list[str] = []
        self.finished: list[dict[str, object]] = []

    def event(self, what: str, **fields: object) -> None:
        self.events.append((what, fields))

    def note(self, text: str, warn: bool = False) -> None:
        self.notes.append(text)

    def finish(self, final_state: str | None = None, reason: str = "") -> None:
        self.finished.append({"final_state": final_state, "reason": reason})
        self.episode = None


def hand_back(abort_mode: str = "land", commander: Commander | None = None, episode: object | None = None) -> tuple[HandBack, Commander, Recorder]:
    config = Config()
    recorder, commander = Recorder(episode), commander or Commander()
    part = HandBack(replace(config, lander=replace(config.lander, abort_mode=abort_mode)), recorder)  # type: ignore[arg-type]
    part.commander = commander  # type: ignore[assignment]
    return part, commander, recorder


@pytest.mark.parametrize("state", sorted(CONTROLLING))
@pytest.mark.parametrize(("abort_mode", "command"), [("land", Command.LAND), ("hold", Command.HOLD)])
async def test_a_stop_in_control_commands_the_abort_mode_and_records_a_handback(state: State, abort_mode: str, command: Command) -> None:
    part, commander, recorder = hand_back(abort_mode, episode=object())
    await part.at_shutdown(state, "SIGTERM")
    assert commander.executed == [command]
    assert recorder.events == [("handback", {"state": state.value, "command": command.value, "why": "SIGTERM", "error": None})]
    assert recorder.finished == [{"final_state": "HANDBACK", "reason": "SIGTERM"}]
    assert any(command.value in note and "SIGTERM" in note for note in recorder.notes)


async def test_a_stop_with_no_reason_is_called_stop_and_the_autopilots_refusal_is_recorded() -> None:
    part, _, recorder = hand_back(commander=Commander(error="DENIED"), episode=object())
    await part.at_shutdown(State.SEARCH, "")
    assert recorder.events[0][1]["why"] == "stop" and recorder.events[0][1]["error"] == "DENIED"
    assert recorder.finished == [{"final_state": "HANDBACK", "reason": "stop"}]


async def test_an_autopilot_that_does_not_answer_does_not_hold_up_the_stop(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(handback, "_ANSWER_S", 0.05)
    part, commander, recorder = hand_back(commander=Commander(answers=False), episode=object())
    await asyncio.wait_for(part.at_shutdown(State.DESCEND, "SIGINT"), 5.0)
    assert commander.executed == [Command.LAND]
    assert recorder.events[0][0] == "handback" and recorder.events[0][1]["error"] == "no answer within 0.05 s"
    assert recorder.finished == [{"final_state": "HANDBACK", "reason": "SIGINT"}]


async def test_a_stop_in_standby_without_an_emergency_commands_and_finishes_nothing() -> None:
    part, commander, recorder = hand_back()
    await part.at_shutdown(State.STANDBY, "SIGTERM")
    assert commander.executed == [] and recorder.events == [] and recorder.finished == [] and recorder.notes == []


@pytest.mark.parametrize("state", [State.TOUCHDOWN, State.STANDBY])
async def test_a_stop_outside_control_closes_the_open_emergency_as_it_stands(state: State) -> None:
    # TOUCHDOWN: the autopilot's own land mode already flies the vehicle, so nothing is commanded.
    part, commander, recorder = hand_back(episode=object())
    await part.at_shutdown(state, "SIGTERM")
    assert commander.executed == [] and recorder.events == []
    assert recorder.notes == [f"service stopped (SIGTERM) in {state.value}"]
    assert recorder.finished == [{"final_state": state.value, "reason": "SIGTERM"}]


@pytest.mark.parametrize(("error", "suffix"), [(None, ""), ("no answer", " (no answer)")])
def test_a_stall_hands_back_the_abort_mode_from_the_watchdogs_thread(error: str | None, suffix: str) -> None:
    part, commander, recorder = hand_back("hold", commander=Commander(error=error), episode=object())
    part.on_stall(0.734)
    assert commander.blocking == [Command.HOLD] and commander.executed == []
    assert recorder.notes == [f"watchdog: control loop silent 0.73 s, handed back to hold{suffix}"]
    assert recorder.finished == []  # the control task still owns the episode and closes it
