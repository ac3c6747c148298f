"""Version learning on the NatNet command channel, without sockets (NatNetSession)."""

from __future__ import annotations

import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tilenet.tracking.errors import NatNetParseError
from tilenet.tracking.natnet_packets import (
    encode_frame_of_data,
    encode_packet,
    encode_response,
    encode_server_info,
)
from tilenet.tracking.natnet_session import BITSTREAM_ATTEMPTS, NatNetSession, SkippedFrame
from tilenet.tracking.natnet_types import (
    FRAME_PARAM_BITSTREAM_CHANGED,
    NAT_CONNECT,
    NAT_KEEPALIVE,
    NAT_REQUEST,
    NAT_UNRECOGNIZED_REQUEST,
    CommandResponse,
    FrameOfData,
    RigidBody,
    ServerInfo,
)

MOTIVE = "192.168.0.106"


def info(version: tuple[int, int]) -> bytes:
    return encode_server_info(
        ServerInfo("Motive", (2, 1, 0, 0), (*version, 0, 0), 1511, True, (239, 255, 42, 99), 10**7)
    )


def frame(version: tuple[int, int], *, params: int = 0, number: int = 1) -> bytes:
    body = RigidBody(2, (0.1, 0.2, 0.3))
    return encode_frame_of_data(FrameOfData(number, rigid_bodies=(body,), params=params), version)


def kinds(packets: list[bytes]) -> list[int]:
    return [struct.unpack_from("<H", p)[0] for p in packets]


def session(**kw: object) -> NatNetSession:
    base: dict[str, object] = {"host": MOTIVE, "command_port": 1510, "unicast": False}
    base.update(kw)
    return NatNetSession(**base)  # type: ignore[arg-type]


def test_connects_until_answered_then_parses_with_the_servers_version() -> None:
    s = session(retry_s=1.0)
    assert s.command_target == (MOTIVE, 1510)
    out, next_poll = s.poll(0.0)
    assert kinds(out) == [NAT_CONNECT]
    assert next_poll == 1.0
    assert s.poll(0.5)[0] == []  # not yet due
    assert kinds(s.poll(1.0)[0]) == [NAT_CONNECT]  # unanswered: again
    assert s.receive(frame((3, 0)), MOTIVE) == SkippedFrame("version unknown")
    assert isinstance(s.receive(info((3, 0)), MOTIVE), ServerInfo)
    assert (s.version, s.handshake_pending, s.handshakes) == ((3, 0), False, 1)
    parsed = s.receive(frame((3, 0)), MOTIVE)
    assert isinstance(parsed, FrameOfData)
    assert parsed.rigid_body(2) is not None
    assert s.poll(5.0)[0] == []  # multicast: nothing more to send


def test_without_a_host_the_server_is_the_sender_of_the_first_frame() -> None:
    s = session(host=None)
    assert s.poll(0.0) == ([], 1.0)  # nowhere to send yet
    assert s.host is None
    assert s.receive(frame((4, 1)), MOTIVE) == SkippedFrame("version unknown")
    assert s.command_target == (MOTIVE, 1510)
    assert kinds(s.poll(0.1)[0]) == [NAT_CONNECT]


def test_assumed_version_is_used_until_the_server_states_its_own() -> None:
    s = session(assumed_version=(4, 1))
    assert isinstance(s.receive(frame((4, 1)), MOTIVE), FrameOfData)
    with pytest.raises(NatNetParseError):  # a 3.0 frame read as 4.1
        s.receive(frame((3, 0)), MOTIVE)
    assert kinds(s.poll(0.0)[0]) == [NAT_CONNECT]  # it connects all the same
    s.receive(info((3, 0)), MOTIVE)
    assert s.version == (3, 0)  # the server wins
    assert isinstance(s.receive(frame((3, 0)), MOTIVE), FrameOfData)


def test_natnet4_server_is_asked_for_its_bitstream() -> None:
    s = session(retry_s=1.0)
    s.poll(0.0)
    s.receive(info((4, 1)), MOTIVE)
    assert s.handshake_pending  # the bitstream is not known yet
    assert s.receive(frame((3, 1)), MOTIVE) == SkippedFrame("version unknown")
    out, _ = s.poll(0.01)
    assert kinds(out) == [NAT_REQUEST]
    assert out[0][4:] == b"Bitstream\x00"
    s.receive(encode_response(CommandResponse(text="Bitstream,3.1.0.0")), MOTIVE)
    assert (s.version, s.handshake_pending) == ((3, 1), False)
    assert isinstance(s.receive(frame((3, 1)), MOTIVE), FrameOfData)


