"""NatNet packet parser and encoder: round trips, golden bytes, truncation, fuzz.

Real Motive traffic is in test_tracking_natnet_captures.py; these are the
synthetic cases: every version's layout round-tripped, hand-built bytes, and
the rule that anything either parses or raises NatNetParseError.
"""

from __future__ import annotations

import contextlib
import struct

import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from tilenet.tracking.errors import NatNetParseError
from tilenet.tracking.natnet_frame import (
    project_frame,
)
from tilenet.tracking.natnet_packets import (
    CONNECT_PAYLOAD_BYTES,
    encode_connect,
    encode_echo_response,
    encode_frame_of_data,
    encode_keepalive,
    encode_packet,
    encode_request,
    encode_response,
    encode_server_info,
    parse_packet,
)
from tilenet.tracking.natnet_types import (
    NAT_CONNECT,
    NAT_ECHORESPONSE,
    NAT_FRAMEOFDATA,
    NAT_KEEPALIVE,
    NAT_REQUEST,
    NAT_RESPONSE,
    AnalogDevice,
    Asset,
    CommandResponse,
    FrameOfData,
    LabeledMarker,
    MarkerSet,
    OtherMessage,
    RigidBody,
    ServerInfo,
    Skeleton,
    frame_layout,
)

#: Every layout change: 2.1 skeletons, 2.3 labeled markers, 2.6 params and an f32
#: timestamp, 2.7 an f64 one, 2.9 force plates, 2.11 devices, 3.0 no body markers,
#: residuals and clock stamps, 4.1 section sizes, assets, precision timestamp.
VERSIONS = [
    (2, 0),
    (2, 3),
    (2, 5),
    (2, 6),
    (2, 7),
    (2, 9),
    (2, 11),
    (3, 0),
    (3, 1),
    (4, 0),
    (4, 1),
    (4, 2),
]
#: The fuzz tests' versions: the old four and the 2.x layouts of real Motive 1.x.
FUZZ_VERSIONS = [(2, 5), (2, 6), (2, 9), (2, 11), (3, 0), (3, 1), (4, 0), (4, 1)]
MESSAGES = FrameOfData | ServerInfo | CommandResponse | OtherMessage

f32 = st.floats(width=32, allow_nan=False)
i32 = st.integers(-(2**31), 2**31 - 1)
i16 = st.integers(-(2**15), 2**15 - 1)
u32 = st.integers(0, 2**32 - 1)
u64 = st.integers(0, 2**64 - 1)
vec3 = st.tuples(f32, f32, f32)
quat = st.tuples(f32, f32, f32, f32)
plain_bodies = st.builds(RigidBody, i32, vec3, quat, f32, i16)


@st.composite
def _bodies_with_markers(draw: st.DrawFn) -> RigidBody:
    """NatNet < 3.0 bodies list their markers (later layouts drop them)."""
    n = draw(st.integers(0, 3))
    return RigidBody(
        draw(i32),
        draw(vec3),
        draw(quat),
        draw(f32),
        draw(i16),
        tuple(draw(vec3) for _ in range(n)),
        tuple(draw(i32) for _ in range(n)),
        tuple(draw(f32) for _ in range(n)),
    )


bodies = st.one_of(plain_bodies, _bodies_with_markers())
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
    assets=tup(st.builds(Asset, i32, tup(plain_bodies), tup(labeled))),
    labeled_markers=tup(labeled),
    force_plates=tup(analog, 2),
    devices=tup(analog, 2),
    software_latency=f32,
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


@pytest.mark.parametrize("version", VERSIONS)
@given(frame=frames_41)
@settings(max_examples=60)
def test_frame_round_trip(version: tuple[int, int], frame: FrameOfData) -> None:
    if frame_layout(version).timestamp_bytes == 4:
        assume(abs(frame.timestamp) < 3.4e38)  # NatNet 2.6's timestamp is an f32
    expected = project_frame(frame, version)
    packet = encode_frame_of_data(frame, version)
    assert parse_packet(packet, version) == expected
    # Trailing bytes after the declared payload are not ours to judge.
    assert parse_packet(packet + b"\xff\x00junk", version) == expected
    # A frame already in the version's shape comes back unchanged.
    assert project_frame(expected, version) == expected


