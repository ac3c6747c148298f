"""State: the StateReport, its stream, and the pose a tile tells its neighbours.

Classes that a request names as its reply come before it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

from firmware_proto.enums import TileMode
from firmware_proto.errors import ERROR_KINDS
from firmware_proto.fields import F32, Bool, Enum, F32x3, UInt, UIntx
from firmware_proto.messages.body import LINK_LOCAL, REPLY, Body, register, request
from firmware_proto.messages.common import PI, Delta, Phi, PoseBody, Radius

__all__ = ["GetState", "NeighbourPose", "StateReport", "StreamState"]


@register(0x22)
@dataclass(frozen=True, slots=True)
class StateReport(PoseBody):
    """A tile's state: pose (array frame, from measured θ), joints, mode, counters."""

    CONTRACT = REPLY

    joint_target: Annotated[
        tuple[float, float, float], F32x3(-PI, PI, "rad", "current joint targets θ₁..θ₃")
    ]
    joint_measured: Annotated[
        tuple[float, float, float], F32x3(-PI, PI, "rad", "encoder angles θ₁..θ₃")
    ]
    moving: Annotated[bool, Bool("a move or vibration is in progress")]
    mode: Annotated[TileMode, Enum(TileMode, "motion state")]
    faults: Annotated[int, UInt(0, 0xFFFF, "", "Fault bits")]
    decode_errors: Annotated[
        tuple[int, ...],
        UIntx(
            len(ERROR_KINDS),
            0,
            0xFFFFFFFF,
            "frames",
            "decoder error counters in ERROR_KINDS order: " + ", ".join(ERROR_KINDS),
        ),
    ]
    route_drops: Annotated[int, UInt(0, 0xFFFFFFFF, "frames", "frames dropped NO_ROUTE/HOP_LIMIT")]
    executed: Annotated[int, UInt(0, 0xFFFFFFFF, "", "commands executed (duplicates not counted)")]


@register(0x20)
@dataclass(frozen=True, slots=True)
class GetState(Body):
    """Request one StateReport."""

    CONTRACT = request(StateReport, query=True)


@register(0x21)
@dataclass(frozen=True, slots=True)
class StreamState(Body):
    """Send StateReport to the requester at ``rate`` Hz (0 = stop). Reply: Ack.

    The rate SHOULD respect the link budget (:mod:`firmware_proto.budget`).
    """

    CONTRACT = request()

    rate: Annotated[float, F32(0.0, 1000.0, "Hz", "stream rate, 0 = off")]


@register(0x23)
@dataclass(frozen=True, slots=True)
class NeighbourPose(PoseBody):
    """Tile → neighbour (dst LOCAL): current and target pose, array frame.

    Sent on change and at the stream rate; neighbours use it for the strain check.
    """

    CONTRACT = LINK_LOCAL

    target_delta: Delta
    target_phi: Phi
    target_r: Radius
