"""A simulated OptiTrack Motive: a NatNet server on real UDP sockets.

:class:`SimulatedMotive` answers the NatNet command channel as Motive does and
streams ``NAT_FRAMEOFDATA`` at a fixed rate from a pose source, in the same
packet layout as the real captures (``/work/shared/data/natnet``): NatNet 3.0
like Motive 2.1, or 4.1 like Motive 3.1 (2.x to 4.x can be encoded).

Sockets (like Motive, whose command socket is 1510 and data socket 1511):

* a **command socket** on ``host``:``command_port`` (0 = any free port):
  ``NAT_CONNECT`` → ``NAT_SERVERINFO`` (and registers a unicast client),
  ``NAT_DISCOVERY`` → ``NAT_SERVERINFO``, ``NAT_KEEPALIVE`` keeps a unicast
  client registered, ``NAT_ECHOREQUEST`` → ``NAT_ECHORESPONSE`` (the request's
  stamp and the server clock), ``NAT_REQUEST "Bitstream"`` →
  ``"Bitstream,M.m.0.0"`` and ``"Bitstream,M.m"`` switches the stream version
  (NatNet ≥ 4 only, as Motive 3; the next frame carries the
  "bitstream version changed" flag); anything else → ``NAT_UNRECOGNIZED_REQUEST``;
* a **data socket** that frames are sent from: to the multicast
  ``group``:``data_port`` (``mode="multicast"``, out of ``multicast_interface``
  — default ``host`` — with TTL ``multicast_ttl``, 0 keeps them on this host)
  or to every registered unicast client (``mode="unicast"``; one not heard for
  ``client_timeout_s`` is dropped). Clients that join the group on their
  default interface (``natnet://127.0.0.1``, ``local`` 0.0.0.0) need
  ``multicast_interface="0.0.0.0"``: frames then leave by the default route and
  loop back to them; clients joined on loopback (``local=127.0.0.1``) need the
  default, loopback.

Frames: rigid bodies from ``pose_source()`` — an iterable of :class:`BodyPose`
or ``(rigid_body_id, position_mm, quaternion, tracking_valid)`` in the
**array frame** — converted to what Motive would stream with
:class:`~tilenet.tracking.mocap_frame.MotiveFrame` (Y-up metres by default,
the inverse of the calibration ``array_from_mocap``), so a client with the
same calibration recovers the array-frame pose. Frame numbers count up from
``first_frame_number``; ``timestamp`` is frame number / rate (as Motive's);
the three clock stamps are the loop time of sending in ticks of
``clock_frequency_hz``. A tick that comes late by more than a frame period is
dropped, as a loaded Motive drops frames, never sent in a burst.

What it does not model: camera noise, marker data, model definitions
(``NAT_REQUEST_MODELDEF`` is unrecognised), latency between exposure and
transmission, or network loss. Time is the event loop's clock only.
"""

from __future__ import annotations

import asyncio
import math
import socket
import struct
from collections.abc import Callable, Coroutine, Iterable, Sequence
from dataclasses import dataclass, field
from types import TracebackType
from typing import Any, Literal, Self

import numpy as np

from tilenet.tracking.errors import NatNetParseError
from tilenet.tracking.mocap_frame import MotiveFrame
from tilenet.tracking.natnet_packets import (
    encode_echo_response,
    encode_frame_of_data,
    encode_packet,
    encode_response,
    encode_server_info,
    parse_header,
)
from tilenet.tracking.natnet_types import (
    FRAME_PARAM_BITSTREAM_CHANGED,
    NAT_CONNECT,
    NAT_DISCOVERY,
    NAT_ECHOREQUEST,
    NAT_KEEPALIVE,
    NAT_REQUEST,
    NAT_UNRECOGNIZED_REQUEST,
    CommandResponse,
    FrameOfData,
    NatNetVersion,
    RigidBody,
    ServerInfo,
    check_version,
)

__all__ = [
    "BodyPose",
    "FakeMotiveServer",
    "MotiveStats",
    "PoseSource",
    "SimulatedMotive",
    "body_pose_from_yaw",
    "motive_body_from_array",
]

Quaternion = tuple[float, float, float, float]


@dataclass(frozen=True, slots=True)
class BodyPose:
    """One rigid body as the simulated cameras see it, in the array frame.

    ``position_mm`` (x, y, z) mm; ``quaternion`` (qx, qy, qz, qw) orientation
    in the array frame; ``tracking_valid`` False streams the body flagged not
    tracked (what Motive does for an occluded body).
    """

    rigid_body_id: int
    position_mm: tuple[float, float, float]
    quaternion: Quaternion = (0.0, 0.0, 0.0, 1.0)
    tracking_valid: bool = True


