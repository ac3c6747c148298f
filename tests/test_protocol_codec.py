"""Codec properties: round trip, arbitrary input, resynchronisation, typed errors."""

from __future__ import annotations

import math
import zlib

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from protocol_strategies import message_strategy

import firmware_proto as fp
from firmware_proto.cobs import cobs_decode, cobs_encode
from firmware_proto.codec import MAX_ENCODED_BYTES, decode_frame, pack_body
from firmware_proto.constants import MAX_FRAME_WIRE_BYTES
from firmware_proto.examples import examples
from firmware_proto.fields import f32
from firmware_proto.messages import CATALOGUE, SCHEMA_TAGS, Body, schema_tag

T12 = fp.tile_address(1, 2)


def _msg(body: Body, **kw: int) -> fp.Message:
    return fp.Message(body, seq=kw.get("seq", 9), src=kw.get("src", fp.HOST), dst=T12)


def test_crc_is_crc32_iso_hdlc_with_its_check_value() -> None:
    assert zlib.crc32(b"123456789") == fp.CRC_CHECK_VALUE == 0xCBF43926


@pytest.mark.parametrize("type_id", sorted(CATALOGUE))
@given(data=st.data())
@settings(max_examples=60)
def test_round_trip_every_type(type_id: int, data: st.DataObject) -> None:
    m = data.draw(message_strategy(CATALOGUE[type_id]))
    frame = fp.encode(m)
    assert frame[-1] == 0
    assert 0 not in frame[:-1]
    assert len(frame) <= MAX_FRAME_WIRE_BYTES
    out = fp.Decoder().feed(frame)
    assert out == [m]
    # Canonical: re-encoding the decoded message gives the same bytes.
    assert fp.encode(out[0]) == frame  # type: ignore[arg-type]


@given(chunks=st.lists(st.binary(max_size=400), max_size=20))
@settings(max_examples=300)
def test_arbitrary_bytes_yield_only_messages_or_protocol_errors(chunks: list[bytes]) -> None:
    d = fp.Decoder()
    for c in chunks:
        for item in d.feed(c):
            assert isinstance(item, fp.Message | fp.ProtocolError)
        assert d.buffered <= MAX_ENCODED_BYTES


@given(
    garbage=st.binary(max_size=600),
    msgs=st.lists(message_strategy(), min_size=2, max_size=5),
)
@settings(max_examples=200)
def test_back_in_sync_after_garbage(garbage: bytes, msgs: list[fp.Message]) -> None:
    d = fp.Decoder()
    out = d.feed(garbage + b"".join(fp.encode(m) for m in msgs))
    # The first frame may be glued to trailing garbage; every later one decodes.
    got = [x for x in out if isinstance(x, fp.Message)]
    assert got[-(len(msgs) - 1) :] == msgs[1:]


@given(
    msgs=st.lists(message_strategy(), min_size=1, max_size=6),
    flips=st.lists(st.tuples(st.integers(0, 10_000), st.integers(1, 255)), max_size=8),
    split=st.integers(1, 64),
)
@settings(max_examples=200)
def test_random_corruption_loses_only_the_touched_frames(
    msgs: list[fp.Message], flips: list[tuple[int, int]], split: int
) -> None:
    frames = [fp.encode(m) for m in msgs]
    stream = bytearray(b"".join(frames))
    touched = {pos % len(stream): x for pos, x in flips}  # one non-zero XOR per position
    for pos, x in touched.items():
        stream[pos] ^= x
    intact: list[fp.Message] = []
    start = 0
    for i, f in enumerate(frames):
        end = start + len(f)
        prev_delim_ok = i == 0 or (start - 1) not in touched
        if prev_delim_ok and not any(start <= p < end for p in touched):
            intact.append(msgs[i])
        start = end
    d = fp.Decoder()
    out: list[fp.Message | fp.ProtocolError] = []
    data = bytes(stream)
    for k in range(0, len(data), split):  # frames split across arbitrary writes
        out += d.feed(data[k : k + split])
    got = [x for x in out if isinstance(x, fp.Message)]
    assert got == intact


