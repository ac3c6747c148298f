"""Typed errors of the wire protocol.

Class tree::

    MessageValueError (ValueError)      a message built locally with a bad field
    FrameTooLong (ValueError)           encode(): the frame would exceed MAX_FRAME_WIRE_BYTES
    ProtocolError (Exception)           something that arrived on the wire is wrong;
    │                                   the Decoder *returns* these, never raises them
    ├── FramingError                    no header can be trusted
    │   ├── CobsError        kind "cobs"       COBS code byte points past the frame
    │   ├── FrameTooLongError kind "too_long"  no delimiter within MAX_FRAME_WIRE_BYTES
    │   ├── TruncatedError   kind "truncated"  shorter than header + body + CRC
    │   └── CrcError         kind "crc"        integrity check failed (noise)
    └── HeaderError                     CRC intact: ``header`` is trustworthy, so the
        │                               receiver can nack the sender (seq, src)
        ├── VersionMismatch  kind "bad_version"   → nack VERSION_MISMATCH
        ├── SchemaMismatch   kind "bad_schema"    → nack SCHEMA_MISMATCH
        ├── UnknownType      kind "unknown_type"  → nack UNKNOWN_TYPE
        └── BadBody          kind "bad_body"      → nack BAD_BODY

Scenarios: a byte flipped by line noise gives ``CrcError`` (or ``CobsError``);
a tile flashed with protocol version 2 answered by a version-1 host gives
``VersionMismatch``; a firmware built from an edited catalogue gives
``SchemaMismatch``; a newer firmware's extra message type gives ``UnknownType``;
a peer that packs a string where a float belongs gives ``BadBody``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from firmware_proto.header import Header

__all__ = [
    "ERROR_KINDS",
    "BadBody",
    "CobsError",
    "CrcError",
    "FrameTooLong",
    "FrameTooLongError",
    "FramingError",
    "HeaderError",
    "MessageValueError",
    "ProtocolError",
    "SchemaMismatch",
    "TruncatedError",
    "UnknownType",
    "VersionMismatch",
]


class MessageValueError(ValueError):
    """A message field is out of its range or of the wrong type.

    ``message`` is the message class name, ``field`` the field, ``expected``
    a description of what is allowed and ``got`` the offending value.
    """

    def __init__(self, message: str, field: str, expected: str, got: object) -> None:
        self.message = message
        self.field = field
        self.expected = expected
        self.got = got
        super().__init__(f"{message}.{field}: expected {expected}, got {got!r}")


class FrameTooLong(ValueError):
    """encode(): the frame would need ``wire_bytes`` > ``limit`` bytes on the wire."""

    def __init__(self, wire_bytes: int, limit: int) -> None:
        self.wire_bytes = wire_bytes
        self.limit = limit
        super().__init__(f"frame needs {wire_bytes} wire bytes, limit is {limit}")


class ProtocolError(Exception):
    """Base of everything wrong with received bytes. ``kind`` names its counter."""

    kind: str = "protocol"

    def __init__(self, detail: str, frame: bytes = b"") -> None:
        self.detail = detail
        #: The offending frame as received (COBS-encoded, no delimiter), ≤ 256 bytes.
        self.frame = frame
        super().__init__(f"{self.kind}: {detail}")


class FramingError(ProtocolError):
    """The frame cannot be trusted at all (no header available)."""


class CobsError(FramingError):
    """A COBS code byte points past the end of the frame (or is 0x00)."""

    kind = "cobs"


class FrameTooLongError(FramingError):
    """More than ``limit`` bytes arrived without a delimiter; dropped to the next one."""

    kind = "too_long"

    def __init__(self, length: int, limit: int, frame: bytes = b"") -> None:
        self.length = length
        self.limit = limit
        super().__init__(f"at least {length} bytes without a delimiter, limit {limit}", frame)


class TruncatedError(FramingError):
    """Fewer decoded bytes than header + 1 body byte + CRC."""

    kind = "truncated"

    def __init__(self, length: int, minimum: int, frame: bytes = b"") -> None:
        self.length = length
        self.minimum = minimum
        super().__init__(f"{length} decoded bytes, need at least {minimum}", frame)


class CrcError(FramingError):
    """CRC-32 over header + body does not match the trailer."""

    kind = "crc"

    def __init__(self, expected: int, got: int, frame: bytes = b"") -> None:
        self.expected = expected
        self.got = got
        super().__init__(f"CRC-32 computed 0x{expected:08x}, trailer says 0x{got:08x}", frame)


class HeaderError(ProtocolError):
    """The frame is intact (CRC good) but cannot be executed; ``header`` is valid."""

    def __init__(self, header: Header, detail: str, frame: bytes = b"") -> None:
        self.header = header
        super().__init__(
            f"{detail} (type 0x{header.type:02x} seq {header.seq} "
            f"src 0x{header.src:04x} dst 0x{header.dst:04x})",
            frame,
        )


class VersionMismatch(HeaderError):
    """The header's protocol version is not ours."""

    kind = "bad_version"

    def __init__(self, header: Header, expected: int, frame: bytes = b"") -> None:
        self.expected = expected
        self.got = header.version
        super().__init__(header, f"protocol version {header.version}, expected {expected}", frame)


class SchemaMismatch(HeaderError):
    """The header's per-type schema tag differs from our catalogue's (CRC_EXTRA style)."""

    kind = "bad_schema"

    def __init__(self, header: Header, expected: int, frame: bytes = b"") -> None:
        self.expected = expected
        self.got = header.schema
        super().__init__(
            header, f"schema tag 0x{header.schema:02x}, expected 0x{expected:02x}", frame
        )


class UnknownType(HeaderError):
    """The message type is not in our catalogue."""

    kind = "unknown_type"

    def __init__(self, header: Header, frame: bytes = b"") -> None:
        super().__init__(header, f"unknown message type 0x{header.type:02x}", frame)


class BadBody(HeaderError):
    """The msgpack body does not decode to the type's fields (``reason`` says why)."""

    kind = "bad_body"

    def __init__(self, header: Header, reason: str, frame: bytes = b"") -> None:
        self.reason = reason
        super().__init__(header, f"bad body: {reason}", frame)


#: Decoder error counters, in the order StateReport.decode_errors carries them.
ERROR_KINDS: tuple[str, ...] = (
    "cobs",
    "too_long",
    "truncated",
    "crc",
    "bad_version",
    "bad_schema",
    "unknown_type",
    "bad_body",
)
