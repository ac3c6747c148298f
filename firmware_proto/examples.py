"""One representative Message per catalogue type (golden vectors, spec, link budget).

Values are typical, and sized toward the worst case where a field's size varies
(counters in StateReport near their 32-bit limit), so the link budget computed
from them is conservative.
"""

from __future__ import annotations

import math

from firmware_proto import messages as m
from firmware_proto.addresses import BROADCAST, HOST, LOCAL, Port, tile_address
from firmware_proto.enums import ConfigKey, MotorFaultKind, NackCode, TileMode
from firmware_proto.header import Flags

__all__ = ["examples"]

_T12 = tile_address(1, 2)
_T00 = tile_address(0, 0)
_REQ = Flags.ACK_REQUESTED
_RSP = Flags.RESPONSE
_BIG = 0xFFFFFFF0
#: Enumeration epoch of the Enumerate and Assign examples.
_EPOCH = 0x5EED0001


#: Joint angles of the examples, legs 1..3, rad.
_THETA = (0.6982, 0.5, 1.2)
#: One message per type id, in type-id order (messages are frozen: shared safely).
_EXAMPLES: tuple[m.Message, ...] = (
    m.Message(m.Enumerate(0, 0, 0, 4, 4, _EPOCH), seq=1, src=HOST, dst=LOCAL, flags=_REQ),
    m.Message(
        m.Assign(Port.E, 1, _T00, 4, 4, 1, _EPOCH),
        seq=2,
        src=_T00,
        dst=LOCAL,
        flags=_REQ,
        hop_limit=1,
    ),
    m.Message(m.GetNeighbours(), seq=3, src=HOST, dst=_T12, flags=_REQ),
    m.Message(
        m.NeighbourReport(
            1, (True, True, False, True), (0x0002, 0x0103, 0xFFFE, 0x0101), (2, 3, 255, 1)
        ),
        seq=3,
        src=_T12,
        dst=HOST,
        flags=_RSP,
    ),
    m.Message(m.Ping(0xC0FFEE), seq=4, src=HOST, dst=_T12, flags=_REQ),
    m.Message(m.Pong(0xC0FFEE, 3), seq=4, src=_T12, dst=HOST, flags=_RSP),
    m.Message(m.GetInfo(), seq=5, src=HOST, dst=_T12, flags=_REQ),
    m.Message(
        m.Info("tilenet-agent 0.1.0", 1, 0x12345678, bytes.fromhex("0123456789abcdef"), 0x1F),
        seq=5,
        src=_T12,
        dst=HOST,
        flags=_RSP,
    ),
    m.Message(m.LinkState((True, True, False, True)), seq=24, src=_T12, dst=LOCAL, hop_limit=0),
    m.Message(m.Identify(30.0), seq=25, src=HOST, dst=_T12, flags=_REQ),
    m.Message(
        m.SetPose(math.pi / 2, math.pi / 12, 90.0, True), seq=6, src=HOST, dst=_T12, flags=_REQ
    ),
    m.Message(
        m.PoseTaken(math.pi / 2, 0.2617, 90.0, False, 3), seq=6, src=_T12, dst=HOST, flags=_RSP
    ),
    m.Message(m.SetJointAngles(_THETA), seq=7, src=HOST, dst=_T12, flags=_REQ),
    m.Message(m.Hold(), seq=8, src=HOST, dst=_T12, flags=_REQ),
    m.Message(m.Vibrate(10.0, 10.0), seq=9, src=HOST, dst=_T12, flags=_REQ),
    m.Message(m.StagePose(0.0, 0.0, 90.0, False, 42), seq=10, src=HOST, dst=_T12, flags=_REQ),
    m.Message(m.Commit(42, 25_000), seq=11, src=HOST, dst=BROADCAST),
    m.Message(m.Stop(), seq=12, src=HOST, dst=_T12, flags=_REQ),
    m.Message(m.EmergencyStop(), seq=13, src=HOST, dst=BROADCAST),
    m.Message(m.Resume(), seq=14, src=HOST, dst=_T12, flags=_REQ),
    m.Message(m.Heartbeat(), seq=15, src=HOST, dst=BROADCAST),
    m.Message(m.GetState(), seq=16, src=HOST, dst=_T12, flags=_REQ),
    m.Message(m.StreamState(50.0), seq=17, src=HOST, dst=_T12, flags=_REQ),
    m.Message(
        m.StateReport(
            -2.5,
            0.2617,
            90.0,
            _THETA,
            (0.6981, 0.5002, 1.1999),
            True,
            TileMode.MOVING,
            0x0041,
            (_BIG,) * 8,
            _BIG,
            _BIG,
        ),
        seq=17,
        src=_T12,
        dst=HOST,
        flags=_RSP,
    ),
    m.Message(
        m.NeighbourPose(0.0, 0.0, 90.0, math.pi, 0.2617, 100.0),
        seq=18,
        src=_T12,
        dst=LOCAL,
        hop_limit=1,
    ),
    m.Message(
        m.SetCalibration((8192, 100, 16383), (False, True, False)),
        seq=19,
        src=HOST,
        dst=_T12,
        flags=_REQ,
    ),
    m.Message(m.GetCalibration(), seq=20, src=HOST, dst=_T12, flags=_REQ),
    m.Message(
        m.Calibration((8192, 100, 16383), (False, True, False), True),
        seq=20,
        src=_T12,
        dst=HOST,
        flags=_RSP,
    ),
    m.Message(m.GetConfig(ConfigKey.STRAIN_MARGIN), seq=21, src=HOST, dst=_T12, flags=_REQ),
    m.Message(m.SetConfig(ConfigKey.VEL_MAX, 6.98), seq=22, src=HOST, dst=_T12, flags=_REQ),
    m.Message(m.ConfigValue(ConfigKey.VEL_MAX, 6.98), seq=22, src=_T12, dst=HOST, flags=_RSP),
    m.Message(m.Ack(0x12, 3), seq=7, src=_T12, dst=HOST, flags=_RSP),
    m.Message(m.Nack(0x10, NackCode.UNREACHABLE_POSE, 3, 0), seq=6, src=_T12, dst=HOST, flags=_RSP),
    m.Message(m.LinkDisable(int(Port.E), True), seq=23, src=HOST, dst=_T12, flags=_REQ),
    m.Message(m.InjectMotorFault(2, MotorFaultKind.STALL), seq=24, src=HOST, dst=_T12, flags=_REQ),
)


def examples() -> list[m.Message]:
    """A fresh list of example messages, one per type id, in type-id order."""
    return list(_EXAMPLES)
