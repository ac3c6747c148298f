"""The fixed frame header and its flags.

Layout (little-endian, 12 bytes, ``struct`` format ``<BBBBHHHBB``)::

    off size field      meaning
    0   1    version    PROTOCOL_VERSION of the sender's catalogue
    1   1    type       message type id (catalogue)
    2   1    schema     per-type schema tag of the sender's catalogue (CRC_EXTRA style)
    3   1    flags      Flags bits
    4   2    seq        sender's sequence number, wraps at 2**16; replies echo it
    6   2    src        source address
    8   2    dst        destination address
    10  1    hops       links travelled so far (tile-to-tile); a forwarder adds 1
    11  1    hop_limit  a frame with hops == hop_limit is not forwarded again
"""

from __future__ import annotations

import enum
import struct
from dataclasses import dataclass

__all__ = [
    "DEFAULT_HOP_LIMIT",
    "HEADER",
    "HEADER_SIZE",
    "HOPS_OFFSET",
    "PROTOCOL_VERSION",
    "Flags",
    "Header",
]

#: Version of this specification's wire format and catalogue.
PROTOCOL_VERSION: int = 1
#: Default hop limit: covers a 32×32 array's 62-link diameter with detours.
DEFAULT_HOP_LIMIT: int = 128

HEADER = struct.Struct("<BBBBHHHBB")
HEADER_SIZE: int = HEADER.size
#: Byte offset of ``hops`` in the header (the one byte a forwarder changes).
HOPS_OFFSET: int = 10


class Flags(enum.IntFlag):
    """Header flag bits. Unassigned bits MUST be sent 0 and ignored on receipt."""

    NONE = 0
    #: The sender wants an Ack (or a typed reply) and will retransmit without one.
    ACK_REQUESTED = 0x01
    #: This frame is a reply to the request with the same (dst, seq).
    RESPONSE = 0x02
    #: This is a retransmission of an earlier frame with the same (src, seq).
    RETRANSMIT = 0x04


@dataclass(frozen=True, slots=True)
class Header:
    """A decoded header, as carried by :class:`~firmware_proto.errors.HeaderError`."""

    version: int
    type: int
    schema: int
    flags: int
    seq: int
    src: int
    dst: int
    hops: int
    hop_limit: int

    @classmethod
    def unpack(cls, data: bytes | bytearray | memoryview) -> Header:
        """Parse the first HEADER_SIZE bytes of ``data``."""
        return cls(*HEADER.unpack_from(data))

    def pack(self) -> bytes:
        """The 12 header bytes."""
        return HEADER.pack(
            self.version,
            self.type,
            self.schema,
            self.flags,
            self.seq,
            self.src,
            self.dst,
            self.hops,
            self.hop_limit,
        )
