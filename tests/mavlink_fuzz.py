"""Hypothesis strategies for what a noisy link carries: random bytes, MAVLink frames cut short,
and well-formed MAVLink messages with any field values, from any sender but the autopilot."""

from __future__ import annotations

import struct

from hypothesis import strategies as st
from pymavlink.dialects.v20 import all as mavlink

# What the companion reads and acts on, and a few it merely passes through.
FUZZED = ("HEARTBEAT", "ATTITUDE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "EXTENDED_SYS_STATE", "HOME_POSITION",
          "BATTERY_STATUS", "SYS_STATUS", "STATUSTEXT", "COMMAND_LONG", "COMMAND_INT", "COMMAND_ACK", "CURRENT_MODE",
          "SET_ATTITUDE_TARGET", "PARAM_VALUE", "TIMESYNC")
TRIGGERS = (31010, 31011)  # the fuzz must not send the very commands that start and end a landing

_INTS = {"int8_t": (-(2**7), 2**7 - 1), "uint8_t": (0, 2**8 - 1), "int16_t": (-(2**15), 2**15 - 1), "uint16_t": (0, 2**16 - 1),
         "int32_t": (-(2**31), 2**31 - 1), "uint32_t": (0, 2**32 - 1), "int64_t": (-(2**63), 2**63 - 1), "uint64_t": (0, 2**64 - 1)}


def _value(kind: str) -> st.SearchStrategy:
    if kind in _INTS:
        return st.integers(*_INTS[kind])
    if kind == "float":  # NaN, inf and what float32 cannot hold, rounded the way the wire does
        return st.floats(width=32, allow_nan=True, allow_infinity=True)
    if kind == "double":
        return st.floats(allow_nan=True, allow_infinity=True)
    raise ValueError(kind)


def _field(kind: str, length: int) -> st.SearchStrategy:
    if kind == "char":
        return st.binary(max_size=length)
    return st.lists(_value(kind), min_size=length, max_size=length) if length else _value(kind)


@st.composite
def message(draw: st.DrawFn) -> bytes:
    """One well-formed MAVLink 2 frame of a fuzzed type, with fuzzed fields and sender."""
    name = draw(st.sampled_from(FUZZED))
    cls = getattr(mavlink, f"MAVLink_{name.lower()}_message")
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths))  # array lengths come in wire order
    fields = {f: draw(_field(kind, lengths[f])) for f, kind in zip(cls.fieldnames, cls.fieldtypes)}
    if name in ("COMMAND_LONG", "COMMAND_INT") and fields["command"] in TRIGGERS:
        fields["command"] = 0
    system, component = draw(st.tuples(st.integers(0, 255), st.integers(0, 255)).filter(lambda s: s != (1, 1)))  # not the autopilot: spoofing it is what signing is for
    sender = mavlink.MAVLink(None, srcSystem=system, srcComponent=component)
    sender.seq = draw(st.integers(0, 255))
    try:
        return bytes(cls(**fields).pack(sender))
    except (struct.error, OverflowError):  # a float64 outside float32's range does not pack
        return bytes(cls(**{**fields, **{f: 0.0 for f, k in zip(cls.fieldnames, cls.fieldtypes) if k == "float"}}).pack(sender))


def datagram() -> st.SearchStrategy[bytes]:
    """Random bytes, a MAVLink frame cut short, or a whole fuzzed message."""
    truncated = st.tuples(message(), st.floats(0.0, 0.95)).map(lambda m: m[0][: int(len(m[0]) * m[1])])
    return st.one_of(st.binary(min_size=0, max_size=300), truncated, message(), message())
