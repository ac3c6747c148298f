"""Frame surgery (codec.with_hops) and the received frame's length (Message.frame_len)."""

from __future__ import annotations

import dataclasses

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from protocol_strategies import message_strategy

import firmware_proto as fp
from firmware_proto.cobs import cobs_decode, cobs_encode
from firmware_proto.codec import decode_frame, with_hops
from firmware_proto.examples import examples
from firmware_proto.header import HOPS_OFFSET

_HOPS = st.integers(0, 255)


@given(msg=message_strategy(), hops=_HOPS)
@settings(max_examples=300)
def test_with_hops_equals_decode_replace_encode(msg: fp.Message, hops: int) -> None:
    frame = fp.encode(msg)
    (decoded,) = fp.Decoder().feed(frame)
    assert isinstance(decoded, fp.Message)
    expected = fp.encode(dataclasses.replace(decoded, hops=hops))
    assert with_hops(frame, hops) == expected


@given(
    version=st.integers(0, 255),
    type_id=st.integers(0, 255),
    schema=st.integers(0, 255),
    flags=st.integers(0, 255),
    seq=st.integers(0, 0xFFFF),
    src=st.integers(0, 0xFFFF),
    dst=st.integers(0, 0xFFFF),
    hop_limit=st.integers(0, 255),
    old=_HOPS,
    new=_HOPS,
    payload=st.binary(min_size=1, max_size=300),
)
def test_with_hops_changes_only_hops_in_frames_we_cannot_decode(
    version: int,
    type_id: int,
    schema: int,
    flags: int,
    seq: int,
    src: int,
    dst: int,
    hop_limit: int,
    old: int,
    new: int,
    payload: bytes,
) -> None:
    """Another version, an unknown type or schema: the header is rewritten on the bytes."""

    def header(hops: int) -> fp.Header:
        return fp.Header(version, type_id, schema, flags, seq, src, dst, hops, hop_limit)

    frame = fp.encode_frame(header(old), payload)
    out = with_hops(frame, new)
    assert out == fp.encode_frame(header(new), payload)
    assert out[-1] == 0
    assert 0 not in out[:-1]
    assert fp.Header.unpack(cobs_decode(out[:-1])).hops == new


def test_hops_offset_is_the_header_hops_byte() -> None:
    raw = fp.Header(1, 2, 3, 4, 5, 6, 7, 0xA5, 9).pack()
    assert raw[HOPS_OFFSET] == 0xA5
    assert fp.Header.unpack(raw).hops == 0xA5


def test_with_hops_keeps_the_frame_when_hops_is_unchanged() -> None:
    frame = fp.encode(examples()[4])
    assert with_hops(frame, examples()[4].hops) == frame


def test_with_hops_refuses_frames_that_are_not_intact() -> None:
    frame = fp.encode(examples()[4])
    raw = bytearray(cobs_decode(frame[:-1]))
    raw[HOPS_OFFSET + 1] ^= 0x01  # a flipped bit: the CRC no longer matches
    noisy = cobs_encode(bytes(raw)) + b"\x00"
    with pytest.raises(fp.CrcError):
        with_hops(noisy, 3)  # recomputing the CRC would launder noise into a frame
    with pytest.raises(fp.CobsError):
        with_hops(b"\x05\x01\x00", 1)
    with pytest.raises(fp.TruncatedError):
        with_hops(cobs_encode(b"\x01" * 8) + b"\x00", 1)
    with pytest.raises(ValueError, match="ending in 0x00"):
        with_hops(frame[:-1], 1)
    with pytest.raises(ValueError, match="ending in 0x00"):
        with_hops(b"", 1)
    for bad in (-1, 256):
        with pytest.raises(ValueError, match=r"hops must be an int in 0\.\.255"):
            with_hops(frame, bad)


@given(msgs=st.lists(message_strategy(), min_size=1, max_size=5), split=st.integers(1, 40))
@settings(max_examples=100)
def test_decoded_messages_carry_their_frame_length(msgs: list[fp.Message], split: int) -> None:
    frames = [fp.encode(msg) for msg in msgs]
    stream = b"".join(frames)
    decoder = fp.Decoder()
    out: list[fp.Message | fp.ProtocolError] = []
    for k in range(0, len(stream), split):
        out += decoder.feed(stream[k : k + split])
    assert out == msgs
    assert [x.frame_len for x in out if isinstance(x, fp.Message)] == [len(f) for f in frames]
    whole = fp.Decoder().feed(frames[0])  # the one-frame fast path
    assert isinstance(whole[0], fp.Message)
    assert whole[0].frame_len == len(frames[0])


def test_frame_len_is_not_part_of_the_message() -> None:
    local = examples()[4]
    frame = fp.encode(local)
    received = decode_frame(frame[:-1])
    assert isinstance(received, fp.Message)
    assert (local.frame_len, received.frame_len) == (0, len(frame))
    assert received == local
    assert hash(received) == hash(local)
    assert repr(received) == repr(local)
    assert "frame_len" not in repr(received)
    # Anything built from a received message is built locally.
    assert received.forwarded().frame_len == 0
    assert dataclasses.replace(received, seq=9).frame_len == 0
    with pytest.raises(TypeError):
        fp.Message(local.body, seq=1, src=0, dst=0, frame_len=5)  # type: ignore[call-arg]
