"""The NatNet parser against real Motive traffic and independent packers (shared captures).

Every expected value here comes from outside this project: python_natnet's
decode of the Motive 2.1 capture, what the official NatNet SDK 3.0
SampleClient printed for the same session, natnet-decode's counts for the
Motive 1.x packets, and the values packed by natnet_py / the SDK 4.1 layout
(``natnet_data`` says where the files are; tests skip without them).
"""

from __future__ import annotations

import asyncio
import contextlib
import socket
import struct
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from natnet_data import (
    Capture,
    motive1x,
    motive21,
    motive21_session,
    natnet_data_dir,
    packed_vectors,
    sampleclient_frames,
)
from natnet_loopback import LOCAL, RecordingClient, free_udp_port, wait_until

from tilenet.tracking import MotiveFrame, NatNetConfig
from tilenet.tracking.errors import NatNetParseError
from tilenet.tracking.natnet_packets import (
    parse_packet,
)
from tilenet.tracking.natnet_types import (
    NAT_FRAMEOFDATA,
    NAT_SERVERINFO,
    AnalogDevice,
    Asset,
    FrameOfData,
    LabeledMarker,
    RigidBody,
    ServerInfo,
    Skeleton,
)

V30 = (3, 0)


def _frame(capture: Capture, version: tuple[int, int] = V30) -> FrameOfData:
    parsed = parse_packet(capture.data, version)
    assert isinstance(parsed, FrameOfData), capture.source
    return parsed


def _server_info(capture: Capture) -> ServerInfo:
    parsed = parse_packet(capture.data)
    assert isinstance(parsed, ServerInfo), capture.source
    return parsed


def _body_dict(b: RigidBody) -> dict[str, Any]:
    return {
        "id": b.id,
        "position": list(b.position),
        "orientation": list(b.orientation),
        "mean_error": b.mean_error,
        "params": b.params,
        "tracking_valid": b.tracking_valid,
    }


def _labeled_dict(m: LabeledMarker, *, ids: bool) -> dict[str, Any]:
    out: dict[str, Any] = {"id": m.id}
    if ids:
        out |= {"model_id": m.model_id, "marker_id": m.marker_id}
    return out | {
        "position": list(m.position),
        "size": m.size,
        "params": m.params,
        "residual": m.residual,
    }


def _analog(devices: tuple[AnalogDevice, ...]) -> list[Any]:
    return [[d.id, [list(ch) for ch in d.channels]] for d in devices]


def _skeletons(skeletons: tuple[Skeleton, ...]) -> list[Any]:
    return [[s.id, [_body_dict(b) for b in s.rigid_bodies]] for s in skeletons]


def _assets(assets: tuple[Asset, ...]) -> list[Any]:
    return [
        [
            a.id,
            [_body_dict(b) for b in a.rigid_bodies],
            [_labeled_dict(m, ids=False) for m in a.markers],
        ]
        for a in assets
    ]


_SCALARS = (
    "frame_number",
    "timecode",
    "timecode_sub",
    "timestamp",
    "stamp_camera_mid_exposure",
    "stamp_data_received",
    "stamp_transmit",
    "precision_timestamp_s",
    "precision_timestamp_frac",
    "params",
)


def frame_as_expected(frame: FrameOfData, keys: set[str], *, labeled_ids: bool) -> dict[str, Any]:
    """``frame`` in the captures' JSON shape, for exactly the ``keys`` they give."""
    views: dict[str, Any] = {k: getattr(frame, k) for k in _SCALARS}
    views |= {
        "marker_sets": [[s.name, [list(m) for m in s.markers]] for s in frame.marker_sets],
        "unlabeled_markers": [list(m) for m in frame.unlabeled_markers],
        "rigid_bodies": [_body_dict(b) for b in frame.rigid_bodies],
        "skeletons": _skeletons(frame.skeletons),
        "assets": _assets(frame.assets),
        "labeled_markers": [_labeled_dict(m, ids=labeled_ids) for m in frame.labeled_markers],
        "force_plates": _analog(frame.force_plates),
        "devices": _analog(frame.devices),
        "n_force_plates": len(frame.force_plates),
        "n_devices": len(frame.devices),
    }
    unknown = keys - views.keys()
    assert not unknown, f"expected values this test does not compare: {sorted(unknown)}"
    return {k: views[k] for k in keys}


