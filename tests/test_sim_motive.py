"""The simulated Motive: its packets against the real capture's, and the NatNet client
against it end to end over loopback UDP (real sockets, 127.0.0.1 only)."""

from __future__ import annotations

import asyncio
import math
import socket
import struct
import time
from typing import Any

import numpy as np
import pytest
from natnet_data import motive21, natnet_data_dir
from natnet_loopback import LOCAL, RecordingClient, wait_until

from sim.motive import BodyPose, SimulatedMotive, body_pose_from_yaw, motive_body_from_array
from tilenet.tracking import MotiveFrame, NatNetClient, NatNetConfig, RigidTransform
from tilenet.tracking.mocap_frame import matrix_from_quaternion, yaw_of_rotation
from tilenet.tracking.natnet_packets import (
    encode_connect,
    encode_keepalive,
    encode_packet,
    encode_request,
    parse_packet,
)
from tilenet.tracking.natnet_types import (
    FRAME_PARAM_BITSTREAM_CHANGED,
    NAT_ECHORESPONSE,
    NAT_UNRECOGNIZED_REQUEST,
    CommandResponse,
    FrameOfData,
    RigidBody,
    ServerInfo,
)

CLIENT = (LOCAL, 50000)
#: Array frame = mocap (Z-up mm) turned 30° and shifted: the lab's calibration.
CALIBRATION = RigidTransform.from_yaw(math.radians(30), (-1200.0, 350.0, -40.0))


def parse_reply(replies: list[tuple[bytes, tuple[str, int]]]) -> Any:
    assert len(replies) == 1
    data, to = replies[0]
    assert to == CLIENT
    return parse_packet(data, (3, 0))


# ---- the command channel, sans sockets -------------------------------------------------------


def test_connect_answer_is_laid_out_like_the_real_motive21_reply() -> None:
    motive = SimulatedMotive(version=(3, 0), data_port=1511, clock_frequency_hz=3312787)
    replies = motive.handle_command(encode_connect(), CLIENT, now=1.0)
    info = parse_reply(replies)
    assert info == ServerInfo(
        "Motive",
        (2, 1, 0, 0),
        (3, 0, 0, 0),
        data_port=1511,
        multicast=True,
        multicast_address=(239, 255, 42, 99),
        high_resolution_clock_frequency=3312787,
    )
    assert motive.clients == {CLIENT}
    assert motive.stats.connects == 1
    if natnet_data_dir() is None:
        return
    real = next(c.data for c in motive21() if c.kind == "ServerInfoMessage")
    ours = replies[0][0]
    assert len(ours) == len(real) == 283
    assert ours[:4] == real[:4]  # id 1, 279 bytes
    assert ours[4:11] == real[4:11] == b"Motive\x00"  # (Motive leaves junk after the NUL)
    assert ours[260:] == real[260:]  # versions, clock, port, multicast, group: byte for byte


def test_other_commands() -> None:
    motive = SimulatedMotive(version=(4, 1), mode="unicast")
    assert motive.handle_command(encode_keepalive(), CLIENT, now=0.0) == []
    assert motive.clients == {CLIENT}
    echo = encode_packet(12, struct.pack("<Q", 0x109A664E))
    ((reply, _),) = motive.handle_command(echo, CLIENT, now=2.0)
    assert struct.unpack("<HHQQ", reply) == (NAT_ECHORESPONSE, 16, 0x109A664E, 2 * 10**7)
    bitstream = parse_reply(motive.handle_command(encode_request("Bitstream"), CLIENT, now=0.0))
    assert bitstream == CommandResponse(text="Bitstream,4.1.0.0")
    ok = parse_reply(motive.handle_command(encode_request("Bitstream,3.1"), CLIENT, now=0.0))
    assert ok == CommandResponse(code=0)
    assert motive.version == (3, 1)
    assert motive.natnet_version == (4, 1)  # what it reports in NAT_SERVERINFO
    first = motive.frame_of_bodies([], 0.0)
    assert first.params & FRAME_PARAM_BITSTREAM_CHANGED
    assert not motive.frame_of_bodies([], 0.0).params & FRAME_PARAM_BITSTREAM_CHANGED
    for junk in (
        encode_request("FrameRate"),
        encode_request("Bitstream,9.9"),
        encode_packet(4, b""),
    ):
        ((reply, _),) = motive.handle_command(junk, CLIENT, now=0.0)
        assert struct.unpack_from("<H", reply)[0] == NAT_UNRECOGNIZED_REQUEST
    assert motive.handle_command(b"\x00", CLIENT, now=0.0) == []
    assert motive.stats.bad_commands == 1
    assert motive.stats.requests_seen == [
        "Bitstream",
        "Bitstream,3.1",
        "FrameRate",
        "Bitstream,9.9",
    ]
    # Motive 2.x (NatNet 3) has no bitstream selection.
    old = SimulatedMotive(version=(3, 0))
    ((reply, _),) = old.handle_command(encode_request("Bitstream"), CLIENT, now=0.0)
    assert struct.unpack_from("<H", reply)[0] == NAT_UNRECOGNIZED_REQUEST


