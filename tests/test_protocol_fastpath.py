"""The codec's fast paths agree exactly with the reference paths they shortcut.

The generated body builders (messages.builders.compile_builders), the short-block COBS
decoder and the CRC-residue check exist only for speed; each must accept,
normalise and reject precisely as the plain per-field checks, the general COBS
decoder and a recomputed CRC do, errors and their wording included.
"""

from __future__ import annotations

import math
import zlib
from typing import Any
from unittest.mock import patch

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from protocol_strategies import field_strategy

import firmware_proto as fp
from firmware_proto.addresses import Port
from firmware_proto.cobs import _cobs_decode_general, cobs_decode_buffer, cobs_encode
from firmware_proto.codec import decode_frame
from firmware_proto.enums import ConfigKey, NackCode, TileMode
from firmware_proto.errors import CobsError, MessageValueError
from firmware_proto.fields import F32, Boolx, Bytes, Enum, F32x3, Field, Str, UInt, UIntx, f32
from firmware_proto.messages import CATALOGUE, SCHEMA_TAGS, Body
from firmware_proto.messages.builders import checked_from_wire, checked_post_init

_SCALAR_JUNK = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(2**70), 2**70),
    st.integers(-3, 70_000),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=30),
    st.binary(max_size=20),
    st.sampled_from([*Port, *TileMode, *NackCode, *ConfigKey]),
)
_JUNK = st.one_of(
    _SCALAR_JUNK,
    st.lists(_SCALAR_JUNK, max_size=9),
    st.lists(_SCALAR_JUNK, max_size=9).map(tuple),
)


