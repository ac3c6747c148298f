"""The NatNet client against synthesised Motive packets on loopback (127.0.0.1 only)."""

from __future__ import annotations

import asyncio
import json
import math
import socket
import struct
from pathlib import Path

import pytest
from natnet_loopback import LOCAL, free_udp_port, wait_until

from sim.tracking import FakeMotiveServer, motive_body_from_array
from tilenet.tracking import (
    MocapCalibrationError,
    NatNetClient,
    NatNetConfig,
    RigidTransform,
    TrackerUrlError,
    TrackingState,
    parse_natnet_url,
    tracker_from_url,
)
from tilenet.tracking.natnet import zup_from_yup
from tilenet.tracking.natnet_packets import (
    encode_frame_of_data,
    encode_packet,
)
from tilenet.tracking.natnet_types import (
    NAT_FRAMEOFDATA,
    FrameOfData,
    RigidBody,
)


def unicast_config(server: FakeMotiveServer, **kw: object) -> NatNetConfig:
    base: dict[str, object] = {
        "host": LOCAL,
        "command_port": server.command_port,
        "mode": "unicast",
        "local": LOCAL,
        "keepalive_s": 0.02,
    }
    base.update(kw)
    return NatNetConfig(**base)  # type: ignore[arg-type]


def test_zup_from_yup_maps_up_to_up() -> None:
    assert zup_from_yup([0.0, 1.0, 0.0]).tolist() == [0.0, 0.0, 1.0]
    # Motive's +z (towards the viewer in Y-up) is −y in Z-up; x is unchanged.
    assert zup_from_yup([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]).tolist() == [
        [1.0, 0.0, 0.0],
        [0.0, -1.0, 0.0],
    ]


@pytest.mark.asyncio
async def test_unicast_positions_yaw_and_calibration() -> None:
    # Array frame = mocap Z-up rotated +90° about z, then shifted (10, 20, 0) mm.
    calib = RigidTransform.from_yaw(math.pi / 2, (10.0, 20.0, 0.0))
    async with FakeMotiveServer(version=(4, 1)) as server:
        client = NatNetClient(unicast_config(server), object_id=3, array_from_mocap=calib)
        async with client:
            await wait_until(lambda: client.ready, "the stream version")
            assert server.clients == {client.local_address}
            # Motive Y-up metres (0.1, 0.05, −0.2) → Z-up mm (100, 200, 50)
            # → rotated (−200, 100, 50) → shifted (−190, 120, 50).
            s30, c30 = math.sin(math.radians(15)), math.cos(math.radians(15))
            other = RigidBody(9, (9.0, 9.0, 9.0))
            body = RigidBody(3, (0.1, 0.05, -0.2), (0.0, s30, 0.0, c30), 0.0005, 1)
            server.send_bodies([other, body], timestamp=7.25)
            async with asyncio.timeout(5):
                sample = await client.sample()
            assert sample.valid
            assert sample.object_id == 3
            assert sample.x == pytest.approx(-190.0, abs=1e-3)
            assert sample.y == pytest.approx(120.0, abs=1e-3)
            assert sample.z == pytest.approx(50.0, abs=1e-3)
            # 30° about Motive's up axis, plus the calibration's 90°.
            assert sample.yaw == pytest.approx(math.radians(120), abs=1e-5)
            assert sample.error_mm == pytest.approx(0.5, abs=1e-4)
            assert sample.source_time == 7.25
            assert sample.time <= asyncio.get_running_loop().time()
            assert client.state() is TrackingState.OK
            assert client.stats.bodies_seen == {3, 9}
            # Keep-alives go out while connected, from the socket the data comes to.
            await wait_until(lambda: server.keepalives >= 2, "two keep-alives")
            assert server.connects == 1