def test_unicast_clients_time_out_without_keepalives() -> None:
    motive = SimulatedMotive(mode="unicast", client_timeout_s=5.0)
    motive.handle_command(encode_connect(), CLIENT, now=0.0)
    assert motive._destinations(4.0) == [CLIENT]
    motive.handle_command(encode_keepalive(), CLIENT, now=4.0)
    assert motive._destinations(8.9) == [CLIENT]
    assert motive._destinations(9.1) == []
    assert motive.clients == set()


def test_array_poses_become_what_motive_streams_and_back() -> None:
    frame_of = MotiveFrame("y", "m", CALIBRATION)
    motive = SimulatedMotive(version=(3, 0), motive_frame=frame_of)
    pose = body_pose_from_yaw(2, (100.0, -50.0, 25.0), math.radians(40))
    body = motive.rigid_body(pose)
    assert body.tracking_valid
    # Motive's Y-up metres, around the lab's mocap origin.
    assert np.allclose(frame_of.array_position(body.position), pose.position_mm, atol=1e-9)
    rotation = frame_of.array_rotation(body.orientation)
    assert np.allclose(rotation, matrix_from_quaternion(pose.quaternion), atol=1e-12)
    assert yaw_of_rotation(rotation) == pytest.approx(math.radians(40))
    # Up in the array is up in Motive (+y), whatever the heading.
    assert np.allclose(matrix_from_quaternion(body.orientation) @ [0, 1, 0], [0, 1, 0], atol=1e-12)
    assert not motive.rigid_body(BodyPose(2, (math.nan, 0.0, 0.0))).tracking_valid
    hidden = motive.rigid_body(BodyPose(2, (1.0, 2.0, 3.0), tracking_valid=False))
    assert not hidden.tracking_valid
    # The old helper agrees for an identity calibration.
    plain = SimulatedMotive().rigid_body(body_pose_from_yaw(4, (1.0, 2.0, 3.0), 0.5))
    helper = motive_body_from_array(4, (1.0, 2.0, 3.0), yaw=0.5)
    assert plain.position == pytest.approx(helper.position)
    assert plain.orientation == pytest.approx(helper.orientation)


def test_frames_are_numbered_and_timed_like_motives() -> None:
    motive = SimulatedMotive(version=(4, 1), rate_hz=120.0, first_frame_number=162734)
    frame = motive.frame_of([(1, (0.0, 0.0, 10.0), (0.0, 0.0, 0.0, 1.0), True)], now=2.5)
    assert frame.frame_number == 162734
    assert frame.timestamp == pytest.approx(162734 / 120)  # Motive: frame number / rate
    assert frame.stamp_transmit == 25_000_000  # 2.5 s at 10 MHz
    assert motive.next_frame_number == 162735
    with pytest.raises(ValueError, match="rigid_body_id"):
        motive.frame_of([(1, (0.0, 0.0), (0.0, 0.0, 0.0, 1.0), True)], now=2.5)
    with pytest.raises(ValueError, match="version"):
        SimulatedMotive(version=(5, 0))


# ---- end to end over loopback UDP -----------------------------------------------------------