PoseLike = BodyPose | tuple[int, Sequence[float], Sequence[float], bool]
#: ``() -> iterable of BodyPose | (rigid_body_id, position_mm, quaternion, tracking_valid)``.
PoseSource = Callable[[], Iterable[PoseLike]]


def body_pose_from_yaw(
    rigid_body_id: int,
    position_mm: Sequence[float],
    yaw: float = 0.0,
    *,
    tracking_valid: bool = True,
) -> BodyPose:
    """A body at ``position_mm`` (array frame) turned ``yaw`` rad about array +z."""
    s, c = math.sin(yaw / 2), math.cos(yaw / 2)
    x, y, z = (float(v) for v in position_mm)
    return BodyPose(rigid_body_id, (x, y, z), (0.0, 0.0, s, c), tracking_valid)


def _as_body_pose(pose: PoseLike) -> BodyPose:
    if isinstance(pose, BodyPose):
        return pose
    body_id, position, quat, valid = pose
    p = tuple(float(v) for v in position)
    q = tuple(float(v) for v in quat)
    if len(p) != 3 or len(q) != 4:
        raise ValueError(
            f"a pose is (rigid_body_id, (x, y, z) mm, (qx, qy, qz, qw), tracking_valid),"
            f" got {pose!r}"
        )
    return BodyPose(int(body_id), (p[0], p[1], p[2]), (q[0], q[1], q[2], q[3]), bool(valid))


@dataclass
class MotiveStats:
    """Counters since start."""

    connects: int = 0
    discoveries: int = 0
    keepalives: int = 0
    echo_requests: int = 0
    requests: int = 0
    unrecognized: int = 0
    bad_commands: int = 0
    frames_sent: int = 0
    frames_dropped_late: int = 0
    send_errors: int = 0
    requests_seen: list[str] = field(default_factory=list)


class _Protocol(asyncio.DatagramProtocol):
    def __init__(self, server: SimulatedMotive) -> None:
        self.server = server

    def datagram_received(self, data: bytes, addr: tuple[str | Any, int]) -> None:
        self.server._on_command(data, (str(addr[0]), int(addr[1])))

    def error_received(self, exc: Exception) -> None:
        self.server.stats.send_errors += 1


def _free_udp_port(host: str) -> int:
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        probe.bind((host, 0))
        return int(probe.getsockname()[1])
    finally:
        probe.close()


def _ipv4_bytes(address: str) -> tuple[int, int, int, int]:
    a, b, c, d = socket.inet_aton(address)
    return (a, b, c, d)


def _application_version(version: NatNetVersion) -> tuple[int, int, int, int]:
    # Motive 2.1 streams NatNet 3.0 (the capture); Motive 3.1 streams 4.1.
    return (2, 1, 0, 0) if version < (4, 0) else (3, version[1], 0, 0)


