"""The autopilot link's URL: what users write in [link] url, and what MAVSDK is told."""

from __future__ import annotations

import pytest

from riskland.errors import ConfigError
from riskland.vehicle.link import parse_link_url


@pytest.mark.parametrize(
    "url, mavsdk",
    [
        ("tcp://127.0.0.1:5762", "tcpout://127.0.0.1:5762"),  # ArduPilot SITL serves TCP
        ("udpin://127.0.0.1:14540", "udpin://127.0.0.1:14540"),  # PX4's onboard link sends here
        ("udpout://192.168.1.10:14550", "udpout://192.168.1.10:14550"),
        ("serial:///dev/ttyAMA0:921600", "serial:///dev/ttyAMA0:921600"),
        ("serial:///dev/serial/by-id/usb-CubePilot:115200", "serial:///dev/serial/by-id/usb-CubePilot:115200"),
        ("serial:///dev/ttyACM0", "serial:///dev/ttyACM0:57600"),
    ],
)
def test_each_kind_of_link_reaches_mavsdk_in_its_own_spelling(url: str, mavsdk: str) -> None:
    link = parse_link_url(url)
    assert link.mavsdk() == mavsdk
    assert parse_link_url(str(link)) == link


@pytest.mark.parametrize("url", ["", "tcp://127.0.0.1", "udp://:14540", "http://x:1", "tcp://host:99999", "serial://ttyS0:57600", "tcp://a b:1"])
def test_a_bad_url_names_the_key(url: str) -> None:
    with pytest.raises(ConfigError, match="^link.url: "):
        parse_link_url(url)