def test_project_frame_keeps_only_what_a_version_has() -> None:
    body = RigidBody(
        1,
        (1.0, 2.0, 3.0),
        params=0,
        markers=((1.0, 1.0, 1.0),),
        marker_ids=(5,),
        marker_sizes=(0.5,),
    )
    frame = FrameOfData(1, rigid_bodies=(body,), timestamp=1.25, precision_timestamp_s=9, params=3)
    old = project_frame(frame, (2, 5))
    assert old.rigid_bodies[0].markers == ((1.0, 1.0, 1.0),)
    assert old.rigid_bodies[0].tracking_valid  # no params before 2.6: counted as tracked
    assert (old.timestamp, old.params, old.precision_timestamp_s) == (0.0, 0, 0)
    new = project_frame(frame, (4, 1))
    assert new.rigid_bodies[0].markers == ()
    assert not new.rigid_bodies[0].tracking_valid
    assert (new.timestamp, new.params, new.precision_timestamp_s) == (1.25, 3, 9)
    with pytest.raises(ValueError, match="one length"):
        encode_frame_of_data(
            FrameOfData(1, rigid_bodies=(RigidBody(1, (0, 0, 0), markers=((0, 0, 0),)),)), (2, 9)
        )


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
def test_v41_suffix_without_precision_timestamp_is_refused(with_end_tag: bool) -> None:
    # The SDK's PacketClient.cpp reads the precision timestamp in every 4.1 frame; a
    # frame without it is short (it was once read with wrong params and timestamps).
    frame = _simple_frame()
    full = encode_frame_of_data(frame, (4, 1))
    tail = 8 + 2 + 4  # precision s + frac, params, end tag
    payload = full[4:-tail] + struct.pack("<h", 3) + (struct.pack("<i", 0) if with_end_tag else b"")
    with pytest.raises(NatNetParseError, match="suffix"):
        parse_packet(encode_packet(NAT_FRAMEOFDATA, payload), (4, 1))
    whole = parse_packet(full, (4, 1))
    assert isinstance(whole, FrameOfData)
    assert whole.rigid_body(7) is not None


def test_v40_has_no_precision_timestamp_and_v41_always_has_one() -> None:
    frame = _simple_frame()
    v40 = encode_frame_of_data(frame, (4, 0))
    assert v40 == encode_frame_of_data(frame, (3, 0))  # 4.0 changed nothing in the frame
    v41 = encode_frame_of_data(frame, (4, 1))
    assert len(v41) == len(v40) + 8 * 4 + 4 + 8  # 8 section sizes, assets count, precision
    # 4.0 bytes with the 8 precision bytes in (the 4.1 PythonClient's reading) are refused.
    padded = v40[4:-6] + struct.pack("<II", 7, 8) + v40[-6:]
    with pytest.raises(NatNetParseError, match="end of frame"):
        parse_packet(encode_packet(NAT_FRAMEOFDATA, padded), (4, 0))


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
    # Every field the version has is required, the end-of-data tag included.
    for cut in range(len(packet)):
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
    info = ServerInfo(
        "Motive",
        (3, 1, 0, 0),
        (4, 1, 0, 0),
        1511,
        True,
        (239, 255, 42, 99),
        high_resolution_clock_frequency=10_000_000,
    )
    assert parse_packet(encode_server_info(info)) == info
    bare = ServerInfo("Motive", (2, 3, 0, 0), (3, 1, 0, 0))
    parsed = parse_packet(encode_server_info(bare))
    assert parsed == bare
    assert isinstance(parsed, ServerInfo)
    assert parsed.stream_version == (3, 1)