class SimulatedMotive:
    """A NatNet server streaming ``pose_source`` at ``rate_hz`` (see module doc).

    Use as ``async with SimulatedMotive(...) as motive:``; the stream runs in
    a ``TaskGroup`` the server owns (no stream without a ``pose_source``: then
    send frames with :meth:`send_bodies`). ``version`` is the NatNet version
    it reports and streams; ``motive_frame`` says how Motive's axes, units and
    origin relate to the array frame.
    """

    def __init__(
        self,
        pose_source: PoseSource | None = None,
        *,
        version: NatNetVersion = (3, 0),
        rate_hz: float = 120.0,
        mode: Literal["multicast", "unicast"] = "multicast",
        host: str = "127.0.0.1",
        command_port: int = 0,
        data_port: int = 0,
        group: str = "239.255.42.99",
        multicast_interface: str | None = None,
        multicast_ttl: int = 0,
        motive_frame: MotiveFrame | None = None,
        application_name: str = "Motive",
        clock_frequency_hz: int = 10_000_000,
        client_timeout_s: float = 5.0,
        first_frame_number: int = 1,
    ) -> None:
        check_version(version)
        if not (rate_hz > 0 and math.isfinite(rate_hz)):
            raise ValueError(f"rate_hz must be > 0, got {rate_hz!r}")
        if mode not in ("multicast", "unicast"):
            raise ValueError(f"mode must be 'multicast' or 'unicast', got {mode!r}")
        if not client_timeout_s > 0 or clock_frequency_hz <= 0:
            raise ValueError("client_timeout_s and clock_frequency_hz must be > 0")
        self.pose_source = pose_source
        self.natnet_version = version
        self.version = version  #: the stream (bitstream) version, changed by "Bitstream,M.m"
        self.rate_hz = float(rate_hz)
        self.mode = mode
        self.host = host
        self.group = group
        self.multicast_interface = host if multicast_interface is None else multicast_interface
        self.multicast_ttl = multicast_ttl
        self.motive_frame = motive_frame or MotiveFrame()
        self.application_name = application_name
        self.clock_frequency_hz = int(clock_frequency_hz)
        self.client_timeout_s = float(client_timeout_s)
        self.stats = MotiveStats()
        self._next_frame_number = first_frame_number
        self._requested_ports = (command_port, data_port)
        self._data_port = data_port
        self._clients: dict[tuple[str, int], float] = {}
        self._flag_next_frame = False
        self._command: asyncio.DatagramTransport | None = None
        self._data: asyncio.DatagramTransport | None = None
        self._tg: asyncio.TaskGroup | None = None
        self._tasks: list[asyncio.Task[None]] = []

    # ---- addresses and state ----------------------------------------------------------------

    @property
    def command_port(self) -> int:
        """The UDP port commands are answered on."""
        return self._port_of(self._command)

    @property
    def data_port(self) -> int:
        """Multicast: the group port frames go to; unicast: the data socket's port (0 unopened)."""
        if self.mode == "multicast" or self._data is None:
            return self._data_port
        return self._port_of(self._data)

    def _port_of(self, transport: asyncio.DatagramTransport | None) -> int:
        if transport is None:
            raise RuntimeError("SimulatedMotive is not open")
        return int(transport.get_extra_info("sockname")[1])

    @property
    def url(self) -> str:
        """A ``natnet://`` URL a client on this host can use to reach this server."""
        query = f"mode={self.mode}&local={self.host}"
        if self.mode == "multicast":
            query += f"&group={self.group}&data_port={self.data_port}"
        return f"natnet://{self.host}:{self.command_port}?{query}"

    @property
    def server_info(self) -> ServerInfo:
        """What ``NAT_CONNECT`` is answered with."""
        return ServerInfo(
            self.application_name,
            _application_version(self.natnet_version),
            (self.natnet_version[0], self.natnet_version[1], 0, 0),
            data_port=self.data_port,
            multicast=self.mode == "multicast",
            multicast_address=_ipv4_bytes(self.group),
            high_resolution_clock_frequency=self.clock_frequency_hz,
        )

    @property
    def clients(self) -> set[tuple[str, int]]:
        """Unicast clients registered by connect or keep-alive and not timed out."""
        return set(self._clients)

    @property
    def next_frame_number(self) -> int:
        """The number the next frame will carry (a pose source may key its poses by it)."""
        return self._next_frame_number

    def ticks(self, now: float) -> int:
        """Loop time ``now`` (s) in ticks of the server's high-resolution clock."""
        return max(0, round(now * self.clock_frequency_hz))

    # ---- lifetime -----------------------------------------------------------------------

    def _make_sockets(self) -> tuple[socket.socket, socket.socket]:
        command = socket.socket(socket.AF_INET, socket.SOCK_DGRAM, socket.IPPROTO_UDP)
        data = socket.socket(socket.AF_INET, socket.SOCK_DGRAM, socket.IPPROTO_UDP)
        try:
            command.bind((self.host, self._requested_ports[0]))
            iface = self.multicast_interface
            data.bind((iface if self.mode == "multicast" else self.host, 0))
            data.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton(iface))
            data.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, self.multicast_ttl)
            data.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
            for sock in (command, data):
                sock.setblocking(False)
        except BaseException:
            command.close()
            data.close()
            raise
        return command, data

    async def __aenter__(self) -> Self:
        loop = asyncio.get_running_loop()
        command, data = self._make_sockets()
        if self.mode == "multicast" and self._data_port == 0:
            self._data_port = _free_udp_port(self.host)
        self._command, _ = await loop.create_datagram_endpoint(
            lambda: _Protocol(self), sock=command
        )
        self._data, _ = await loop.create_datagram_endpoint(lambda: _Protocol(self), sock=data)
        tg = asyncio.TaskGroup()
        await tg.__aenter__()
        self._tg = tg
        self._tasks = [tg.create_task(coro) for coro in self.background()]
        return self

    async def __aexit__(
        self, et: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None
    ) -> None:
        try:
            if self._tg is not None:
                for task in self._tasks:  # the stream never ends by itself
                    task.cancel()
                await self._tg.__aexit__(None, None, None)
        finally:
            self._tg = None
            for transport in (self._command, self._data):
                if transport is not None:
                    transport.close()
            self._command = self._data = None

    # ---- commands (sans-I/O: bytes in, replies out) -------------------------------------------

    def handle_command(
        self, data: bytes, addr: tuple[str, int], now: float
    ) -> list[tuple[bytes, tuple[str, int]]]:
        """The replies to one command datagram from ``addr`` at loop time ``now`` (s)."""
        try:
            message_id, end = parse_header(data)
        except NatNetParseError:
            self.stats.bad_commands += 1
            return []
        payload = data[4:end]
        if message_id == NAT_CONNECT:
            self.stats.connects += 1
            self._clients[addr] = now
            return [(encode_server_info(self.server_info), addr)]
        if message_id == NAT_DISCOVERY:
            self.stats.discoveries += 1
            return [(encode_server_info(self.server_info), addr)]
        if message_id == NAT_KEEPALIVE:
            self.stats.keepalives += 1
            self._clients[addr] = now
            return []
        if message_id == NAT_ECHOREQUEST and len(payload) == 8:
            self.stats.echo_requests += 1
            (stamp,) = struct.unpack("<Q", payload)
            return [(encode_echo_response(stamp, self.ticks(now)), addr)]
        if message_id == NAT_REQUEST:
            text = payload.split(b"\x00", 1)[0].decode("utf-8", errors="replace")
            return [(self._answer_request(text), addr)]
        self.stats.unrecognized += 1
        return [(encode_packet(NAT_UNRECOGNIZED_REQUEST, b""), addr)]

    def _answer_request(self, text: str) -> bytes:
        self.stats.requests += 1
        self.stats.requests_seen.append(text)
        command, _, argument = text.partition(",")
        if command.strip().lower() == "bitstream" and self.natnet_version >= (4, 0):
            if not argument:
                major, minor = self.version
                return encode_response(CommandResponse(text=f"Bitstream,{major}.{minor}.0.0"))
            bits = argument.split(".")
            if len(bits) >= 2 and all(b.strip().isdigit() for b in bits[:2]):
                wanted = (int(bits[0]), int(bits[1]))
                if (3, 0) <= wanted <= self.natnet_version:
                    self.set_stream_version(wanted)
                    return encode_response(CommandResponse(code=0))
        self.stats.unrecognized += 1
        return encode_packet(NAT_UNRECOGNIZED_REQUEST, b"")

    def set_stream_version(self, version: NatNetVersion) -> None:
        """Stream ``version`` from the next frame on, flagged "bitstream version changed"."""
        check_version(version)
        if version != self.version:
            self.version = version
            self._flag_next_frame = True

    def _on_command(self, data: bytes, addr: tuple[str, int]) -> None:
        now = asyncio.get_running_loop().time()
        for reply, to in self.handle_command(data, addr, now):
            self._sendto(self._command, reply, to)

    # ---- frames -------------------------------------------------------------------------------

    def _sendto(
        self, transport: asyncio.DatagramTransport | None, data: bytes, to: tuple[str, int]
    ) -> None:
        if transport is None or transport.is_closing():
            raise RuntimeError("SimulatedMotive is not open")
        try:
            transport.sendto(data, to)
        except OSError:
            self.stats.send_errors += 1

    def _destinations(self, now: float) -> list[tuple[str, int]]:
        if self.mode == "multicast":
            return [(self.group, self.data_port)]
        stale = [a for a, heard in self._clients.items() if now - heard > self.client_timeout_s]
        for addr in stale:
            del self._clients[addr]
        return sorted(self._clients)

    def send_raw(self, data: bytes, to: tuple[str, int] | None = None) -> None:
        """Send ``data`` from the data socket to ``to``, or where frames go."""
        now = asyncio.get_running_loop().time()
        for addr in [to] if to is not None else self._destinations(now):
            self._sendto(self._data, data, addr)

    def send_frame(self, frame: FrameOfData, to: tuple[str, int] | None = None) -> None:
        """Send ``frame`` in the current stream version's layout."""
        self.send_raw(encode_frame_of_data(frame, self.version), to)
        self.stats.frames_sent += 1

    def frame_of(self, poses: Iterable[PoseLike], now: float) -> FrameOfData:
        """The next frame (numbered, stamped at loop time ``now``) holding ``poses``."""
        bodies = tuple(self.rigid_body(_as_body_pose(p)) for p in poses)
        return self.frame_of_bodies(bodies, now)

    def frame_of_bodies(
        self, bodies: Sequence[RigidBody], now: float, *, timestamp: float | None = None
    ) -> FrameOfData:
        """The next frame holding ``bodies`` as streamed (Motive units and axes)."""
        number = self._next_frame_number
        self._next_frame_number += 1
        stamp = self.ticks(now)
        params = FRAME_PARAM_BITSTREAM_CHANGED if self._flag_next_frame else 0
        self._flag_next_frame = False
        return FrameOfData(
            number,
            rigid_bodies=tuple(bodies),
            timestamp=number / self.rate_hz if timestamp is None else timestamp,
            stamp_camera_mid_exposure=stamp,
            stamp_data_received=stamp,
            stamp_transmit=stamp,
            params=params,
        )

    def rigid_body(self, pose: BodyPose) -> RigidBody:
        """What Motive streams for ``pose``; a non-finite pose is streamed not tracked."""
        finite = np.all(np.isfinite(pose.position_mm)) and np.all(np.isfinite(pose.quaternion))
        if not finite:
            return RigidBody(pose.rigid_body_id, (0.0, 0.0, 0.0), params=0)
        position, quat = self.motive_frame.streamed_from_array(pose.position_mm, pose.quaternion)
        return RigidBody(pose.rigid_body_id, position, quat, 0.0, 1 if pose.tracking_valid else 0)

    def send_bodies(
        self,
        bodies: Sequence[RigidBody],
        *,
        timestamp: float | None = None,
        to: tuple[str, int] | None = None,
    ) -> None:
        """One frame holding ``bodies`` (already in Motive's units and axes)."""
        now = asyncio.get_running_loop().time()
        self.send_frame(self.frame_of_bodies(bodies, now, timestamp=timestamp), to)

    async def stream(self) -> None:
        """Send one frame of ``pose_source()`` every 1 / ``rate_hz`` s until cancelled."""
        if self.pose_source is None:
            raise RuntimeError("SimulatedMotive.stream needs a pose_source")
        loop = asyncio.get_running_loop()
        period = 1.0 / self.rate_hz
        t0 = loop.time()
        tick = 0
        while True:
            now = loop.time()
            late = int((now - (t0 + tick * period)) / period)
            if late > 0:  # a loaded loop: drop the missed frames, never burst
                self.stats.frames_dropped_late += late
                tick += late
                self._next_frame_number += late
            self.send_frame(self.frame_of(self.pose_source(), now))
            tick += 1
            await asyncio.sleep(max(0.0, t0 + tick * period - loop.time()))

    def background(self) -> list[Coroutine[Any, Any, None]]:
        """The coroutines ``__aenter__`` starts (the stream, with a pose source)."""
        return [self.stream()] if self.pose_source is not None else []


