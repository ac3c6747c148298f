"""firmware_proto: the tile wire protocol (sans-I/O core) and its Link layer.

The core (everything but ``firmware_proto.link`` and the asyncio
``firmware_proto.session``) does no I/O and reads no clock: :func:`encode` turns
a :class:`Message` into one frame of bytes, :class:`Decoder` turns received
bytes back into messages and typed :class:`ProtocolError` values, :func:`route`
decides where a frame goes, :mod:`firmware_proto.contract` says who answers
what, and :mod:`firmware_proto.exchange` matches replies to requests. The
normative specification is ``docs/protocol.md``.

This package re-exports the addresses, enums, errors and the whole message
catalogue, plus the codec's, header's and router's main names.
"""

from __future__ import annotations

from firmware_proto import addresses, enums, errors, messages
from firmware_proto.addresses import *  # noqa: F403  (re-exported whole, see __all__)
from firmware_proto.codec import CRC_CHECK_VALUE, Decoder, decode_frame, encode, encode_frame
from firmware_proto.dedup import DedupCache
from firmware_proto.enums import *  # noqa: F403
from firmware_proto.errors import *  # noqa: F403
from firmware_proto.header import DEFAULT_HOP_LIMIT, PROTOCOL_VERSION, Flags, Header
from firmware_proto.messages import *  # noqa: F403
from firmware_proto.routing import DropReason, RouteContext, RouteDecision, outgoing, route

__all__ = [
    "CRC_CHECK_VALUE",
    "DEFAULT_HOP_LIMIT",
    "PROTOCOL_VERSION",
    "Decoder",
    "DedupCache",
    "DropReason",
    "Flags",
    "Header",
    "RouteContext",
    "RouteDecision",
    "decode_frame",
    "encode",
    "encode_frame",
    "outgoing",
    "route",
]
__all__ += addresses.__all__
__all__ += enums.__all__
__all__ += errors.__all__
__all__ += messages.__all__