def test_the_captures_are_found_or_the_tests_skip() -> None:
    path = natnet_data_dir()
    if path is None:
        pytest.skip("no shared NatNet captures on this machine")
    assert (path / "motive21_natnet30.jsonl.gz").is_file()
    assert len(motive21()) == 523
    assert len(motive21_session()) == 520


# ---- Motive 2.1, NatNet 3.0: real traffic ------------------------------------------------------


def test_every_real_motive21_frame_matches_field_for_field() -> None:
    frames = [c for c in motive21() if c.kind == "MocapFrameMessage"]
    assert len(frames) == 520
    for capture in frames:
        parsed = _frame(capture)
        got = frame_as_expected(parsed, set(capture.expected), labeled_ids=True)
        assert got == capture.expected, capture.source
    # The session's body is tracked in every frame; the occluded capture has marker sets.
    assert {len(_frame(c).rigid_bodies) for c in frames} == {1}
    occluded = next(c for c in frames if "occluded" in c.source)
    assert [s.name for s in _frame(occluded).marker_sets] == ["FakeTree", "all"]


def test_real_motive21_server_info_fields() -> None:
    infos = [c for c in motive21() if c.kind == "ServerInfoMessage"]
    assert len(infos) == 3
    for capture in infos:
        info = _server_info(capture)
        assert info.application_name == "Motive"
        assert info.application_version == (2, 1, 0, 0)
        assert info.natnet_version == (3, 0, 0, 0)
        assert info.stream_version == V30
        assert info.high_resolution_clock_frequency == 3312787
        assert info.data_port == 1511
        assert info.multicast is True
        assert info.multicast_address == (239, 255, 42, 99)
        exp = capture.expected
        assert info.high_resolution_clock_frequency == exp["high_resolution_clock_frequency"]
        assert info.data_port == exp["data_port"]
        assert ".".join(map(str, info.multicast_address)) == exp["multicast_address"]


def _close(ours: float, printed: float) -> bool:
    # printf("%.2f") rounds; allow the half-unit plus float noise.
    return abs(ours - printed) <= 0.005 + 1e-9


def test_sdk_sampleclient_printed_values_for_251_frames() -> None:
    by_number = {
        f.frame_number: f
        for f in (_frame(c) for c in motive21_session() if c.kind == "MocapFrameMessage")
    }
    printed = sampleclient_frames()
    assert len(printed) == 251
    for row in printed:
        frame = by_number[row["frame"]]
        assert _close(frame.timestamp, row["timestamp"]), row["frame"]
        assert len(frame.rigid_bodies) == len(row["rigid_bodies"])
        for body, want in zip(frame.rigid_bodies, row["rigid_bodies"], strict=True):
            assert body.id == want["id"]
            assert int(body.tracking_valid) == want["valid"]
            assert _close(body.mean_error, want["error"])
            pose = (*body.position, *body.orientation)
            assert all(_close(a, b) for a, b in zip(pose, want["pose"], strict=True)), row["frame"]
        assert len(frame.labeled_markers) == len(row["labeled"])
        for m, want in zip(frame.labeled_markers, row["labeled"], strict=True):
            flags = [m.model_id, m.marker_id, int(m.occluded), int(m.point_cloud_solved)]
            assert [*flags, int(m.model_solved)] == want[:5]
            values = (m.size, *m.position)
            assert all(_close(a, b) for a, b in zip(values, want[5:], strict=True)), row["frame"]


