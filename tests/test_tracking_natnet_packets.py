"""NatNet packet parser and encoder: round trips, golden bytes, truncation, fuzz."""

from __future__ import annotations

import contextlib
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tilenet.tracking.errors import NatNetParseError
from tilenet.tracking.natnet_packets import (
    NAT_FRAMEOFDATA,
    NAT_KEEPALIVE,
    AnalogDevice,
    Asset,
    FrameOfData,
    LabeledMarker,
    MarkerSet,
    OtherMessage,
    RigidBody,
    ServerInfo,
    Skeleton,
    encode_connect,
    encode_frame_of_data,
    encode_keepalive,
    encode_packet,
    encode_server_info,
    parse_packet,
)

VERSIONS = [(3, 0), (3, 1), (4, 0), (4, 1)]

f32 = st.floats(width=32, allow_nan=False)
i32 = st.integers(-(2**31), 2**31 - 1)
i16 = st.integers(-(2**15), 2**15 - 1)
u32 = st.integers(0, 2**32 - 1)
u64 = st.integers(0, 2**64 - 1)
vec3 = st.tuples(f32, f32, f32)
bodies = st.builds(RigidBody, i32, vec3, st.tuples(f32, f32, f32, f32), f32, i16)
labeled = st.builds(LabeledMarker, i32, vec3, f32, i16, f32)
analog = st.builds(
    AnalogDevice, i32, st.lists(st.lists(f32, max_size=3).map(tuple), max_size=3).map(tuple)
)
names = st.text(st.characters(blacklist_characters="\x00", codec="utf-8"), max_size=12)


def tup(strategy: st.SearchStrategy[object], n: int = 3) -> st.SearchStrategy[tuple[object, ...]]:
    return st.lists(strategy, max_size=n).map(tuple)


frames_41 = st.builds(
    FrameOfData,
    frame_number=i32,
    marker_sets=tup(st.builds(MarkerSet, names, tup(vec3))),
    unlabeled_markers=tup(vec3),
    rigid_bodies=tup(bodies, 4),
    skeletons=tup(st.builds(Skeleton, i32, tup(bodies))),
    assets=tup(st.builds(Asset, i32, tup(bodies), tup(labeled))),
    labeled_markers=tup(labeled),
    force_plates=tup(analog, 2),
    devices=tup(analog, 2),
    timecode=u32,
    timecode_sub=u32,
    timestamp=st.floats(allow_nan=False),
    stamp_camera_mid_exposure=u64,
    stamp_data_received=u64,
    stamp_transmit=u64,
    precision_timestamp_s=u32,
    precision_timestamp_frac=u32,
    params=i16,
)


def _for_version(frame: FrameOfData, version: tuple[int, int]) -> FrameOfData:
    """What survives a round trip in ``version``'s layout."""
    if version >= (4, 1):
        return frame
    from dataclasses import replace

    return replace(frame, assets=(), precision_timestamp_s=0, precision_timestamp_frac=0)


@pytest.mark.parametrize("version", VERSIONS)
@given(frame=frames_41)
@settings(max_examples=60)
def test_frame_round_trip(version: tuple[int, int], frame: FrameOfData) -> None:
    frame = _for_version(frame, version)
    packet = encode_frame_of_data(frame, version)
    assert parse_packet(packet, version) == frame
    # Trailing bytes after the declared payload are not ours to judge.
    assert parse_packet(packet + b"\xff\x00junk", version) == frame


def _simple_frame() -> FrameOfData:
    return FrameOfData(
        frame_number=42,
        rigid_bodies=(RigidBody(7, (0.5, 0.25, -1.0), (0.0, 0.0, 0.0, 1.0), 0.001, 1),),
        timestamp=12.5,
        params=0,
    )