# ---- the former test helpers ------------------------------------------------------------


def motive_body_from_array(
    body_id: int,
    position_mm: Sequence[float],
    *,
    yaw: float = 0.0,
    tracked: bool = True,
    up: Literal["y", "z"] = "y",
    units: Literal["m", "mm"] = "m",
    mean_error_mm: float = 0.0,
) -> RigidBody:
    """The rigid body Motive would stream for an array-frame pose (identity calibration).

    mm → ``units``; Z-up → Y-up ``(x, y, z) → (x, z, −y)`` when ``up="y"``;
    ``yaw`` about array +z becomes a rotation about Motive's up axis.
    """
    frame = MotiveFrame(up, units)
    pose = body_pose_from_yaw(body_id, position_mm, yaw)
    position, quat = frame.streamed_from_array(pose.position_mm, pose.quaternion)
    return RigidBody(body_id, position, quat, mean_error_mm / frame.mm_per_unit, int(tracked))


class FakeMotiveServer(SimulatedMotive):
    """A :class:`SimulatedMotive` with no stream of its own, as the tests used it.

    Unicast: clients register with ``NAT_CONNECT`` or ``NAT_KEEPALIVE``;
    :meth:`send_bodies` / :meth:`send_frame` / :meth:`send_raw` go to each of
    them, or to ``to`` (a multicast group too: ``multicast_interface`` and
    ``multicast_ttl`` set how; TTL 0 keeps datagrams on this host).
    """

    def __init__(
        self,
        *,
        host: str = "127.0.0.1",
        command_port: int = 0,
        version: NatNetVersion = (4, 1),
        application_name: str = "tilenet fake Motive",
        multicast_interface: str | None = None,
        multicast_ttl: int = 0,
    ) -> None:
        super().__init__(
            None,
            version=version,
            mode="unicast",
            host=host,
            command_port=command_port,
            multicast_interface=multicast_interface,
            multicast_ttl=multicast_ttl,
            application_name=application_name,
        )

    @property
    def connects(self) -> int:
        return self.stats.connects

    @property
    def keepalives(self) -> int:
        return self.stats.keepalives
