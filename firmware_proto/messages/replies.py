"""The generic replies: Ack and Nack.

Classes that a request names as its reply come before it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

from firmware_proto.enums import NackCode
from firmware_proto.fields import Enum, UInt
from firmware_proto.messages.body import REPLY, Body, register
from firmware_proto.messages.common import RequestHops

__all__ = ["Ack", "Nack"]


@register(0x30)
@dataclass(frozen=True, slots=True)
class Ack(Body):
    """Positive acknowledgement of the request with this frame's (dst, seq)."""

    CONTRACT = REPLY

    request_type: Annotated[int, UInt(0, 255, "", "type id of the request")]
    request_hops: RequestHops = 0


@register(0x31)
@dataclass(frozen=True, slots=True)
class Nack(Body):
    """Refusal of the request with this frame's (dst, seq); nothing moved.

    A VERSION_MISMATCH nack is sent in the receiver's own version, so the
    requester learns that version from the nack's header (and from ``detail``).
    """

    CONTRACT = REPLY

    request_type: Annotated[int, UInt(0, 255, "", "type id of the request")]
    code: Annotated[NackCode, Enum(NackCode, "why")]
    request_hops: RequestHops = 0
    detail: Annotated[int, UInt(0, 0xFFFFFFFF, "", "code-specific detail (see NackCode)")] = 0