def test_server_info_layout_is_sender_server() -> None:
    # NatNetTypes.h sSender_Server: sSender (264), u64 clock, u16 port, bool, u8[4] group.
    info = ServerInfo(
        "Motive", (2, 1, 0, 0), (3, 0, 0, 0), 1511, False, (239, 255, 42, 99), 3312787
    )
    packet = encode_server_info(info)
    assert struct.unpack_from("<HH", packet) == (1, 279)
    assert packet[4:11] == b"Motive\x00"
    assert packet[260:268] == bytes([2, 1, 0, 0, 3, 0, 0, 0])
    assert struct.unpack_from("<QHB4B", packet, 268) == (3312787, 1511, 0, 239, 255, 42, 99)
    # A unicast server comes out unicast whatever its clock frequency.
    parsed = parse_packet(packet)
    assert isinstance(parsed, ServerInfo)
    assert (parsed.multicast, parsed.data_port) == (False, 1511)
    # Connection info cut short is refused; bytes after it are a later addition.
    for cut in range(265, 279):
        with pytest.raises(NatNetParseError, match="connection info"):
            parse_packet(encode_packet(1, packet[4 : 4 + cut]))
    assert parse_packet(encode_packet(1, packet[4:] + b"\x01\x02")) == parsed


def test_connect_is_sent_as_packet_client_sends_it() -> None:
    connect = encode_connect()
    # sizeof(sSender) + sizeof(sConnectionOptions) + 4, as PacketClient.cpp's main() sends.
    assert CONNECT_PAYLOAD_BYTES == 264 + 5 + 4
    assert struct.unpack_from("<HH", connect) == (NAT_CONNECT, CONNECT_PAYLOAD_BYTES)
    assert connect[4:] == bytes(CONNECT_PAYLOAD_BYTES)  # zeroed sender; bitstream 0.0.0.0
    assert encode_connect((4, 1, 0, 0))[4 + 264 : 4 + 269] == bytes([0, 4, 1, 0, 0])
    assert parse_packet(connect) == OtherMessage(NAT_CONNECT, bytes(CONNECT_PAYLOAD_BYTES))


def test_commands() -> None:
    assert encode_keepalive() == struct.pack("<HH", NAT_KEEPALIVE, 0)
    assert encode_request("Bitstream") == struct.pack("<HH", NAT_REQUEST, 10) + b"Bitstream\x00"
    with pytest.raises(ValueError, match="NUL"):
        encode_request("a\x00b")
    reply = parse_packet(encode_response(CommandResponse(text="Bitstream,4.1.0.0")))
    assert reply == CommandResponse(text="Bitstream,4.1.0.0")
    assert isinstance(reply, CommandResponse)
    assert reply.bitstream_version == (4, 1)
    packet = encode_response(CommandResponse(code=-1))
    assert struct.unpack_from("<HHi", packet) == (NAT_RESPONSE, 4, -1)
    assert parse_packet(packet) == CommandResponse(code=-1)
    assert CommandResponse(text="Bitstream,x.1").bitstream_version is None
    assert CommandResponse(text="FrameRate,120").bitstream_version is None
    echo = encode_echo_response(0x109A664E, 0x149CDE48504)
    assert echo == struct.pack("<HHQQ", NAT_ECHORESPONSE, 16, 0x109A664E, 0x149CDE48504)


@pytest.mark.parametrize("version", [(1, 9), (5, 0), (4, 256), (3,)])
def test_unsupported_version_is_a_value_error(version: tuple[int, ...]) -> None:
    with pytest.raises(ValueError, match="version"):
        parse_packet(b"\x07\x00\x00\x00", version)  # type: ignore[arg-type]


def test_a_frame_without_a_version_is_a_parse_error() -> None:
    with pytest.raises(NatNetParseError, match="known stream version"):
        parse_packet(encode_frame_of_data(_simple_frame(), (3, 0)), None)


@given(data=st.binary(max_size=600))
@settings(max_examples=2000)
def test_fuzz_any_bytes_parse_or_raise_parse_error(data: bytes) -> None:
    for version in FUZZ_VERSIONS:
        with contextlib.suppress(NatNetParseError):
            assert isinstance(parse_packet(data, version), MESSAGES)


@given(frame=frames_41, flips=st.lists(st.tuples(st.integers(0, 10_000), st.integers(0, 255))))
@settings(max_examples=250)
def test_fuzz_mutated_frames_parse_or_raise_parse_error(
    frame: FrameOfData, flips: list[tuple[int, int]]
) -> None:
    packet = bytearray(encode_frame_of_data(frame, (4, 1)))
    for where, value in flips:
        packet[where % len(packet)] = value
    for version in FUZZ_VERSIONS:
        with contextlib.suppress(NatNetParseError):
            parsed = parse_packet(bytes(packet), version)
            assert isinstance(parsed, MESSAGES)
