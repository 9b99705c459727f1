"""Real MAVLink messages for unit tests: packed by one pymavlink endpoint and decoded by
another, so each carries its sender's system and component id as if it came off a link."""

from __future__ import annotations

from pymavlink.dialects.v20 import all as mavlink


class Sender:
    def __init__(self, system: int = 1, component: int = 1, signing_key: bytes | None = None) -> None:
        self.mav = mavlink.MAVLink(None, srcSystem=system, srcComponent=component)
        if signing_key is not None:
            self.mav.signing.secret_key = signing_key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.link_id = 1
        self._receiver = mavlink.MAVLink(None)
        # The receiver checks signatures when it has a key; unsigned messages still parse.
        self._receiver.signing.secret_key = signing_key
        self._receiver.signing.allow_unsigned_callback = lambda mav, msg_id: True

    def __call__(self, name: str, **fields: object):
        """The message `name` (e.g. "heartbeat") with these fields, as received."""
        msg = getattr(self.mav, f"{name}_encode")(**fields)
        return self._receiver.decode(bytearray(msg.pack(self.mav)))

    def verify_with(self, key: bytes | None) -> "Sender":
        """The same sender, its messages checked against another key on receipt."""
        self._receiver.signing.secret_key = key
        return self


AUTOPILOT_PX4, AUTOPILOT_ARDUPILOT = 12, 3


def heartbeat(send: Sender, *, autopilot: int = AUTOPILOT_PX4, custom_mode: int = 0x03040000, armed: bool = True, system_status: int = 4):
    return send("heartbeat", type=2, autopilot=autopilot, base_mode=1 | (128 if armed else 0), custom_mode=custom_mode, system_status=system_status, mavlink_version=3)


def command(send: Sender, cmd: int, target: tuple[int, int] = (1, 191), confirmation: int = 0):
    return send("command_long", target_system=target[0], target_component=target[1], command=cmd, confirmation=confirmation,
                param1=0, param2=0, param3=0, param4=0, param5=0, param6=0, param7=0)