@pytest.mark.asyncio
async def test_tracking_lost_flag_missing_body_and_recovery() -> None:
    async with FakeMotiveServer() as server:
        client = NatNetClient(unicast_config(server), object_id=1)
        async with client:
            await wait_until(lambda: client.ready, "the stream version")
            server.send_bodies([motive_body_from_array(1, (5.0, 6.0, 7.0))], timestamp=0.0)
            assert (await client.sample()).valid
            server.send_bodies(
                [motive_body_from_array(1, (5.0, 6.0, 7.0), tracked=False)], timestamp=0.1
            )
            lost = await client.sample()
            assert not lost.valid
            assert math.isnan(lost.x)
            assert client.state() is TrackingState.LOST
            assert client.latest_valid() is not None
            assert client.latest_valid().x == pytest.approx(5.0, abs=1e-3)  # type: ignore[union-attr]
            server.send_bodies([motive_body_from_array(2, (0.0, 0.0, 0.0))], timestamp=0.2)
            assert not (await client.sample()).valid
            assert client.stats.frames_without_body == 1
            server.send_bodies([motive_body_from_array(1, (-1.0, 2.0, 3.0))], timestamp=0.3)
            back = await client.sample()
            assert back.valid
            assert back.xy == pytest.approx((-1.0, 2.0), abs=1e-3)
            assert client.state() is TrackingState.OK
            assert client.stats.frames_not_tracked == 1


@pytest.mark.asyncio
async def test_garbage_is_counted_and_skipped_and_client_keeps_going() -> None:
    good = encode_frame_of_data(
        FrameOfData(1, rigid_bodies=(motive_body_from_array(4, (100.0, -50.0, 25.0)),)), (4, 1)
    )
    garbage = [
        b"\x07",
        b"\x07\x00\xff\xff" + b"\x00" * 10,  # declares 65535 bytes, has 10
        good[:-30],  # truncated inside the suffix
        encode_packet(NAT_FRAMEOFDATA, struct.pack("<ii", 1, 2**31 - 1)),  # absurd count
        bytes(range(256)) * 3,
        b"\xff\xfe" * 50,
    ]
    async with FakeMotiveServer() as server:
        client = NatNetClient(unicast_config(server), object_id=4)
        async with client:
            await wait_until(lambda: client.ready, "the stream version")
            for junk in garbage:
                server.send_raw(junk)
            server.send_raw(good)
            async with asyncio.timeout(5):
                sample = await client.sample()
            assert sample.valid
            assert sample.position == pytest.approx((100.0, -50.0, 25.0), abs=1e-3)
            assert client.stats.parse_errors == len(garbage)
            server.send_raw(encode_packet(8, b"hello\x00"))  # NAT_MESSAGESTRING: framed, unused
            server.send_raw(good)
            await client.sample()
            assert client.stats.other_messages == 1
            assert client.stats.parse_errors == len(garbage)
            assert client.stats.last_parse_error is not None
            assert client.stats.frames == 2


@pytest.mark.asyncio
async def test_stream_version_learned_from_server_info() -> None:
    frame = FrameOfData(1, rigid_bodies=(motive_body_from_array(1, (1.0, 2.0, 3.0)),))
    async with FakeMotiveServer(version=(3, 0)) as server:
        learner = NatNetClient(unicast_config(server), object_id=1)
        async with learner:
            await wait_until(lambda: learner.ready, "the stream version")
            assert learner.version == (3, 0)
            server.send_frame(frame, learner.local_address)
            assert (await learner.sample()).valid
            assert learner.stats.parse_errors == 0
        # Told 4.1 and never answered (Motive's command port firewalled), a 3.0 frame
        # is malformed: version= is what frames are parsed with until the server speaks.
        silent = free_udp_port()
        stubborn = NatNetClient(
            unicast_config(server, command_port=silent, version=(4, 1)), object_id=1
        )
        async with stubborn:
            assert stubborn.version == (4, 1)
            server.send_frame(frame, stubborn.local_address)
            await wait_until(lambda: stubborn.stats.parse_errors == 1, "a parse error")
            assert stubborn.latest() is None
            assert stubborn.server_info is None
        # Told 4.1 by the user but 3.0 by the server, the server wins.
        corrected = NatNetClient(unicast_config(server, version=(4, 1)), object_id=1)
        async with corrected:
            await wait_until(lambda: corrected.ready, "the stream version")
            assert corrected.version == (3, 0)
            server.send_frame(frame, corrected.local_address)
            assert (await corrected.sample()).valid
            assert corrected.stats.parse_errors == 0


