"""Hypothesis strategies for firmware_proto messages, derived from the catalogue's FIELDS."""

from __future__ import annotations

from typing import Any

from hypothesis import strategies as st

from firmware_proto import Message
from firmware_proto.fields import F32, Bool, Boolx, Bytes, Enum, F32x3, Field, Str, UInt, UIntx
from firmware_proto.messages import CATALOGUE, Body


def field_strategy(f: Field) -> st.SearchStrategy[Any]:
    """Values valid for field ``f`` (its whole declared range, edges included)."""
    if isinstance(f, F32x3):
        x = st.floats(f.lo, f.hi, width=32, allow_nan=False)
        return st.tuples(x, x, x)
    if isinstance(f, F32):
        return st.floats(f.lo, f.hi, width=32, allow_nan=False)
    if isinstance(f, UIntx):
        return st.lists(st.integers(f.lo, f.hi), min_size=f.count, max_size=f.count).map(tuple)
    if isinstance(f, UInt):
        return st.integers(f.lo, f.hi)
    if isinstance(f, Boolx):
        return st.lists(st.booleans(), min_size=f.count, max_size=f.count).map(tuple)
    if isinstance(f, Bool):
        return st.booleans()
    if isinstance(f, Enum):
        return st.sampled_from(list(f.members))
    if isinstance(f, Bytes):
        return st.binary(max_size=f.max_len)
    if isinstance(f, Str):
        return st.text(max_size=f.max_len).filter(lambda s: len(s.encode()) <= f.max_len)
    raise AssertionError(f"no strategy for {f!r}")


def body_strategy(cls: type[Body]) -> st.SearchStrategy[Body]:
    """Bodies of ``cls`` with every field drawn from its range."""
    return st.builds(cls, *[field_strategy(f) for f in cls.FIELDS])


def message_strategy(cls: type[Body] | None = None) -> st.SearchStrategy[Message]:
    """Messages of type ``cls`` (or any type) with arbitrary header fields."""
    bodies = (
        body_strategy(cls) if cls else st.one_of([body_strategy(c) for c in CATALOGUE.values()])
    )
    u16 = st.integers(0, 0xFFFF)
    u8 = st.integers(0, 0xFF)
    return st.builds(
        lambda b, seq, src, dst, flags, hops, hl: Message(
            b, seq=seq, src=src, dst=dst, flags=flags, hops=hops, hop_limit=hl
        ),
        bodies,
        u16,
        u16,
        u16,
        u8,
        u8,
        u8,
    )