class Circle:
    """A body moving on a 60 mm circle at 2 rad/s, heading along its path; poses by frame."""

    def __init__(self, motive_ref: list[SimulatedMotive]) -> None:
        self.motive_ref = motive_ref
        self.by_frame: dict[int, BodyPose] = {}
        self.hidden = False

    def __call__(self) -> list[BodyPose]:
        t = asyncio.get_running_loop().time()
        a = 2.0 * t
        pose = body_pose_from_yaw(
            7,
            (60.0 * math.cos(a), 60.0 * math.sin(a), 25.0),
            a + math.pi / 2,
            tracking_valid=not self.hidden,
        )
        self.by_frame[self.motive_ref[0].next_frame_number] = pose
        return [pose, body_pose_from_yaw(3, (0.0, 0.0, 0.0))]


def circle_motive(**kw: Any) -> tuple[SimulatedMotive, Circle]:
    """A simulated Motive at 240 Hz streaming a :class:`Circle` (body 7) and a still body 3."""
    ref: list[SimulatedMotive] = []
    circle = Circle(ref)
    ref.append(SimulatedMotive(circle, rate_hz=240.0, **kw))
    return ref[0], circle


def client_config(motive: SimulatedMotive, **kw: Any) -> NatNetConfig:
    base: dict[str, Any] = {
        "host": LOCAL,
        "command_port": motive.command_port,
        "mode": motive.mode,
        "local": LOCAL,
        "group": motive.group,
        "data_port": motive.data_port if motive.mode == "multicast" else None,
        "keepalive_s": 0.05,
        "connect_retry_s": 0.2,
    }
    base.update(kw)
    return NatNetConfig(**base)


def check_tracked(client: RecordingClient, circle: Circle, rate_hz: float) -> None:
    valid = [s for s in client.samples if s.valid]
    assert len(valid) >= 10
    for s in valid:
        assert s.source_time is not None
        want = circle.by_frame[round(s.source_time * rate_hz)]
        assert s.position == pytest.approx(want.position_mm, abs=1e-3)
        want_yaw = yaw_of_rotation(matrix_from_quaternion(want.quaternion))
        assert math.remainder(s.yaw - want_yaw, math.tau) == pytest.approx(0.0, abs=1e-5)  # type: ignore[operator]
    moved = max(math.dist(valid[0].xy, s.xy) for s in valid)
    assert moved > 2.0  # ≥ 10 frames at 240 Hz on a 120 mm/s circle: ≥ 5 mm


@pytest.mark.asyncio
@pytest.mark.parametrize(
    ("version", "mode"),
    [((3, 0), "multicast"), ((4, 1), "multicast"), ((4, 1), "unicast"), ((3, 0), "unicast")],
)
async def test_client_learns_the_version_and_tracks_a_moving_body(
    version: tuple[int, int], mode: str
) -> None:
    motive, circle = circle_motive(
        version=version, mode=mode, motive_frame=MotiveFrame(array_from_mocap=CALIBRATION)
    )
    async with motive:
        client = RecordingClient(client_config(motive), object_id=7, array_from_mocap=CALIBRATION)
        async with client:
            await wait_until(lambda: client.ready, "the stream version")
            assert client.version == version
            assert client.server_info == motive.server_info
            await wait_until(lambda: len([s for s in client.samples if s.valid]) >= 40, "samples")
            circle.hidden = True
            await wait_until(lambda: not client.samples[-1].valid, "an occluded sample")
    assert client.stats.parse_errors == 0
    assert client.stats.bodies_seen == {3, 7}
    assert client.stats.frames_not_tracked >= 1
    check_tracked(client, circle, 240.0)
    assert motive.stats.connects == 1
    if mode == "unicast":
        assert motive.stats.keepalives >= 1


@pytest.mark.asyncio
async def test_two_clients_on_one_host_both_get_their_replies_and_frames() -> None:
    motive, circle = circle_motive(version=(4, 1), mode="multicast")
    async with motive:
        first = RecordingClient(client_config(motive), object_id=7)
        second = RecordingClient(client_config(motive), object_id=7)
        async with first, second:
            assert first.command_address != second.command_address
            assert first.local_address[1] == second.local_address[1] == motive.data_port
            await wait_until(lambda: first.ready and second.ready, "both handshakes")
            await wait_until(lambda: len(first.samples) > 10 and len(second.samples) > 10, "frames")
    assert motive.stats.connects == 2
    assert motive.stats.requests_seen == ["Bitstream", "Bitstream"]  # one each, both answered
    for client in (first, second):
        assert client.stats.server_infos == 1
        assert client.stats.responses == 1
        assert client.stats.parse_errors == 0
        check_tracked(client, circle, 240.0)