def _edges(f: Field) -> st.SearchStrategy[Any]:
    # Values on and just past each declared bound, and near-misses of each kind.
    if isinstance(f, F32x3):
        edge = _edges(F32(f.lo, f.hi, f.unit, f.doc).named(f.name))
        return st.one_of(
            st.tuples(edge, edge, edge),
            st.lists(edge, min_size=2, max_size=4),
        )
    if isinstance(f, F32):
        lo, hi = f.lo, f.hi
        below, above = math.nextafter(lo, -math.inf), math.nextafter(hi, math.inf)
        return st.sampled_from([lo, hi, below, above, int(lo), math.nan, math.inf, True])
    if isinstance(f, UIntx):
        item = st.sampled_from([f.lo, f.hi, f.lo - 1, f.hi + 1, True, 1.0])
        return st.one_of(
            st.lists(item, min_size=f.count, max_size=f.count).map(tuple),
            st.lists(st.integers(f.lo, f.hi), min_size=f.count - 1, max_size=f.count + 1),
        )
    if isinstance(f, UInt):
        return st.sampled_from([f.lo, f.hi, f.lo - 1, f.hi + 1, float(f.lo), True])
    if isinstance(f, Boolx):
        flag: st.SearchStrategy[Any] = st.sampled_from([True, False, 0, 1, None, 1.0])
        return st.lists(flag, min_size=f.count - 1, max_size=f.count + 1)
    if isinstance(f, Enum):
        # Members the field leaves out, their ints, ints past the enum, a bool, and
        # a member of another enum that shares an allowed value.
        left_out = [m for m in f.enum_cls if m not in f.members]
        ints = [int(m) for m in f.enum_cls]
        allowed = {int(m) for m in f.members}
        foreign = [
            m
            for m in [*Port, *TileMode, *NackCode, *ConfigKey]
            if type(m) is not f.enum_cls and int(m) in allowed
        ]
        near = [*left_out, *(int(m) for m in left_out), max(ints) + 1, -1, True, *foreign[:2]]
        return st.sampled_from(near)
    if isinstance(f, Bytes):
        return st.sampled_from([b"x" * f.max_len, b"x" * (f.max_len + 1), bytearray(b"x"), "x"])
    if isinstance(f, Str):
        return st.sampled_from(["é" * (f.max_len // 2), "é" * (f.max_len // 2 + 1), "\ud800", b"x"])
    return field_strategy(f)


def _values(cls: type[Body]) -> st.SearchStrategy[list[Any]]:
    # Mostly valid values with one field replaced by an edge or junk value (a
    # fallback on a *later* bad field would hide a wrong acceptance earlier), and
    # some bodies with every field drawn freely.
    if not cls.FIELDS:
        return st.just([])
    valid = st.tuples(*[field_strategy(f) for f in cls.FIELDS]).map(list)

    @st.composite
    def one_bad(draw: st.DrawFn) -> list[Any]:
        values = draw(valid)
        i = draw(st.integers(0, len(values) - 1))
        edge = _edges(cls.FIELDS[i])
        values[i] = draw(st.one_of(edge, edge, _JUNK))
        return values

    free = st.tuples(*[st.one_of(field_strategy(f), _edges(f), _JUNK) for f in cls.FIELDS])
    return st.one_of(valid, one_bad(), one_bad(), free.map(list))


def _outcome(build: Any) -> tuple[str, str]:
    # repr tells -0.0 from 0.0, an IntEnum from its int and a list from a tuple.
    try:
        return ("ok", repr(build()))
    except MessageValueError as e:
        return ("error", str(e))


def _reference_construct(cls: type[Body], values: list[Any]) -> Body:
    self = object.__new__(cls)
    for name, value in zip(cls._NAMES, values, strict=True):
        object.__setattr__(self, name, value)
    checked_post_init(self)
    return self


@pytest.mark.parametrize("type_id", sorted(CATALOGUE))
@given(data=st.data())
@settings(max_examples=80)
def test_generated_from_wire_matches_the_reference(type_id: int, data: st.DataObject) -> None:
    cls = CATALOGUE[type_id]
    items = data.draw(_values(cls))
    fast = _outcome(lambda: cls.from_wire(list(items)))
    assert fast == _outcome(lambda: checked_from_wire(cls, list(items)))


@pytest.mark.parametrize("type_id", sorted(CATALOGUE))
@given(data=st.data())
@settings(max_examples=80)
def test_generated_constructor_matches_the_reference(type_id: int, data: st.DataObject) -> None:
    cls = CATALOGUE[type_id]
    values = data.draw(_values(cls))
    fast = _outcome(lambda: cls(*values))
    assert fast == _outcome(lambda: _reference_construct(cls, values))


@pytest.mark.parametrize("type_id", sorted(CATALOGUE))
@given(data=st.data())
@settings(max_examples=30)
def test_valid_values_take_the_fast_path(type_id: int, data: st.DataObject) -> None:
    # The generated builders fall back only for values they must reject; a
    # fallback on valid input would be silent here, so make it loud.
    cls = CATALOGUE[type_id]
    values = [data.draw(field_strategy(f)) for f in cls.FIELDS]

    def fell_back(*_args: Any) -> None:
        raise AssertionError(f"{cls.__name__} fell back to the reference path for {values!r}")

    ns = cls._FROM_WIRE.__globals__
    with patch.dict(ns, {"checked_from_wire": fell_back, "checked_post_init": fell_back}):
        cls.from_wire(list(values))
        cls(*values)


def test_constructor_still_rejects_and_normalises() -> None:
    with pytest.raises(MessageValueError) as e:
        fp.SetPose(0.0, -0.1, 90.0)
    assert (e.value.message, e.value.field, e.value.got) == ("SetPose", "phi", -0.1)
    with pytest.raises(MessageValueError):
        fp.SetPose(0.0, 0.1, 90.0, saturate=1)  # type: ignore[arg-type]
    with pytest.raises(MessageValueError):
        fp.SetPose(math.nan, 0.1, 90.0)
    p = fp.SetPose(0.1, 0, 90)
    assert p.delta == f32(0.1)
    assert type(p.phi) is float
    assert type(p.r) is float


def test_decoded_float64_is_rounded_like_a_constructed_value() -> None:
    # A peer may pack a float field as float64 (or an int); the value is rounded
    # at decode exactly as at construction, so both messages compare equal.
    import msgpack

    body = msgpack.packb([0.1, 1, 90.25, False], use_single_float=False)
    header = fp.Header(
        fp.PROTOCOL_VERSION,
        fp.SetPose.TYPE,
        SCHEMA_TAGS[fp.SetPose.TYPE],
        0,
        3,
        fp.HOST,
        5,
        0,
        9,
    )
    (m,) = fp.Decoder().feed(fp.encode_frame(header, body))
    assert isinstance(m, fp.Message)
    assert m.body == fp.SetPose(0.1, 1.0, 90.25)
    assert isinstance(m.body, fp.SetPose)
    assert type(m.body.phi) is float


@given(st.binary(min_size=1, max_size=300))
@settings(max_examples=400)
def test_short_block_cobs_decoder_matches_the_general_one(block: bytes) -> None:
    def run(fn: Any) -> tuple[str, bytes | str]:
        try:
            return ("ok", bytes(fn(block)))
        except CobsError as e:
            return ("error", str(e))

    if 0 in block:  # both paths share the up-front 0x00 check; exercise the walk
        block = block.replace(b"\x00", b"\x01")
    assert run(cobs_decode_buffer) == run(_cobs_decode_general)


@given(st.binary(max_size=300))
def test_cobs_round_trip_through_the_buffer_decoder(data: bytes) -> None:
    assert cobs_decode_buffer(cobs_encode(data)) == data


@given(pos=st.integers(0, 3), xor=st.integers(1, 255))
def test_crc_error_reports_the_computed_and_the_stored_crc(pos: int, xor: int) -> None:
    msg = fp.Message(fp.SetPose(0.5, 0.2, 90.0), seq=1, src=fp.HOST, dst=5)
    raw = bytearray(bytes(cobs_decode_buffer(fp.encode(msg)[:-1])))
    raw[-4 + pos] ^= xor
    err = decode_frame(cobs_encode(bytes(raw)))
    assert isinstance(err, fp.CrcError)
    assert err.expected == zlib.crc32(raw[:-4])
    assert err.got == int.from_bytes(raw[-4:], "little")