def test_bitstream_unrecognised_or_unanswered_leaves_the_server_info_version() -> None:
    s = session()
    s.poll(0.0)
    s.receive(info((4, 0)), MOTIVE)
    s.poll(0.0)
    s.receive(encode_packet(NAT_UNRECOGNIZED_REQUEST, b""), MOTIVE)
    assert s.version == (4, 0)
    quiet = session(retry_s=1.0)
    quiet.poll(0.0)
    quiet.receive(info((4, 1)), MOTIVE)
    sent = [kinds(quiet.poll(t)[0]) for t in (0.0, 1.0, 2.0)]
    assert sent == [[NAT_REQUEST]] * BITSTREAM_ATTEMPTS + [[]]
    assert quiet.version == (4, 1)


def test_bitstream_changed_flag_restarts_the_handshake_once() -> None:
    s = session(retry_s=1.0)
    s.poll(0.0)
    s.receive(info((3, 0)), MOTIVE)
    assert s.poll(0.5)[0] == []
    flagged = frame((3, 0), params=FRAME_PARAM_BITSTREAM_CHANGED)
    assert s.receive(flagged, MOTIVE) == SkippedFrame("bitstream changed")
    assert s.version is None
    assert kinds(s.poll(0.6)[0]) == [NAT_CONNECT]  # at once, not at the next retry
    # The flag may stay set on the next frames: they wait, they do not restart it again.
    assert s.receive(flagged, MOTIVE) == SkippedFrame("version unknown")
    s.receive(info((3, 0)), MOTIVE)
    assert s.handshakes == 2
    assert isinstance(s.receive(flagged, MOTIVE), FrameOfData)
    assert isinstance(s.receive(frame((3, 0)), MOTIVE), FrameOfData)
    assert s.receive(flagged, MOTIVE) == SkippedFrame("bitstream changed")  # a new change


def test_natnet25_frames_have_no_params_so_no_flag() -> None:
    s = session()
    s.receive(encode_server_info(ServerInfo("NatNetLib", (2, 5, 0, 0), (2, 5, 0, 0))), MOTIVE)
    assert s.version == (2, 5)
    # 0x08 where 2.6+ params would be is timecode data in 2.5: never a flag.
    payload = frame((2, 5))[4:]
    tricky = payload[:-6] + struct.pack("<h", FRAME_PARAM_BITSTREAM_CHANGED) + payload[-4:]
    assert isinstance(s.receive(encode_packet(7, tricky), MOTIVE), FrameOfData)


def test_unsupported_server_version_skips_frames() -> None:
    s = session()
    s.receive(info((5, 0)), MOTIVE)
    s.poll(0.0)  # asked for its bitstream, as any NatNet ≥ 4 server
    s.receive(encode_response(CommandResponse(text="Bitstream,5.0")), MOTIVE)
    assert s.version is None
    assert s.unsupported_version == (5, 0)
    assert s.receive(frame((4, 1)), MOTIVE) == SkippedFrame("unsupported version")


def test_unicast_keepalives() -> None:
    s = session(unicast=True, keepalive_s=0.5, retry_s=2.0)
    out, next_poll = s.poll(0.0)
    assert kinds(out) == [NAT_CONNECT, NAT_KEEPALIVE]
    assert next_poll == 0.5
    s.receive(info((3, 0)), MOTIVE)
    assert kinds(s.poll(0.5)[0]) == [NAT_KEEPALIVE]
    assert s.poll(0.7) == ([], 1.0)


def test_malformed_datagram_raises_and_changes_nothing() -> None:
    s = session()
    with pytest.raises(NatNetParseError):
        s.receive(b"\x01\x00\xff\x00short", MOTIVE)
    assert s.server_info is None
    assert s.handshake_pending


_PACKETS = [
    info((3, 0)),
    info((4, 1)),
    frame((3, 0)),
    frame((4, 1)),
    frame((3, 0), params=FRAME_PARAM_BITSTREAM_CHANGED),
    encode_response(CommandResponse(text="Bitstream,3.1")),
    encode_packet(NAT_UNRECOGNIZED_REQUEST, b""),
]


@given(
    steps=st.lists(
        st.one_of(
            st.sampled_from(_PACKETS),
            st.binary(max_size=80),
            st.floats(0.0, 10.0),  # a poll at that time
        ),
        max_size=40,
    )
)
@settings(max_examples=300)
def test_any_sequence_of_datagrams_and_polls_keeps_the_session_sound(
    steps: list[bytes | float],
) -> None:
    s = session(host=None, unicast=True, retry_s=0.5, keepalive_s=0.3)
    now = 0.0
    for step in steps:
        if isinstance(step, float):
            now += step
            out, next_poll = s.poll(now)
            assert next_poll > now
            assert all(struct.unpack_from("<H", p)[0] in (0, 2, 10) for p in out)
            continue
        try:
            got = s.receive(step, MOTIVE)
        except NatNetParseError:
            continue
        assert got is not None
        if isinstance(got, FrameOfData):
            assert s.version is not None
    assert s.version is None or 2 <= s.version[0] <= 4
