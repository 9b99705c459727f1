"""`riskland trigger` against a stand-in companion on loopback UDP."""

from __future__ import annotations

import threading

import pytest
from riskland.cli import main
from riskland.bench.e2e import free_udp_port
from riskland.vehicle.link import open_mavlink



@pytest.fixture
def companion():
    """Answers 31010 ACCEPTED and anything else DENIED; records what it got."""
    port = free_udp_port()
    conn = open_mavlink(f"udpout:127.0.0.1:{port}", source_system=1, source_component=191)
    got: list[tuple[int, int, int]] = []
    stop = threading.Event()

    def serve() -> None:
        while not stop.is_set():
            conn.mav.heartbeat_send(18, 8, 0, 0, 3)
            msg = conn.recv_match(type="COMMAND_LONG", blocking=True, timeout=0.1)
            if msg is not None:
                got.append((msg.command, msg.get_srcSystem(), msg.confirmation))
                conn.mav.command_ack_send(msg.command, 0 if msg.command == 31010 else 2, 0, 0, msg.get_srcSystem(), msg.get_srcComponent())

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    yield port, got
    stop.set()
    thread.join(timeout=2)
    conn.close()


def test_the_trigger_is_sent_as_the_ground_station_and_its_answer_printed(companion, capsys) -> None:
    port, got = companion
    assert main(["trigger", "--url", f"udpin://127.0.0.1:{port}"]) == 0
    assert got == [(31010, 255, 0)]
    assert "command 31010 to 1/191: ACCEPTED" in capsys.readouterr().out


def test_a_refusal_is_a_failing_exit(companion, capsys) -> None:
    port, got = companion
    assert main(["trigger", "--url", f"udpin://127.0.0.1:{port}", "--cancel", "--system", "77"]) == 1
    assert got == [(31011, 77, 0)] and "DENIED" in capsys.readouterr().out


def test_no_companion_is_a_clear_error(capsys) -> None:
    assert main(["trigger", "--url", f"udpin://127.0.0.1:{free_udp_port()}", "--timeout", "0.3"]) == 2
    assert "no HEARTBEAT within 0.3 s" in capsys.readouterr().err


def test_a_bad_target_names_the_flag(capsys) -> None:
    assert main(["trigger", "--target", "191"]) == 2
    assert "--target" in capsys.readouterr().err