def test_golden_bytes_v30() -> None:
    # Built by hand from the layout table, independently of the encoder.
    payload = struct.pack("<i", 42)
    payload += struct.pack("<i", 0)  # marker sets
    payload += struct.pack("<i", 0)  # unlabeled
    payload += struct.pack("<i", 1) + struct.pack(
        "<i3f4ffh", 7, 0.5, 0.25, -1.0, 0, 0, 0, 1, 0.001, 1
    )
    payload += struct.pack("<i", 0)  # skeletons
    payload += struct.pack("<i", 0)  # labeled markers
    payload += struct.pack("<i", 0)  # force plates
    payload += struct.pack("<i", 0)  # devices
    payload += struct.pack("<IIdQQQh", 0, 0, 12.5, 0, 0, 0, 0)
    golden = struct.pack("<HH", NAT_FRAMEOFDATA, len(payload) + 4) + payload + struct.pack("<i", 0)
    assert encode_frame_of_data(_simple_frame(), (3, 0)) == golden
    parsed = parse_packet(golden, (3, 0))
    assert isinstance(parsed, FrameOfData)
    body = parsed.rigid_body(7)
    assert body is not None
    assert body.tracking_valid
    assert body.position == (0.5, 0.25, -1.0)
    assert parsed.timestamp == 12.5


def test_golden_v41_has_section_sizes() -> None:
    packet = encode_frame_of_data(_simple_frame(), (4, 1))
    # frame number, then marker-set count 0 and its size 0, unlabeled 0/0, rigid bodies 1/38
    assert packet[4:8] == struct.pack("<i", 42)
    assert packet[8:24] == struct.pack("<4i", 0, 0, 0, 0)
    assert packet[24:32] == struct.pack("<ii", 1, 38)


@pytest.mark.parametrize("with_end_tag", [True, False])
def test_v41_suffix_without_precision_timestamp(with_end_tag: bool) -> None:
    frame = _simple_frame()
    full = encode_frame_of_data(frame, (4, 1))
    tail = 8 + 2 + 4  # precision s + frac, params, end tag
    payload = full[4:-tail] + struct.pack("<h", 3) + (struct.pack("<i", 0) if with_end_tag else b"")
    parsed = parse_packet(encode_packet(NAT_FRAMEOFDATA, payload), (4, 1))
    assert isinstance(parsed, FrameOfData)
    assert parsed.params == 3
    assert parsed.precision_timestamp_s == 0
    assert parsed.rigid_bodies == parse_packet(full, (4, 1)).rigid_bodies  # type: ignore[union-attr]


def test_tracking_flag_is_bit_zero() -> None:
    assert RigidBody(1, (0, 0, 0), params=0b1).tracking_valid
    assert not RigidBody(1, (0, 0, 0), params=0b10).tracking_valid
    assert RigidBody(1, (0, 0, 0), params=-1).tracking_valid


@pytest.mark.parametrize("version", VERSIONS)
def test_every_truncation_raises_parse_error(version: tuple[int, int]) -> None:
    frame = FrameOfData(
        3,
        marker_sets=(MarkerSet("puck", ((1.0, 2.0, 3.0),)),),
        rigid_bodies=(RigidBody(1, (1.0, 2.0, 3.0)),),
        labeled_markers=(LabeledMarker(5, (0.0, 1.0, 2.0)),),
        force_plates=(AnalogDevice(2, ((1.0, 2.0),)),),
    )
    packet = encode_frame_of_data(frame, version)
    # The end tag is optional, and a 4.1 suffix may lack its precision timestamp,
    # so cuts only up to the start of those are certain truncations.
    certain = len(packet) - (14 if version >= (4, 1) else 4)
    for cut in range(certain):
        with pytest.raises(NatNetParseError):
            parse_packet(packet[:cut], version)
        # Same bytes with an honest header: the payload itself is short.
        short = struct.pack("<HH", NAT_FRAMEOFDATA, cut - 4) + packet[4:cut] if cut >= 4 else b""
        if cut >= 4:
            with pytest.raises(NatNetParseError):
                parse_packet(short, version)


