"""Golden vectors: byte-exact frames of every message type (``golden.json``).

Each entry: ``{"name", "type", "header": {...}, "fields": {...}, "frame_hex"}``.
Regenerate with ``python -m firmware_proto.vectors.generate``; check with
``python -m firmware_proto.vectors.generate --check``.
"""

from __future__ import annotations

import json
from importlib import resources
from typing import Any

from firmware_proto.fields import Bytes
from firmware_proto.header import Flags
from firmware_proto.messages import CATALOGUE, Body, Message

__all__ = ["GOLDEN_FILE", "load_golden", "message_from_vector", "vector_from_message"]

GOLDEN_FILE = "golden.json"


def _json_value(v: Any) -> Any:
    if isinstance(v, bytes):
        return v.hex()
    if isinstance(v, tuple):
        return [_json_value(x) for x in v]
    if isinstance(v, bool):
        return v
    if isinstance(v, int):
        return int(v)
    return v


def vector_from_message(message: Message, frame: bytes) -> dict[str, Any]:
    """The JSON-ready vector for ``message`` whose encoding is ``frame``."""
    body = message.body
    return {
        "name": type(body).__name__,
        "type": body.TYPE,
        "header": {
            "seq": message.seq,
            "src": message.src,
            "dst": message.dst,
            "flags": int(message.flags),
            "hops": message.hops,
            "hop_limit": message.hop_limit,
        },
        "fields": {f.name: _json_value(getattr(body, f.name)) for f in body.FIELDS},
        "frame_hex": frame.hex(),
    }


def message_from_vector(vector: dict[str, Any]) -> Message:
    """Rebuild the Message a vector describes (independently of its frame bytes)."""
    cls: type[Body] = CATALOGUE[vector["type"]]
    if cls.__name__ != vector["name"]:
        raise ValueError(
            f"type 0x{vector['type']:02x} is {cls.__name__}, vector says {vector['name']}"
        )
    kwargs: dict[str, Any] = {}
    for f in cls.FIELDS:
        v = vector["fields"][f.name]
        kwargs[f.name] = bytes.fromhex(v) if isinstance(f, Bytes) else v
    h = vector["header"]
    return Message(
        cls(**kwargs),
        seq=h["seq"],
        src=h["src"],
        dst=h["dst"],
        flags=Flags(h["flags"]),
        hops=h["hops"],
        hop_limit=h["hop_limit"],
    )


def load_golden() -> list[dict[str, Any]]:
    """The packaged golden vectors."""
    text = resources.files(__package__).joinpath(GOLDEN_FILE).read_text(encoding="utf-8")
    data: list[dict[str, Any]] = json.loads(text)
    return data
