"""What riskland tells the ground station (`vehicle/statustext.py`): the texts of a whole
emulated landing in order, their severities, their length, and the rate limit."""

from __future__ import annotations

from dataclasses import replace

from hypothesis import given, settings
from hypothesis import strategies as st

from riskland.config import Config, GcsConfig
from riskland.control.lander import Command, Event, LanderDecision, State
from riskland.emulation.label_segmenter import LabelSegmenter
from riskland.emulation.loop import FlightStep, fly_landing
from riskland.emulation.synthetic import generate_scene
from riskland.geometry import Pose
from riskland.telemetry import Telemetry
from riskland.vehicle import statustext
from riskland.vehicle.statustext import CRITICAL, INFO, NOTICE, TEXT_CHARS, WARNING, GcsText, Narrator, TextLimit, fit


def narrate_landing(gcs: GcsConfig) -> tuple[list[tuple[float, GcsText]], list[FlightStep]]:
    """An oracle landing over the built-in scene from 40 m, every step's decision narrated."""
    narrator, texts, steps = Narrator(gcs), [], []
    narrator.trigger("command")

    def observe(step: FlightStep) -> None:
        steps.append(step)
        telemetry = Telemetry(step.pose.north_m, step.pose.east_m, -step.pose.altitude_m, t=step.t)
        texts.extend((step.t, text) for text in narrator.decision(step.decision, telemetry))

    fly_landing(generate_scene(0).static(), Pose.at(0.0, 0.0, 40.0), Config(), LabelSegmenter(), observer=observe)
    return texts, steps


def test_a_landing_is_told_state_by_state_with_progress_between() -> None:
    texts, steps = narrate_landing(GcsConfig(progress_period_s=5.0))
    changes = [t.text.split()[1] for _, t in texts if t.severity != INFO or t.text.split()[1] in ("SEARCH", "DESCEND", "TOUCHDOWN")]
    states = [s.decision.state.value for s in steps]
    seen_states = [s for i, s in enumerate(states) if s != "STANDBY" and (i == 0 or s != states[i - 1])]
    assert [c for i, c in enumerate(changes) if i == 0 or c != changes[i - 1]] == seen_states  # each change, in order
    assert texts[0][1] == GcsText(WARNING, "riskland: TAKEOVER (command)")
    assert all(t.text.startswith("riskland: ") and len(t.text) <= TEXT_CHARS for _, t in texts)
    progress = [(when, t) for when, t in texts if t.severity == INFO]
    assert any("spot" in t.text and "risk" in t.text for _, t in progress), [t.text for _, t in texts]
    # progress comes once per period within a state, never faster
    for state in ("SEARCH", "DESCEND"):
        times = [when for when, t in progress if t.text.split()[1] == state]
        assert all(b - a >= 5.0 - 1e-9 for a, b in zip(times, times[1:])), (state, times)
    duration = steps[-1].t
    assert len(progress) <= duration / 5.0 + 4


def test_progress_off_leaves_only_the_state_changes() -> None:
    texts, steps = narrate_landing(GcsConfig(progress_period_s=0.0))
    states = [State.STANDBY] + [s.decision.state for s in steps]
    assert len(texts) == sum(1 for a, b in zip(states, states[1:]) if a is not b) >= 4


def decision(state: State, event: Event | None, command: Command = Command.NONE, t: float = 10.0) -> LanderDecision:
    return LanderDecision(t, state, event, command, None, None, None, None)


def test_a_hand_back_and_an_abort_say_why_and_what_the_autopilot_does() -> None:
    n = Narrator(GcsConfig())
    n.decision(decision(State.TAKEOVER, Event.FAILSAFE, t=0.0), None)
    [cancel] = n.decision(decision(State.HANDBACK, Event.CANCEL, Command.HOLD), None)
    assert cancel == GcsText(WARNING, "riskland: HANDBACK operator cancel -> hold")
    n.decision(decision(State.TAKEOVER, Event.FAILSAFE, t=20.0), None)
    [abort] = n.decision(decision(State.ABORT, Event.FRAME_TIMEOUT, Command.LAND, t=22.0), None)
    assert abort == GcsText(CRITICAL, "riskland: ABORT camera lost -> land")
    n.decision(decision(State.TAKEOVER, Event.FAILSAFE, t=30.0), None)
    [landed] = n.decision(decision(State.LANDED, Event.TOUCHED_DOWN, t=53.4), None)
    assert landed == GcsText(NOTICE, "riskland: LANDED 23s after trigger")


def test_the_trigger_kind_is_forgotten_after_each_emergency() -> None:
    n = Narrator(GcsConfig())
    n.trigger("battery")
    assert n.decision(decision(State.TAKEOVER, Event.FAILSAFE), None)[0].text == "riskland: TAKEOVER (battery)"
    n.decision(decision(State.HANDBACK, Event.PILOT_TAKEOVER, Command.RELEASE), None)
    assert n.decision(decision(State.TAKEOVER, Event.FAILSAFE), None)[0].text == "riskland: TAKEOVER (failsafe)"


def test_refusals_name_the_reason_shortly() -> None:
    assert statustext.refused("the vehicle is 3.2 m up, below the 5 m minimum") == GcsText(WARNING, "riskland: trigger refused: too low")
    assert statustext.refused("the vehicle is not armed").text == "riskland: trigger refused: not armed"
    assert statustext.refused("the autopilot's position and attitude are 3.1 s old").text.endswith("stale telemetry")
    assert statustext.refused("trigger command 31010 from system 77, which is not an accepted sender").text.endswith("foreign sender")
    assert statustext.camera(lost=True) == GcsText(CRITICAL, "riskland: camera lost, cannot land")


@given(st.text(max_size=200))
def test_every_text_fits_one_statustext_in_ascii(text: str) -> None:
    fitted = fit(text)
    assert len(fitted) <= TEXT_CHARS and fitted.isascii()
    if len(text) <= TEXT_CHARS and text.isascii():
        assert fitted == text


@settings(max_examples=200)
@given(st.lists(st.tuples(st.floats(0.0, 2.0), st.sampled_from(["a", "b", "c", "d", "e", "f", "g", "h", "i", "j"])), max_size=200),
       st.floats(0.2, 5.0))
def test_the_limit_holds_a_flood_to_its_rate_and_a_repeat_to_once(gaps: list[tuple[float, str]], rate: float) -> None:
    limit, now, sent = TextLimit(rate, repeat_s=10.0), 0.0, []
    for gap, text in gaps:
        now += gap
        if limit.allow(text, now):
            sent.append((now, text))
    assert len(sent) <= 8 + rate * now + 1e-9  # the burst, then the rate
    for i, (t, text) in enumerate(sent):
        assert all(t - t0 >= 10.0 for t0, other in sent[:i] if other == text)  # the same text at most once per 10 s
    assert limit.held_back == len(gaps) - len(sent)


def test_a_whole_landing_passes_the_default_limit() -> None:
    texts, _ = narrate_landing(replace(GcsConfig(), progress_period_s=5.0))
    limit = TextLimit(GcsConfig().max_texts_per_s)
    assert all(limit.allow(t.text, when) for when, t in texts)