def test_huge_count_is_rejected_without_allocating() -> None:
    payload = struct.pack("<ii", 1, 2**31 - 1)  # frame 1, 2³¹−1 marker sets
    with pytest.raises(NatNetParseError) as info:
        parse_packet(encode_packet(NAT_FRAMEOFDATA, payload), (3, 0))
    assert info.value.section == "marker sets count"
    assert info.value.offset == 8


def test_negative_count_is_rejected() -> None:
    payload = struct.pack("<iii", 1, 0, -5)
    with pytest.raises(NatNetParseError, match="unlabeled markers count"):
        parse_packet(encode_packet(NAT_FRAMEOFDATA, payload), (3, 0))


def test_section_size_mismatch_is_an_error() -> None:
    packet = bytearray(encode_frame_of_data(_simple_frame(), (4, 1)))
    struct.pack_into("<i", packet, 28, 37)  # rigid-body section size: 38 → 37
    with pytest.raises(NatNetParseError, match="rigid bodies size"):
        parse_packet(bytes(packet), (4, 1))


def test_marker_set_name_without_nul() -> None:
    payload = struct.pack("<ii", 1, 1) + b"abcdef"
    with pytest.raises(NatNetParseError, match="NUL"):
        parse_packet(encode_packet(NAT_FRAMEOFDATA, payload), (3, 0))


def test_invalid_utf8_name_is_replaced_not_raised() -> None:
    frame = FrameOfData(1, marker_sets=(MarkerSet("x", ()),))
    packet = bytearray(encode_frame_of_data(frame, (3, 0)))
    packet[12] = 0xFF  # the name's only byte
    parsed = parse_packet(bytes(packet), (3, 0))
    assert isinstance(parsed, FrameOfData)
    assert parsed.marker_sets[0].name == "\ufffd"


def test_server_info_round_trip() -> None:
    info = ServerInfo("Motive", (3, 1, 0, 0), (4, 1, 0, 0), 1511, True, (239, 255, 42, 99))
    assert parse_packet(encode_server_info(info)) == info
    bare = ServerInfo("Motive", (2, 3, 0, 0), (3, 1, 0, 0))
    parsed = parse_packet(encode_server_info(bare))
    assert parsed == bare
    assert isinstance(parsed, ServerInfo)
    assert parsed.stream_version == (3, 1)


def test_commands() -> None:
    assert encode_keepalive() == struct.pack("<HH", NAT_KEEPALIVE, 0)
    connect = encode_connect()
    assert connect[:4] == struct.pack("<HH", 0, 5)
    assert connect[4:] == b"Ping\x00"
    assert parse_packet(connect) == OtherMessage(0, b"Ping\x00")


def test_unsupported_version_is_a_value_error() -> None:
    with pytest.raises(ValueError, match="version"):
        parse_packet(b"\x07\x00\x00\x00", (2, 9))


@given(data=st.binary(max_size=600))
@settings(max_examples=2000)
def test_fuzz_any_bytes_parse_or_raise_parse_error(data: bytes) -> None:
    for version in VERSIONS:
        with contextlib.suppress(NatNetParseError):
            assert isinstance(parse_packet(data, version), FrameOfData | ServerInfo | OtherMessage)


@given(frame=frames_41, flips=st.lists(st.tuples(st.integers(0, 10_000), st.integers(0, 255))))
@settings(max_examples=250)
def test_fuzz_mutated_frames_parse_or_raise_parse_error(
    frame: FrameOfData, flips: list[tuple[int, int]]
) -> None:
    packet = bytearray(encode_frame_of_data(frame, (4, 1)))
    for where, value in flips:
        packet[where % len(packet)] = value
    for version in VERSIONS:
        with contextlib.suppress(NatNetParseError):
            parsed = parse_packet(bytes(packet), version)
            assert isinstance(parsed, FrameOfData | ServerInfo | OtherMessage)