def test_split_byte_by_byte_equals_whole() -> None:
    stream = b"".join(fp.encode(m) for m in examples())
    d = fp.Decoder()
    one = [x for b in stream for x in d.feed(bytes([b]))]
    assert one == examples()
    assert d.counters["frames"] == len(examples())
    assert d.errors == 0


def test_oversized_run_dropped_then_next_frame_decoded() -> None:
    d = fp.Decoder()
    good = fp.encode(examples()[8])
    out = d.feed(b"\x01" * 300)
    assert len(out) == 1
    assert isinstance(out[0], fp.FrameTooLongError)
    assert d.buffered == 0
    out = d.feed(b"\x01" * 50 + b"\x00" + good)  # rest of the long run, then a frame
    assert out == [examples()[8]]
    assert d.counters["too_long"] == 1


def test_run_just_over_limit_ending_in_delimiter_is_too_long() -> None:
    d = fp.Decoder()
    out = d.feed(b"\x02" * (MAX_ENCODED_BYTES + 1) + b"\x00")
    assert [type(x) for x in out] == [fp.FrameTooLongError]


def test_encode_refuses_frames_over_the_limit() -> None:
    big = fp.Info("x" * 24, 1, 0, b"\x01" * 16, 0)
    fp.encode(_msg(big))  # Info fits
    with pytest.raises(fp.FrameTooLong) as e:
        fp.encode_frame(
            fp.Header(1, 8, SCHEMA_TAGS[8], 0, 0, 0, 0, 0, 0), b"\x01" * MAX_ENCODED_BYTES
        )
    assert e.value.limit == MAX_FRAME_WIRE_BYTES


def _frame(
    type_id: int, payload: bytes, *, version: int = fp.PROTOCOL_VERSION, tag: int | None = None
) -> bytes:
    tag = SCHEMA_TAGS.get(type_id, 0) if tag is None else tag
    return fp.encode_frame(fp.Header(version, type_id, tag, 1, 77, T12, fp.HOST, 2, 9), payload)


def test_version_mismatch_is_typed_and_nackable() -> None:
    ping = pack_body(fp.Ping(5))
    (err,) = fp.Decoder().feed(_frame(fp.Ping.TYPE, ping, version=2))
    assert isinstance(err, fp.VersionMismatch)
    assert (err.expected, err.got, err.header.seq, err.header.src) == (1, 2, 77, T12)
    nack = fp.nack_for_error(err, src=fp.HOST)
    assert nack.dst == T12
    assert nack.seq == 77
    assert nack.flags == fp.Flags.RESPONSE
    assert nack.body == fp.Nack(fp.Ping.TYPE, fp.NackCode.VERSION_MISMATCH, 2, 1)


def test_unknown_type_is_typed_and_nackable() -> None:
    (err,) = fp.Decoder().feed(_frame(0x7E, b"\x90"))
    assert isinstance(err, fp.UnknownType)
    assert err.header.type == 0x7E
    nack = fp.nack_for_error(err, src=fp.HOST)
    assert nack.body == fp.Nack(0x7E, fp.NackCode.UNKNOWN_TYPE, 2, 0x7E)


def test_schema_mismatch_is_typed() -> None:
    wrong = SCHEMA_TAGS[fp.Ping.TYPE] ^ 0x01
    (err,) = fp.Decoder().feed(_frame(fp.Ping.TYPE, pack_body(fp.Ping(1)), tag=wrong))
    assert isinstance(err, fp.SchemaMismatch)
    assert err.got == wrong
    body = fp.nack_for_error(err, src=fp.HOST).body
    assert isinstance(body, fp.Nack)
    assert body.detail == fp.SCHEMA_FINGERPRINT


