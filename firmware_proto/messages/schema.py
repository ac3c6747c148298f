"""The loaded catalogue: every family registered, its fingerprint and per-type tags."""

from __future__ import annotations

import zlib

from firmware_proto.header import PROTOCOL_VERSION

# Importing the families registers their classes into CATALOGUE.
from firmware_proto.messages import config, discovery, motion, replies, state
from firmware_proto.messages.body import CATALOGUE, schema_tag, signature

__all__ = ["CATALOGUE", "FAMILIES", "SCHEMA_FINGERPRINT", "SCHEMA_TAGS"]

#: The modules that define the catalogue, by family.
FAMILIES = (discovery, motion, state, config, replies)

# Type-id order (families define a reply before the request naming it).
_by_id = sorted(CATALOGUE.items())
CATALOGUE.clear()
CATALOGUE.update(_by_id)

#: CRC-32 of every type's signature, in type-id order: the catalogue's fingerprint.
SCHEMA_FINGERPRINT: int = zlib.crc32(
    f"v{PROTOCOL_VERSION}/".encode() + "\n".join(signature(c) for c in CATALOGUE.values()).encode()
)
#: type id → schema tag.
SCHEMA_TAGS: dict[int, int] = {t: schema_tag(c) for t, c in CATALOGUE.items()}