@pytest.mark.asyncio
async def test_without_a_host_the_client_connects_to_the_sender_of_the_frames() -> None:
    motive, circle = circle_motive(version=(4, 1))
    async with motive:
        client = RecordingClient(client_config(motive, host=None), object_id=7)
        async with client:
            await wait_until(lambda: client.ready, "the stream version")
            assert client.session.command_target == (LOCAL, motive.command_port)
            await wait_until(lambda: len(client.samples) > 10, "samples")
    assert client.stats.frames_skipped >= 1  # frames came before the version was known
    assert client.stats.parse_errors == 0
    check_tracked(client, circle, 240.0)


@pytest.mark.asyncio
async def test_a_bitstream_change_is_followed_without_parse_errors() -> None:
    motive, circle = circle_motive(version=(4, 1))
    async with motive:
        client = RecordingClient(client_config(motive), object_id=7)
        async with client:
            await wait_until(lambda: client.ready and len(client.samples) > 5, "tracking in 4.1")
            # Another client (a unicast one, as Motive 3 requires) asks for NatNet 3.1.
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as other:
                other.sendto(encode_request("Bitstream,3.1"), (LOCAL, motive.command_port))
            await wait_until(lambda: client.version == (3, 1), "the new version")
            before = len(client.samples)
            await wait_until(lambda: len(client.samples) > before + 10, "tracking in 3.1")
    assert client.session.handshakes == 2
    assert client.stats.parse_errors == 0
    assert client.stats.frames_skipped >= 1  # the flagged frame, at least
    check_tracked(client, circle, 240.0)


@pytest.mark.asyncio
async def test_from_url_and_a_late_loop_drops_frames_not_bursts() -> None:
    stalls = [3]

    def slow_source() -> list[BodyPose]:
        if stalls[0]:
            stalls[0] -= 1
            time.sleep(0.03)  # a loaded machine: the loop misses several 240 Hz ticks
        return [BodyPose(1, (1.0, 2.0, 3.0))]

    motive = SimulatedMotive(slow_source, version=(3, 0), rate_hz=240.0, mode="unicast")
    async with motive:
        client = NatNetClient.from_url(motive.url + "&keepalive=0.05", object_id=1)
        async with client:
            await wait_until(lambda: client.stats.frames > 20, "frames")
            sample = client.latest()
    assert sample is not None
    assert sample.position == pytest.approx((1.0, 2.0, 3.0), abs=1e-4)
    assert motive.stats.frames_dropped_late >= 3
    assert (
        motive.next_frame_number - 1 >= motive.stats.frames_sent + motive.stats.frames_dropped_late
    )


def test_fake_motive_server_defaults() -> None:
    from sim.tracking import FakeMotiveServer

    fake = FakeMotiveServer()
    assert (fake.mode, fake.version, fake.pose_source) == ("unicast", (4, 1), None)
    assert fake.connects == fake.keepalives == 0
    body: RigidBody = motive_body_from_array(1, (1000.0, 0.0, 0.0), tracked=False, units="mm")
    assert body.position == pytest.approx((1000.0, 0.0, 0.0))
    assert not body.tracking_valid
    assert isinstance(fake.frame_of_bodies([body], 0.0), FrameOfData)


@pytest.mark.asyncio
async def test_the_default_url_shape_joined_on_the_default_interface() -> None:
    """``natnet://127.0.0.1`` joins the group on the default interface (local 0.0.0.0): the
    simulated Motive then multicasts out of it (looped back, TTL 0) and answers on loopback."""
    motive, circle = circle_motive(version=(3, 0), multicast_interface="0.0.0.0")
    async with motive:
        url = f"natnet://127.0.0.1:{motive.command_port}?data_port={motive.data_port}"
        client = RecordingClient(NatNetClient.from_url(url, 7).config, object_id=7)
        async with client:
            await wait_until(lambda: client.ready, "the stream version")
            try:
                await wait_until(lambda: len(client.samples) > 10, "frames", limit_s=2.0)
            except AssertionError:
                pytest.skip("no multicast route on the default interface of this host")
    assert client.config.local == "0.0.0.0"
    assert client.stats.parse_errors == 0
    check_tracked(client, circle, 240.0)