@pytest.mark.parametrize(
    ("payload", "reason"),
    [
        (b"\x92\x01\x02", "fields"),  # SetPose with 2 fields
        (b"\x81\xa1a\x01", "not an array"),  # a map
        (b"\x94\xa1x\x00\x00\xc2", "float"),  # a str where delta belongs
        (b"\x94\xca\x41\x20\x00\x00\x00\x00\xc2", "delta"),  # delta = 10 rad, out of range
        (b"\x94\x00\x00\x00\x01", "saturate"),  # 1 is not a bool
        (b"\x94\x00\x00\x00\xc2\xc0", "msgpack"),  # trailing byte
        (b"\xc1", "msgpack"),  # reserved msgpack byte
    ],
)
def test_bad_body_is_typed(payload: bytes, reason: str) -> None:
    (err,) = fp.Decoder().feed(_frame(fp.SetPose.TYPE, payload))
    assert isinstance(err, fp.BadBody), err
    assert reason in err.reason
    assert fp.nack_for_error(err, src=fp.HOST).body == fp.Nack(
        fp.SetPose.TYPE, fp.NackCode.BAD_BODY, 2, 0
    )


def test_crc_truncated_cobs_errors_counted_by_kind() -> None:
    good = bytearray(fp.encode(examples()[8]))
    good[5] ^= 0x10
    d = fp.Decoder()
    out = d.feed(bytes(good) + cobs_encode(b"\x01\x02\x03") + b"\x00" + b"\x09\x01\x00")
    assert [type(x) for x in out] == [fp.CrcError, fp.TruncatedError, fp.CobsError]
    assert (d.counters["crc"], d.counters["truncated"], d.counters["cobs"]) == (1, 1, 1)
    assert d.error_counts() == (1, 0, 1, 1, 0, 0, 0, 0)
    assert isinstance(out[0], fp.CrcError)
    assert out[0].expected != out[0].got


def test_empty_frames_are_idle_fill() -> None:
    d = fp.Decoder()
    assert d.feed(b"\x00\x00\x00" + fp.encode(examples()[4]) + b"\x00") == [examples()[4]]
    assert d.errors == 0


def test_floats_quantised_at_construction() -> None:
    p = fp.SetPose(0.1, math.pi / 12, 90.123456789)
    assert p.delta == f32(0.1)
    assert p.phi == f32(math.pi / 12)
    assert p.r == f32(90.123456789)
    assert fp.SetPose(math.pi, 0, 0).delta == f32(math.pi)  # edge of the range is valid
    (m,) = fp.Decoder().feed(fp.encode(_msg(p)))
    assert isinstance(m, fp.Message)
    assert m.body == p


@pytest.mark.parametrize(
    ("build", "field"),
    [
        (lambda: fp.SetPose(4.0, 0, 90), "delta"),
        (lambda: fp.SetPose(0, -0.1, 90), "phi"),
        (lambda: fp.SetPose(0, 0, math.nan), "r"),
        (lambda: fp.SetPose(0, 0, 10**400), "r"),
        (lambda: fp.SetJointAngles((0.1, 0.2, 10**400)), "theta"),
        (lambda: fp.SetJointAngles((0.1, 0.2, math.inf)), "theta"),
        (lambda: fp.SetPose(0, 0, "90"), "r"),  # type: ignore[arg-type]
        (lambda: fp.SetPose(0, 0, 90, 1), "saturate"),  # type: ignore[arg-type]
        (lambda: fp.SetJointAngles((0.1, 0.2)), "theta"),  # type: ignore[arg-type]
        (lambda: fp.SetCalibration((0, 0, 1 << 14)), "zero"),
        (lambda: fp.Nack(1, 99), "code"),  # type: ignore[arg-type]
        (lambda: fp.Info("x" * 25, 1, 0, b""), "firmware"),
        (lambda: fp.Ping(-1), "nonce"),
        (lambda: fp.Message(fp.Ping(), seq=70000, src=0, dst=0), "seq"),
        (lambda: fp.Message(fp.Ping(), seq=0, src=0, dst=0, hops=256), "hops"),
        (lambda: fp.Message("ping", seq=0, src=0, dst=0), "body"),  # type: ignore[arg-type]
    ],
)
def test_construction_validates(build: object, field: str) -> None:
    with pytest.raises(fp.MessageValueError) as e:
        build()  # type: ignore[operator]
    assert e.value.field == field
    assert "expected" in str(e.value)


