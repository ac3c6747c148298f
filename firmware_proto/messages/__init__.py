"""The message catalogue: every message type, its type id, fields and contract.

A wire frame carries one :class:`Message`: the routing envelope (seq, src, dst,
flags, hops, hop_limit — see :mod:`firmware_proto.header`) around a **body**, an
instance of one of the catalogue's classes. Bodies are frozen and validated at
construction (floats rounded to binary32 there, so ``decode(encode(m)) == m``).
Each body is carried as a msgpack array of its fields in declaration order.

Each class declares everything about its type once (:mod:`.body`): its fields
as annotations carrying their codecs, its type id, and its exchange contract
``CONTRACT`` (reply, query, motion, de-duplicated, broadcast; read through
:mod:`firmware_proto.contract`, which also states the flag rule). The spec's
§7.1 and §14 tables are generated from these declarations.

Layout: :mod:`.body` (base class, Contract, registration), :mod:`.builders`
(the generated fast path), :mod:`.common` (shared field types, the pose
convention), the families :mod:`.discovery`, :mod:`.motion`, :mod:`.state`,
:mod:`.config`, :mod:`.replies`, then :mod:`.schema` (fingerprint) and
:mod:`.envelope` (Message).
"""

from __future__ import annotations

from firmware_proto.messages.body import CATALOGUE, Body, Contract, Role, schema_tag
from firmware_proto.messages.common import ENCODER_COUNTS
from firmware_proto.messages.config import (
    Calibration,
    ConfigValue,
    GetCalibration,
    GetConfig,
    SetCalibration,
    SetConfig,
)
from firmware_proto.messages.discovery import (
    Assign,
    Enumerate,
    GetInfo,
    GetNeighbours,
    Identify,
    Info,
    InjectMotorFault,
    LinkDisable,
    LinkState,
    NeighbourReport,
    Ping,
    Pong,
)
from firmware_proto.messages.envelope import Message, nack_for_error
from firmware_proto.messages.motion import (
    Commit,
    EmergencyStop,
    Heartbeat,
    Hold,
    PoseTaken,
    Resume,
    SetJointAngles,
    SetPose,
    StagePose,
    Stop,
    Vibrate,
)
from firmware_proto.messages.replies import Ack, Nack
from firmware_proto.messages.schema import SCHEMA_FINGERPRINT, SCHEMA_TAGS
from firmware_proto.messages.state import GetState, NeighbourPose, StateReport, StreamState

__all__ = [
    "CATALOGUE",
    "ENCODER_COUNTS",
    "SCHEMA_FINGERPRINT",
    "SCHEMA_TAGS",
    "Ack",
    "Assign",
    "Body",
    "Calibration",
    "Commit",
    "ConfigValue",
    "Contract",
    "EmergencyStop",
    "Enumerate",
    "GetCalibration",
    "GetConfig",
    "GetInfo",
    "GetNeighbours",
    "GetState",
    "Heartbeat",
    "Hold",
    "Identify",
    "Info",
    "InjectMotorFault",
    "LinkDisable",
    "LinkState",
    "Message",
    "Nack",
    "NeighbourPose",
    "NeighbourReport",
    "Ping",
    "Pong",
    "PoseTaken",
    "Resume",
    "Role",
    "SetCalibration",
    "SetConfig",
    "SetJointAngles",
    "SetPose",
    "StagePose",
    "StateReport",
    "Stop",
    "StreamState",
    "Vibrate",
    "nack_for_error",
    "schema_tag",
]