@pytest.mark.asyncio
async def test_without_a_version_frames_wait_for_the_server() -> None:
    frame = FrameOfData(1, rigid_bodies=(motive_body_from_array(1, (1.0, 2.0, 3.0)),))
    async with FakeMotiveServer(version=(3, 0)) as server:
        cfg = unicast_config(server, command_port=free_udp_port())  # nobody answers
        async with NatNetClient(cfg, object_id=1) as client:
            server.send_frame(frame, client.local_address)
            await wait_until(lambda: client.stats.frames_skipped == 1, "a skipped frame")
            assert client.stats.parse_errors == 0
            assert client.latest() is None
            assert client.version is None


@pytest.mark.asyncio
async def test_stale_after_silence() -> None:
    async with FakeMotiveServer() as server:
        client = NatNetClient(unicast_config(server, timeout_s=0.05), object_id=1)
        async with client:
            assert client.state() is TrackingState.NO_DATA
            await wait_until(lambda: client.ready, "the stream version")
            server.send_bodies([motive_body_from_array(1, (0.0, 0.0, 0.0))], timestamp=0.0)
            sample = await client.sample()
            assert client.state(sample.time + 0.01) is TrackingState.OK
            assert client.state(sample.time + 0.06) is TrackingState.STALE
            await asyncio.sleep(0.08)
            assert client.state() is TrackingState.STALE


@pytest.mark.asyncio
async def test_burst_of_frames_all_received_in_order() -> None:
    n = 200
    async with FakeMotiveServer() as server:
        client = NatNetClient(unicast_config(server), object_id=1)
        async with client:
            await wait_until(lambda: client.ready, "the stream version")
            xs: list[float] = []

            async def consume() -> None:
                async for s in client:
                    xs.append(s.x)
                    if s.x >= n - 1:
                        return

            async with asyncio.timeout(10), asyncio.TaskGroup() as tg:
                tg.create_task(consume())
                for i in range(n):
                    server.send_bodies(
                        [motive_body_from_array(1, (float(i), 0.0, 0.0))], timestamp=i
                    )
                    await asyncio.sleep(0.0005)
            assert client.stats.frames == n
            assert client.stats.parse_errors == 0
            assert xs == sorted(xs)
            assert xs[-1] == pytest.approx(n - 1, abs=1e-3)


@pytest.mark.asyncio
async def test_unreachable_server_does_not_crash() -> None:
    # Nothing listens on this port: CONNECTs go nowhere (Linux does not report ICMP
    # errors on unconnected UDP sockets); the client keeps trying and exits cleanly.
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind((LOCAL, 0))
    dead_port = probe.getsockname()[1]
    probe.close()
    cfg = NatNetConfig(
        host=LOCAL, command_port=dead_port, mode="unicast", local=LOCAL, keepalive_s=0.01
    )
    async with NatNetClient(cfg, object_id=1) as client:
        await asyncio.sleep(0.1)
        assert client.server_info is None
        assert client.state() is TrackingState.NO_DATA
    assert client.stats.datagrams == 0
    assert client.closed