def test_reply_helpers() -> None:
    req = fp.Message(fp.SetJointAngles((0.1, 0.2, 0.3)), seq=300, src=fp.HOST, dst=T12, hops=4)
    ack = req.ack(src=T12)
    assert (ack.dst, ack.seq, ack.src, ack.hops, ack.flags) == (
        fp.HOST,
        300,
        T12,
        0,
        fp.Flags.RESPONSE,
    )
    assert ack.body == fp.Ack(fp.SetJointAngles.TYPE, 4)
    nack = req.nack(fp.NackCode.JOINT_LIMIT, src=T12, detail=2)
    assert nack.body == fp.Nack(fp.SetJointAngles.TYPE, fp.NackCode.JOINT_LIMIT, 4, 2)
    assert req.forwarded().hops == 5
    assert fp.outgoing(req, fp.Port.USB) is req
    assert fp.outgoing(req, fp.Port.E).hops == 5


def test_schema_tag_depends_on_field_layout() -> None:
    same = type("Ping", (Body,), {"TYPE": 0x05, "FIELDS": fp.Ping.FIELDS})
    wider = type("Ping", (Body,), {"TYPE": 0x05, "FIELDS": fp.Pong.FIELDS})
    renamed = type("Echo", (Body,), {"TYPE": 0x05, "FIELDS": fp.Ping.FIELDS})
    assert schema_tag(same) == SCHEMA_TAGS[0x05]
    assert schema_tag(wider) != SCHEMA_TAGS[0x05]
    assert schema_tag(renamed) != SCHEMA_TAGS[0x05]


@given(st.binary(max_size=600))
def test_cobs_round_trip(data: bytes) -> None:
    enc = cobs_encode(data)
    assert 0 not in enc
    assert len(enc) <= len(data) + len(data) // 254 + 1
    assert cobs_decode(enc) == data


def test_cobs_known_vectors() -> None:
    # Wikipedia's COBS examples.
    assert cobs_encode(b"\x00") == b"\x01\x01"
    assert cobs_encode(b"\x11\x22\x00\x33") == b"\x03\x11\x22\x02\x33"
    assert cobs_encode(bytes(range(1, 255))) == b"\xff" + bytes(range(1, 255))
    assert cobs_encode(bytes(range(0, 255))) == b"\x01\xff" + bytes(range(1, 255))
    assert cobs_encode(bytes(range(1, 256))) == b"\xff" + bytes(range(1, 255)) + b"\x02\xff"


def test_decode_frame_never_raises_on_cobs_edge_cases() -> None:
    for frame in (b"\x01", b"\xff", b"\x05\x01", b"\x02\x01\x01"):
        assert isinstance(decode_frame(frame), fp.ProtocolError)


def test_assign_direction_must_be_cardinal() -> None:
    with pytest.raises(fp.MessageValueError) as e:
        fp.Assign(fp.Port.USB, 0, 0)
    assert e.value.field == "direction"
    assert fp.Assign(1, 0, 0).direction is fp.Port.E  # type: ignore[arg-type]


def test_decoder_accepts_bytearray_and_memoryview() -> None:
    frame = fp.encode(examples()[4])
    d = fp.Decoder()
    assert d.feed(bytearray(frame)) == [examples()[4]]
    assert d.feed(memoryview(frame)) == [examples()[4]]