# ---- Motive 1.5 / 1.7 / 1.9, NatNet 2.x: real traffic ------------------------------------------


def test_real_natnet2_server_infos() -> None:
    infos = [c for c in motive1x() if c.kind == "server_info"]
    assert len(infos) == 3
    assert [_server_info(c).natnet_version for c in infos] == [
        (2, 5, 0, 0),
        (2, 7, 0, 0),
        (2, 9, 0, 0),
    ]
    for capture in infos:
        info = _server_info(capture)
        assert info.application_name == capture.expected["application_name"] == "NatNetLib"
        assert list(info.natnet_version) == capture.expected["natnet_version"]
        assert info.data_port is None  # NatNet 2.x servers send no connection info
        assert info.high_resolution_clock_frequency is None


def test_real_natnet2_frames() -> None:
    frames = [c for c in motive1x() if c.kind == "frame"]
    assert len(frames) == 6
    for capture in frames:
        assert capture.version is not None
        frame = _frame(capture, capture.version)
        exp = capture.expected
        assert sorted(s.name for s in frame.marker_sets) == sorted(exp["marker_set_names"])
        assert len(frame.unlabeled_markers) == exp["other_markers"]
        assert len(frame.rigid_bodies) == exp["rigid_bodies"]
        assert len(frame.labeled_markers) == exp["labeled_markers"]
        body = frame.rigid_bodies[0]
        # NatNet < 3 lists each body's markers; they are the body's marker set's markers.
        body_set = next(s for s in frame.marker_sets if s.name != "all")
        assert body.marker_ids == (1, 2, 3)
        assert len(body.markers) == len(body.marker_sizes) == len(body_set.markers) == 3
        assert body.tracking_valid
        assert (frame.timestamp == 0.0) == (capture.version < (2, 6))


def test_natnet2_frames_need_their_own_version() -> None:
    by_version = {c.version: c for c in motive1x() if c.kind == "frame"}
    for version, capture in by_version.items():
        for other in by_version:
            if other != version:
                with pytest.raises(NatNetParseError):
                    parse_packet(capture.data, other)
        with pytest.raises(NatNetParseError):
            parse_packet(capture.data, V30)


# ---- independent packers: natnet_py and the SDK 4.1 layout ---------------------------------------


def _refused_by_layout(capture: Capture) -> bool:
    note = capture.note or ""
    return "PythonClient reads it (precision timestamp for major>=4)" in note or (
        "without the precision timestamp" in note
    )


def test_packed_frames_match_for_every_version() -> None:
    checked = 0
    for capture in packed_vectors():
        if capture.kind != "frame" or _refused_by_layout(capture):
            continue
        assert capture.version is not None
        frame = _frame(capture, capture.version)
        assert (
            frame_as_expected(frame, set(capture.expected), labeled_ids=False) == capture.expected
        )
        checked += 1
    assert checked == 10  # natnet_py 3.0 and 3.1; SDK layout 3.0, 3.1, 4.0 (×2 each) and 4.1 (×2)


def test_packed_server_infos() -> None:
    infos = [c for c in packed_vectors() if c.kind == "server_info"]
    assert [_server_info(c).multicast for c in infos] == [True, False]
    for capture in infos:
        info = _server_info(capture)
        exp = capture.expected
        assert list(info.natnet_version) == exp["natnet_version"]
        assert list(info.application_version) == exp["application_version"]
        assert info.high_resolution_clock_frequency == exp["high_resolution_clock_frequency"]
        assert info.data_port == exp["data_port"] == 1511
        assert info.multicast == exp["multicast"]
        assert info.multicast_address == (239, 255, 42, 99)


