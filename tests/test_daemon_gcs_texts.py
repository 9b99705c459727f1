"""The ground station's view from the daemon (`daemon/gcs_texts.py`): which texts go out on
the link, and the health that the companion's HEARTBEAT reports."""

from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace

from pymavlink.dialects.v20 import all as mavlink

from riskland.config import Config
from riskland.daemon.gcs_texts import GcsTexts, Health
from riskland.telemetry import Telemetry
from riskland.vehicle.statustext import CRITICAL, INFO, NOTICE, WARNING, GcsText
from fake_clock import Clock


class Link:
    def __init__(self) -> None:
        self.conn = object()
        self.sent: list[tuple[int, str]] = []

    def send_statustext(self, severity: int, text: str) -> None:
        self.sent.append((severity, text))


def texts(**gcs: object) -> tuple[GcsTexts, Link, Clock]:
    config, link, clock = Config(), Link(), Clock(100.0)
    return GcsTexts(replace(config, gcs=replace(config.gcs, **gcs)), link, clock), link, clock  # type: ignore[arg-type]


def test_texts_below_the_severity_floor_stay_home() -> None:
    part, link, _ = texts(min_severity="warning")
    assert not part.send(GcsText(INFO, "riskland: SEARCH 38m"))
    assert not part.send(GcsText(NOTICE, "riskland: STANDBY"))
    assert part.send(GcsText(WARNING, "riskland: TAKEOVER (command)")) and part.send(GcsText(CRITICAL, "riskland: ABORT"))
    assert link.sent == [(WARNING, "riskland: TAKEOVER (command)"), (CRITICAL, "riskland: ABORT")]


def test_statustext_off_sends_nothing() -> None:
    part, link, _ = texts(statustext=False)
    assert not part.send(GcsText(CRITICAL, "riskland: camera lost, cannot land")) and link.sent == []


def test_a_flood_of_one_refusal_sends_it_once() -> None:
    part, link, clock = texts()
    for _ in range(100):
        clock.t += 0.01
        part.send(GcsText(WARNING, "riskland: trigger refused: foreign sender"))
    assert link.sent == [(WARNING, "riskland: trigger refused: foreign sender")]


class Source:
    """An OpenCV-like camera: its newest frame's time, and whether it has ended."""

    def __init__(self, t: float | None) -> None:
        self.frame_t, self.ended = t, False

    def latest(self) -> SimpleNamespace | None:
        return None if self.frame_t is None else SimpleNamespace(t=self.frame_t)


class Tracker:
    def __init__(self, t: float | None) -> None:
        self.t = t

    def latest(self) -> Telemetry | None:
        return None if self.t is None else Telemetry(0.0, 0.0, -30.0, t=self.t)


def health(frame_t: float | None, telemetry_t: float | None = 100.0) -> tuple[Health, Source, Tracker, Link, Clock]:
    part, link, clock = texts()
    source, tracker = Source(frame_t), Tracker(telemetry_t)
    return Health(Config(), source, tracker, part, clock), source, tracker, link, clock  # type: ignore[arg-type]


def test_a_camera_that_stops_makes_the_heartbeat_critical_and_says_so_once() -> None:
    h, source, _, link, clock = health(frame_t=99.9)
    h.check()
    assert h.system_status(busy=False) == mavlink.MAV_STATE_STANDBY and link.sent == []
    clock.t = 101.5  # 1.6 s without a frame, over lander.frame_timeout_s
    h.check()
    h.check()
    assert h.system_status(busy=False) == mavlink.MAV_STATE_CRITICAL
    assert link.sent == [(CRITICAL, "riskland: camera lost, cannot land")]
    assert h.system_status(busy=True) == mavlink.MAV_STATE_ACTIVE  # in control, the lander's own timeout acts
    source.frame_t = 101.4
    h.check()
    assert h.system_status(busy=False) == mavlink.MAV_STATE_STANDBY and link.sent[-1] == (NOTICE, "riskland: camera back")


def test_a_camera_that_never_gave_a_frame_or_has_ended_cannot_land() -> None:
    h, source, *_ = health(frame_t=None)
    h.check()
    assert not h.camera_ok
    h, source, *_ = health(frame_t=100.0)
    source.ended = True
    h.check()
    assert not h.camera_ok


def test_telemetry_that_stops_is_told_and_its_return_too() -> None:
    h, _, tracker, link, clock = health(frame_t=None, telemetry_t=100.0)
    h.check()
    link.sent.clear()
    clock.t, tracker.t = 105.0, 100.0
    h.check()
    tracker.t = 104.9
    h.check()
    assert link.sent == [(WARNING, "riskland: telemetry lost"), (NOTICE, "riskland: telemetry back")]
