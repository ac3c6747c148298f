"""One representative Message per catalogue type (golden vectors, spec, link budget).

Values are typical, and sized toward the worst case where a field's size varies
(counters in StateReport near their 32-bit limit), so the link budget computed
from them is conservative.
"""

from __future__ import annotations

import math

from firmware_proto.addresses import BROADCAST, HOST, LOCAL, Port, tile_address
from firmware_proto.enums import ConfigKey, NackCode, TileMode
from firmware_proto.header import Flags
from firmware_proto.messages import (
    Ack,
    Assign,
    Calibration,
    Commit,
    ConfigValue,
    EmergencyStop,
    Enumerate,
    GetCalibration,
    GetConfig,
    GetInfo,
    GetNeighbours,
    GetState,
    Heartbeat,
    Hold,
    Info,
    LinkDisable,
    LinkState,
    Message,
    Nack,
    NeighbourPose,
    NeighbourReport,
    Ping,
    Pong,
    PoseTaken,
    Resume,
    SetCalibration,
    SetConfig,
    SetJointAngles,
    SetPose,
    StagePose,
    StateReport,
    Stop,
    StreamState,
    Vibrate,
)

__all__ = ["examples"]

_T12 = tile_address(1, 2)
_T00 = tile_address(0, 0)
_REQ = Flags.ACK_REQUESTED
_RSP = Flags.RESPONSE
_BIG = 0xFFFFFFF0


def examples() -> list[Message]:
    """A fresh list of example messages, one per type id, in type-id order."""
    theta = (0.6982, 0.5, 1.2)
    return [
        Message(Enumerate(0, 0, 0, 4, 4), seq=1, src=HOST, dst=LOCAL, flags=_REQ),
        Message(
            Assign(Port.E, 1, _T00, 4, 4, 1), seq=2, src=_T00, dst=LOCAL, flags=_REQ, hop_limit=1
        ),
        Message(GetNeighbours(), seq=3, src=HOST, dst=_T12, flags=_REQ),
        Message(
            NeighbourReport(
                1, (True, True, False, True), (0x0002, 0x0103, 0xFFFE, 0x0101), (2, 3, 255, 1)
            ),
            seq=3,
            src=_T12,
            dst=HOST,
            flags=_RSP,
        ),
        Message(Ping(0xC0FFEE), seq=4, src=HOST, dst=_T12, flags=_REQ),
        Message(Pong(0xC0FFEE, 3), seq=4, src=_T12, dst=HOST, flags=_RSP),
        Message(GetInfo(), seq=5, src=HOST, dst=_T12, flags=_REQ),
        Message(
            Info("tilenet-agent 0.1.0", 1, 0x12345678, bytes.fromhex("0123456789abcdef"), 0x1F),
            seq=5,
            src=_T12,
            dst=HOST,
            flags=_RSP,
        ),
        Message(LinkState((True, True, False, True)), seq=24, src=_T12, dst=LOCAL, hop_limit=0),
        Message(
            SetPose(math.pi / 2, math.pi / 12, 90.0, True), seq=6, src=HOST, dst=_T12, flags=_REQ
        ),
        Message(
            PoseTaken(math.pi / 2, 0.2617, 90.0, False, 3), seq=6, src=_T12, dst=HOST, flags=_RSP
        ),
        Message(SetJointAngles(theta), seq=7, src=HOST, dst=_T12, flags=_REQ),
        Message(Hold(), seq=8, src=HOST, dst=_T12, flags=_REQ),
        Message(Vibrate(10.0, 10.0), seq=9, src=HOST, dst=_T12, flags=_REQ),
        Message(StagePose(0.0, 0.0, 90.0, False, 42), seq=10, src=HOST, dst=_T12, flags=_REQ),
        Message(Commit(42, 25_000), seq=11, src=HOST, dst=BROADCAST),
        Message(Stop(), seq=12, src=HOST, dst=_T12, flags=_REQ),
        Message(EmergencyStop(), seq=13, src=HOST, dst=BROADCAST),
        Message(Resume(), seq=14, src=HOST, dst=_T12, flags=_REQ),
        Message(Heartbeat(), seq=15, src=HOST, dst=BROADCAST),
        Message(GetState(), seq=16, src=HOST, dst=_T12, flags=_REQ),
        Message(StreamState(50.0), seq=17, src=HOST, dst=_T12, flags=_REQ),
        Message(
            StateReport(
                -2.5,
                0.2617,
                90.0,
                theta,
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
        Message(
            NeighbourPose(0.0, 0.0, 90.0, math.pi, 0.2617, 100.0),
            seq=18,
            src=_T12,
            dst=LOCAL,
            hop_limit=1,
        ),
        Message(
            SetCalibration((8192, 100, 16383), (False, True, False)),
            seq=19,
            src=HOST,
            dst=_T12,
            flags=_REQ,
        ),
        Message(GetCalibration(), seq=20, src=HOST, dst=_T12, flags=_REQ),
        Message(
            Calibration((8192, 100, 16383), (False, True, False), True),
            seq=20,
            src=_T12,
            dst=HOST,
            flags=_RSP,
        ),
        Message(GetConfig(ConfigKey.STRAIN_MARGIN), seq=21, src=HOST, dst=_T12, flags=_REQ),
        Message(SetConfig(ConfigKey.VEL_MAX, 6.98), seq=22, src=HOST, dst=_T12, flags=_REQ),
        Message(ConfigValue(ConfigKey.VEL_MAX, 6.98), seq=22, src=_T12, dst=HOST, flags=_RSP),
        Message(Ack(0x12, 3), seq=7, src=_T12, dst=HOST, flags=_RSP),
        Message(Nack(0x10, NackCode.UNREACHABLE_POSE, 3, 0), seq=6, src=_T12, dst=HOST, flags=_RSP),
        Message(LinkDisable(int(Port.E), True), seq=23, src=HOST, dst=_T12, flags=_REQ),
    ]