@pytest.mark.asyncio
async def test_multicast_on_loopback_with_ttl_zero() -> None:
    group = "239.255.42.99"
    port = free_udp_port()
    cfg = NatNetConfig(
        mode="multicast",
        local=LOCAL,
        group=group,
        data_port=port,
        version=(4, 1),
        command_port=free_udp_port(),  # the connect goes to the frames' sender: no one there
    )
    client = NatNetClient(cfg, object_id=2)
    try:
        await client.__aenter__()
    except OSError as exc:
        pytest.skip(f"multicast join on loopback not available here: {exc}")
    try:
        async with FakeMotiveServer(multicast_interface=LOCAL, multicast_ttl=0) as server:
            got = None
            async with asyncio.timeout(2):
                for i in range(50):
                    server.send_bodies(
                        [motive_body_from_array(2, (12.0, 34.0, 56.0))],
                        timestamp=i,
                        to=(group, port),
                    )
                    await asyncio.sleep(0.01)
                    got = client.latest()
                    if got is not None:
                        break
            if got is None:
                pytest.skip("multicast datagrams are not looped back on this host")
            assert got.position == pytest.approx((12.0, 34.0, 56.0), abs=1e-3)
    finally:
        await client.__aexit__(None, None, None)


# ---- URLs ----------------------------------------------------------------------------


def test_url_defaults_and_options() -> None:
    cfg = parse_natnet_url("natnet://192.168.1.5")
    assert (cfg.host, cfg.command_port, cfg.mode, cfg.group, cfg.bind_port) == (
        "192.168.1.5",
        1510,
        "multicast",
        "239.255.42.99",
        1511,
    )
    assert (cfg.up, cfg.units, cfg.version) == ("y", "m", None)
    cfg = parse_natnet_url(
        "natnet://10.0.0.2:1600?mode=unicast&local=10.0.0.9&up=z&units=mm&version=3.1"
        "&timeout=0.5&keepalive=2"
    )
    assert cfg.command_port == 1600
    assert cfg.mode == "unicast"
    assert cfg.local == "10.0.0.9"
    assert cfg.bind_port == 0
    assert (cfg.up, cfg.units, cfg.version, cfg.timeout_s, cfg.keepalive_s) == (
        "z",
        "mm",
        (3, 1),
        0.5,
        2.0,
    )
    # NatNet 2.x streams (Motive 1.x) are read too; retry paces the connects.
    cfg = parse_natnet_url("natnet://10.0.0.2?version=2.9&retry=0.5")
    assert (cfg.version, cfg.connect_retry_s) == ((2, 9), 0.5)


@pytest.mark.parametrize(
    ("url", "field"),
    [
        ("natnet://h?mode=broadcast", "mode"),
        ("natnet://h?up=x", "up"),
        ("natnet://h?units=cm", "units"),
        ("natnet://h?version=1.9", "version"),
        ("natnet://h?version=5.0", "version"),
        ("natnet://h?version=four", "version"),
        ("natnet://h?local=300.1.1.1", "local"),
        ("natnet://h?group=10.0.0.1", "group"),
        ("natnet://h?data_port=70000", "data_port"),
        ("natnet://h?timeout=-1", "timeout"),
        ("natnet://h?colour=red", "colour"),
        ("natnet://h?mode=unicast&mode=multicast", "mode"),
        ("natnet://?mode=unicast", "host"),
        ("natnet://h:99999", "port"),
        ("optitrack://h", "scheme"),
    ],
)
def test_bad_urls_name_the_field(url: str, field: str) -> None:
    with pytest.raises(TrackerUrlError) as info:
        parse_natnet_url(url)
    assert info.value.field == field


def test_url_calibration_file(tmp_path: Path) -> None:
    path = tmp_path / "cal.json"
    path.write_text(
        json.dumps({"array_from_mocap": RigidTransform.from_yaw(0.25, (1.0, 2.0, 3.0)).to_dict()})
    )
    client = tracker_from_url(f"natnet://127.0.0.1?calibration={path}", object_id=1)
    assert isinstance(client, NatNetClient)
    assert client.array_from_mocap.yaw == pytest.approx(0.25)
    with pytest.raises(MocapCalibrationError):
        tracker_from_url(f"natnet://127.0.0.1?calibration={tmp_path / 'none.json'}")


def test_tracker_from_url() -> None:
    tracker = tracker_from_url("natnet://127.0.0.1?mode=unicast", object_id=5)
    assert isinstance(tracker, NatNetClient)
    assert tracker.object_id == 5
    with pytest.raises(TrackerUrlError):
        tracker_from_url("vicon://x")
