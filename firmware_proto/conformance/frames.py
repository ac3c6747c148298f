"""Hand-built frames: the wrong ones a conforming tile must reject, built from real bytes.

Everything goes through the codec's own pieces (:func:`~firmware_proto.codec.encode_frame`,
:func:`~firmware_proto.codec.pack_body`, the COBS encoder), changing exactly one
thing — version byte, type id, schema tag, or the CRC — so a tile that answers
such a frame has missed exactly that check.
"""

from __future__ import annotations

import zlib

from firmware_proto import messages as m
from firmware_proto.cobs import cobs_encode
from firmware_proto.codec import pack_body
from firmware_proto.constants import DELIMITER
from firmware_proto.header import PROTOCOL_VERSION, Header

__all__ = ["bad_crc_frame", "header_for", "raw_frame", "unknown_type_id"]


def header_for(message: m.Message, **changes: int) -> Header:
    """The header ``encode(message)`` would write, with ``changes`` applied (field=value)."""
    fields = {
        "version": PROTOCOL_VERSION,
        "type": message.type,
        "schema": m.SCHEMA_TAGS[message.type],
        "flags": int(message.flags),
        "seq": message.seq,
        "src": message.src,
        "dst": message.dst,
        "hops": message.hops,
        "hop_limit": message.hop_limit,
    }
    fields.update(changes)
    return Header(**fields)


def raw_frame(header: Header, payload: bytes, *, crc_xor: int = 0) -> bytes:
    """COBS(header ‖ payload ‖ CRC-32 ^ ``crc_xor``) ‖ 0x00, without any length check."""
    raw = header.pack() + payload
    crc = zlib.crc32(raw) ^ crc_xor
    return cobs_encode(raw + crc.to_bytes(4, "little")) + bytes([DELIMITER])


def bad_crc_frame(message: m.Message) -> bytes:
    """``message`` framed with its CRC-32 off by one bit (everything else intact)."""
    return raw_frame(header_for(message), pack_body(message.body), crc_xor=0x0000_0100)


def unknown_type_id() -> int:
    """The highest type id absent from the catalogue."""
    return max(t for t in range(0x01, 0xFF) if t not in m.CATALOGUE)