def test_the_two_disputed_precision_layouts_are_refused_not_misread() -> None:
    """4.0 has no precision timestamp and 4.1 always has one (natnet_types explains why)."""
    disputed = [c for c in packed_vectors() if _refused_by_layout(c)]
    assert len(disputed) == 4
    for capture in disputed:
        assert capture.version is not None
        with pytest.raises(NatNetParseError) as info:
            parse_packet(capture.data, capture.version)
        if capture.version == (4, 0):  # 8 bytes too many after the end tag
            assert info.value.section == "end of frame"
        else:  # 8 bytes too few: the suffix runs out
            assert info.value.section.startswith("suffix")


# ---- truncated and corrupted variants of every capture -------------------------------------------


def _all_captures() -> list[tuple[Capture, tuple[int, int]]]:
    out: list[tuple[Capture, tuple[int, int]]] = [(c, V30) for c in motive21()]
    out += [(c, c.version or V30) for c in motive1x()]
    out += [(c, c.version or V30) for c in packed_vectors() if not _refused_by_layout(c)]
    return out


def _honest(data: bytes, payload: bytes) -> bytes:
    return struct.pack("<HH", data[0] | data[1] << 8, len(payload)) + payload


def _accepted(packet: bytes, version: tuple[int, int]) -> bool:
    try:
        parse_packet(packet, version)
    except NatNetParseError:
        return False
    return True


def test_every_truncation_of_every_capture_is_refused() -> None:
    accepted: list[tuple[str, int]] = []
    tried = 0
    for capture, version in _all_captures():
        data = capture.data
        message_id = struct.unpack_from("<H", data)[0]
        for cut in range(len(data)):
            if _accepted(data[:cut], version):  # the header promises more
                accepted.append((capture.source, cut))
            if cut < 4 or (message_id == NAT_SERVERINFO and cut - 4 == 264):
                continue  # 264 bytes: a whole NatNet 2.x sender, a valid old server info
            if _accepted(_honest(data, data[4:cut]), version):  # honest header, short payload
                accepted.append((capture.source, -cut))
            tried += 2
    assert accepted == []
    assert tried > 300_000


def test_every_frame_capture_with_bytes_added_inside_the_payload_is_refused() -> None:
    for capture, version in _all_captures():
        if struct.unpack_from("<H", capture.data)[0] != NAT_FRAMEOFDATA:
            continue
        for extra in (b"\x00", b"\x00\x00\x00\x00", b"\xff" * 8):
            with pytest.raises(NatNetParseError, match="end of frame"):
                parse_packet(_honest(capture.data, capture.data[4:] + extra), version)


_CAPTURES = st.deferred(lambda: st.sampled_from(_all_captures()))


@given(
    pick=st.data(),
    flips=st.lists(st.tuples(st.integers(0, 10_000), st.integers(0, 255)), min_size=1, max_size=8),
)
@settings(max_examples=600, deadline=None)
def test_corrupted_captures_parse_or_raise_the_parse_error(
    pick: st.DataObject, flips: list[tuple[int, int]]
) -> None:
    if natnet_data_dir() is None:
        pytest.skip("no shared NatNet captures on this machine")
    capture, version = pick.draw(_CAPTURES)
    packet = bytearray(capture.data)
    for where, value in flips:
        packet[where % len(packet)] = value
    for v in (version, (2, 5), (2, 9), V30, (4, 0), (4, 1)):
        with contextlib.suppress(NatNetParseError):
            parsed = parse_packet(bytes(packet), v)
            assert parsed is not None


@given(pick=st.data(), where=st.integers(0, 10_000), length=st.integers(1, 16))
@settings(max_examples=400, deadline=None)
def test_capture_with_a_span_deleted_raises_only_the_parse_error(
    pick: st.DataObject, where: int, length: int
) -> None:
    if natnet_data_dir() is None:
        pytest.skip("no shared NatNet captures on this machine")
    capture, version = pick.draw(_CAPTURES)
    payload = capture.data[4:]
    at = where % len(payload)
    damaged = _honest(capture.data, payload[:at] + payload[at + length :])
    with contextlib.suppress(NatNetParseError):
        assert parse_packet(damaged, version) is not None


# ---- the real session, replayed through the client over loopback UDP ----------------------------

GROUP = "239.255.42.99"


class _CapturedMotive(asyncio.DatagramProtocol):
    """Motive 2.1 as captured: NAT_CONNECT is answered with the captured NAT_SERVERINFO."""

    def __init__(self, server_info: bytes) -> None:
        self.server_info = server_info
        self.transport: asyncio.DatagramTransport | None = None
        self.clients: list[tuple[str, int]] = []

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]  # a datagram transport

    def datagram_received(self, data: bytes, addr: tuple[str | Any, int]) -> None:
        if data[:2] == b"\x00\x00" and self.transport is not None:  # NAT_CONNECT
            self.clients.append((str(addr[0]), int(addr[1])))
            self.transport.sendto(self.server_info, addr)


def _multicast_sender() -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton(LOCAL))
    sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 0)
    sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
    return sock


@pytest.mark.asyncio
@pytest.mark.parametrize("mode", ["multicast", "unicast"])
async def test_real_session_replayed_through_the_client(mode: str) -> None:
    session = motive21_session()
    infos = [c for c in session if c.kind == "ServerInfoMessage"]
    frames = [c for c in session if c.kind == "MocapFrameMessage"]
    assert (len(infos), len(frames)) == (2, 518)
    loop = asyncio.get_running_loop()
    transport, motive = await loop.create_datagram_endpoint(
        lambda: _CapturedMotive(infos[0].data), local_addr=(LOCAL, 0)
    )
    data_port = free_udp_port()
    cfg = NatNetConfig(
        host=LOCAL,
        command_port=int(transport.get_extra_info("sockname")[1]),
        mode=mode,  # type: ignore[arg-type]
        local=LOCAL,
        group=GROUP,
        data_port=data_port if mode == "multicast" else None,
        keepalive_s=0.05,
    )
    sender = _multicast_sender()
    client = RecordingClient(cfg, object_id=2)  # no version given: learnt by connecting
    try:
        async with client:
            await wait_until(lambda: client.ready, "the server info")
            assert client.version == V30
            assert motive.clients == [client.command_address]  # from the command socket
            for capture in frames:
                if mode == "multicast":
                    sender.sendto(capture.data, (GROUP, data_port))
                else:
                    assert motive.transport is not None
                    motive.transport.sendto(capture.data, client.local_address)
                await asyncio.sleep(0.0005)
            await wait_until(lambda: client.stats.datagrams >= 1 + len(frames), "every frame")
            if mode == "multicast" and client.stats.frames == 0:
                pytest.skip("multicast is not looped back on this host")
    finally:
        sender.close()
        transport.close()
    st = client.stats
    assert (st.frames, st.parse_errors, st.frames_skipped) == (518, 0, 0)
    assert (st.frames_not_tracked, st.frames_without_body, st.bodies_seen) == (0, 0, {2})
    assert client.server_info is not None
    assert client.server_info.data_port == 1511
    assert client.server_info.multicast_address == (239, 255, 42, 99)
    assert len(client.samples) == 518
    frame_of = MotiveFrame()  # Motive's defaults: Y-up metres; identity calibration
    for sample, capture in zip(client.samples, frames, strict=True):
        body = capture.expected["rigid_bodies"][0]
        assert sample.valid
        assert sample.object_id == 2
        assert sample.source_time == capture.expected["timestamp"]
        want = frame_of.array_position(body["position"])
        assert sample.position == pytest.approx(tuple(want), abs=1e-9)
        assert sample.error_mm == pytest.approx(body["mean_error"] * 1000.0)
    # The body sat still 1.45 m up (Motive's +y), 0.73 m along Motive's −z (array +y).
    assert client.samples[0].position == pytest.approx((174.4, 734.3, 1447.1), abs=0.1)
    times = [s.time for s in client.samples]
    assert times == sorted(times)
