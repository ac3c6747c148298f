"""OptiTrack NatNet client: one rigid body, streamed by Motive, as an ObjectTracker.

Transport: asyncio UDP (``loop.create_datagram_endpoint``), two sockets as the
NatNet SDK has them:

* a **command socket** bound to ``local``:0 (an ephemeral port of its own), from
  which ``NAT_CONNECT``, requests and (unicast) ``NAT_KEEPALIVE`` go to
  ``host``:1510 and to which Motive replies — so several clients on one host
  each get their own reply;
* **multicast** (Motive's default): a data socket bound to the data port (1511,
  shared with other clients on the host) and joined to the group
  (239.255.42.99) on ``local``. **Unicast**: Motive streams frames to the
  address the connect came from, so the command socket receives them too
  (bound to ``local``:``data_port``, 0 = any free port).

The stream version is learned as the SDK does, by connecting, also when no
host is given (then the server is the sender of the first multicast frame) or
``version=`` is (see :mod:`~tilenet.tracking.natnet_session` and
:mod:`~tilenet.tracking.natnet_config`). A malformed datagram is counted in
:attr:`NatNetClient.stats` and skipped; frames not parsed yet (version
unknown, bitstream changing) are counted as ``frames_skipped``.

The frame's rigid body ``object_id`` becomes one :class:`TrackSample` in the
array frame through :class:`~tilenet.tracking.mocap_frame.MotiveFrame` (mm,
Y-up → Z-up, then ``array_from_mocap``). Yaw is the heading in the array xy
plane of the body's x axis. A body that Motive flags not tracked (params bit
0 clear), that is missing from the frame, or has a non-finite position yields
``TrackSample.lost``.

Time: ``TrackSample.time`` is the loop clock at arrival (the tracker's clock);
``source_time`` is the frame's Motive timestamp (s since Motive started),
kept for recordings and latency analysis, never mixed with the loop clock.
"""

from __future__ import annotations

import asyncio
import math
import socket
import struct
from collections.abc import Coroutine
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import structlog

from tilenet.tracking.base import ObjectTracker, TrackSample
from tilenet.tracking.calibration import RigidTransform, load_transform
from tilenet.tracking.errors import NatNetParseError
from tilenet.tracking.mocap_frame import MotiveFrame, matrix_from_quaternion, zup_from_yup
from tilenet.tracking.natnet_config import (
    DEFAULT_COMMAND_PORT,
    DEFAULT_DATA_PORT,
    DEFAULT_MULTICAST_GROUP,
    NatNetConfig,
    parse_natnet_url,
)
from tilenet.tracking.natnet_session import NatNetSession, SkippedFrame
from tilenet.tracking.natnet_types import (
    CommandResponse,
    FrameOfData,
    NatNetVersion,
    RigidBody,
    ServerInfo,
)

__all__ = [
    "DEFAULT_COMMAND_PORT",
    "DEFAULT_DATA_PORT",
    "DEFAULT_MULTICAST_GROUP",
    "NatNetClient",
    "NatNetConfig",
    "NatNetStats",
    "matrix_from_quaternion",
    "parse_natnet_url",
    "zup_from_yup",
]

_log = structlog.get_logger("tilenet.tracking.natnet")


@dataclass
class NatNetStats:
    """Counters since start. ``parse_errors`` counts datagrams skipped as malformed;
    ``frames_skipped`` frames not parsed because the version was not known."""

    datagrams: int = 0
    frames: int = 0
    parse_errors: int = 0
    server_infos: int = 0
    responses: int = 0
    other_messages: int = 0
    frames_skipped: int = 0
    frames_without_body: int = 0
    frames_not_tracked: int = 0
    send_errors: int = 0
    last_parse_error: NatNetParseError | None = None
    bodies_seen: set[int] = field(default_factory=set)


class _Protocol(asyncio.DatagramProtocol):
    def __init__(self, client: NatNetClient) -> None:
        self.client = client

    def datagram_received(self, data: bytes, addr: tuple[str | Any, int]) -> None:
        self.client._on_datagram(data, str(addr[0]))

    def error_received(self, exc: Exception) -> None:
        self.client._on_socket_error(exc)

    def connection_lost(self, exc: Exception | None) -> None:
        if exc is not None:
            self.client._on_socket_error(exc)


def _multicast_data_socket(cfg: NatNetConfig) -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM, socket.IPPROTO_UDP)
    try:
        # Several clients on one host share Motive's data port.
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        if hasattr(socket, "SO_REUSEPORT"):
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
        sock.bind(("", cfg.bind_port))
        mreq = struct.pack("=4s4s", socket.inet_aton(cfg.group), socket.inet_aton(cfg.local))
        sock.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, mreq)
        sock.setblocking(False)
    except BaseException:
        sock.close()
        raise
    return sock


def _command_socket(cfg: NatNetConfig) -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM, socket.IPPROTO_UDP)
    try:
        port = cfg.bind_port if cfg.mode == "unicast" else 0
        sock.bind((cfg.local, port))
        if cfg.ttl is not None:
            sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, cfg.ttl)
        sock.setblocking(False)
    except BaseException:
        sock.close()
        raise
    return sock


class NatNetClient(ObjectTracker):
    """Tracks rigid body ``object_id`` from a Motive NatNet stream.

    ``array_from_mocap`` maps Z-up mocap mm to the array frame; when None it is
    loaded from ``config.calibration`` if set, else identity (the mocap origin
    and axes are taken as the array's).
    """

    def __init__(
        self,
        config: NatNetConfig,
        object_id: int,
        *,
        array_from_mocap: RigidTransform | None = None,
    ) -> None:
        super().__init__(name=f"natnet body {object_id}", timeout_s=config.timeout_s)
        self.config = config
        self.object_id = object_id
        if array_from_mocap is None and config.calibration is not None:
            array_from_mocap = load_transform(config.calibration)
        self.array_from_mocap = array_from_mocap or RigidTransform.identity()
        self.motive_frame = MotiveFrame(config.up, config.units, self.array_from_mocap)
        self.stats = NatNetStats()
        self.session = NatNetSession(
            host=config.host,
            command_port=config.command_port,
            unicast=config.mode == "unicast",
            assumed_version=config.version,
            retry_s=config.connect_retry_s,
            keepalive_s=config.keepalive_s,
        )
        self._command: asyncio.DatagramTransport | None = None
        self._data: asyncio.DatagramTransport | None = None
        self._logged_version: NatNetVersion | None = None

    @classmethod
    def from_url(
        cls, url: str, object_id: int, *, array_from_mocap: RigidTransform | None = None
    ) -> NatNetClient:
        return cls(parse_natnet_url(url), object_id, array_from_mocap=array_from_mocap)

    @property
    def server_info(self) -> ServerInfo | None:
        """The server's latest ``NAT_SERVERINFO``, None before it answered."""
        return self.session.server_info

    @property
    def ready(self) -> bool:
        """True once the server has stated its stream version: frames are parsed with it."""
        return self.session.version is not None and not self.session.handshake_pending

    @property
    def version(self) -> NatNetVersion | None:
        """The stream version frames are parsed with now; None while unknown."""
        return self.session.version

    @property
    def command_address(self) -> tuple[str, int]:
        """(ip, port) of the command socket; valid once entered."""
        return self._sockname(self._command)

    @property
    def local_address(self) -> tuple[str, int]:
        """(ip, port) frames arrive at: the data socket (multicast) or the command socket."""
        return self._sockname(self._data or self._command)

    def _sockname(self, transport: asyncio.DatagramTransport | None) -> tuple[str, int]:
        if transport is None:
            raise RuntimeError(f"{self.name}: not open")
        host, port = transport.get_extra_info("sockname")[:2]
        return (str(host), int(port))

    # ---- lifetime ------------------------------------------------------------------------

    async def _open(self) -> None:
        loop = asyncio.get_running_loop()
        cfg = self.config
        self._command, _ = await loop.create_datagram_endpoint(
            lambda: _Protocol(self), sock=_command_socket(cfg)
        )
        if cfg.mode == "multicast":
            self._data, _ = await loop.create_datagram_endpoint(
                lambda: _Protocol(self), sock=_multicast_data_socket(cfg)
            )
        _log.info(
            "natnet.open",
            mode=cfg.mode,
            local=self.local_address,
            command=self.command_address,
            host=cfg.host,
            object_id=self.object_id,
        )

    async def _release(self) -> None:
        for transport in (self._data, self._command):
            if transport is not None:
                transport.close()
        self._data = self._command = None

    def _background(self) -> list[Coroutine[Any, Any, None]]:
        return [self._command_loop()]

    async def _command_loop(self) -> None:
        """Connect until answered, keep-alives (unicast), version re-learning."""
        loop = asyncio.get_running_loop()
        while True:
            next_poll = self._flush_commands()
            await asyncio.sleep(max(0.0, next_poll - loop.time()))

    def _flush_commands(self) -> float:
        packets, next_poll = self.session.poll(asyncio.get_running_loop().time())
        target = self.session.command_target
        if target is not None:
            for packet in packets:
                self._send(packet, target)
        return next_poll

    def _send(self, packet: bytes, target: tuple[str, int]) -> None:
        if self._command is None or self._command.is_closing():
            return
        try:
            self._command.sendto(packet, target)
        except OSError as exc:
            self._on_socket_error(exc)

    # ---- receiving -----------------------------------------------------------------------

    def _on_socket_error(self, exc: Exception) -> None:
        # An ICMP port-unreachable (Motive not yet running) lands here; keep going.
        self.stats.send_errors += 1
        _log.debug("natnet.socket_error", error=repr(exc), count=self.stats.send_errors)

    def _on_datagram(self, data: bytes, source_host: str) -> None:
        st = self.stats
        st.datagrams += 1
        try:
            message = self.session.receive(data, source_host)
        except NatNetParseError as exc:
            st.parse_errors += 1
            st.last_parse_error = exc
            if st.parse_errors == 1 or st.parse_errors % 1000 == 0:
                _log.warning("natnet.parse_error", error=str(exc), count=st.parse_errors)
            return
        if isinstance(message, FrameOfData):
            st.frames += 1
            self._on_frame(message)
        elif isinstance(message, SkippedFrame):
            self._on_skipped(message)
        elif isinstance(message, ServerInfo):
            st.server_infos += 1
        elif isinstance(message, CommandResponse):
            st.responses += 1
        else:
            st.other_messages += 1
        self._log_version()
        if not self.closed:
            self._flush_commands()  # replies the message asked for (connect, Bitstream)

    def _on_skipped(self, skipped: SkippedFrame) -> None:
        self.stats.frames_skipped += 1
        if self.stats.frames_skipped in (1, 1000) or skipped.reason == "bitstream changed":
            _log.warning(
                "natnet.frames_skipped",
                reason=skipped.reason,
                count=self.stats.frames_skipped,
                server=self.session.command_target,
                unsupported=self.session.unsupported_version,
            )

    def _log_version(self) -> None:
        version = self.session.version
        if version is None or version == self._logged_version:
            return
        info = self.session.server_info
        _log.info(
            "natnet.version",
            parsing_as=version,
            assumed=self.config.version,
            application=None if info is None else info.application_name,
            natnet_version=None if info is None else info.natnet_version,
        )
        self._logged_version = version

    def _on_frame(self, frame: FrameOfData) -> None:
        now = asyncio.get_running_loop().time()
        for seen in frame.rigid_bodies:
            self.stats.bodies_seen.add(seen.id)
        body = frame.rigid_body(self.object_id)
        if body is None:
            self.stats.frames_without_body += 1
            self._publish(
                TrackSample.lost(now, object_id=self.object_id, source_time=frame.timestamp)
            )
            return
        self._publish(self.sample_from_body(body, now, frame.timestamp))

    def sample_from_body(self, body: RigidBody, now: float, source_time: float) -> TrackSample:
        """Convert one streamed rigid body to an array-frame sample at loop time ``now``."""
        pos = self.motive_frame.array_position(body.position)
        if not body.tracking_valid or not bool(np.all(np.isfinite(pos))):
            self.stats.frames_not_tracked += 1
            return TrackSample.lost(now, object_id=self.object_id, source_time=source_time)
        m = self.motive_frame.array_rotation(body.orientation)
        yaw = math.atan2(float(m[1, 0]), float(m[0, 0]))
        err = body.mean_error * self.motive_frame.mm_per_unit
        return TrackSample(
            time=now,
            x=float(pos[0]),
            y=float(pos[1]),
            z=float(pos[2]),
            valid=True,
            yaw=yaw,
            source_time=source_time,
            object_id=self.object_id,
            error_mm=err if math.isfinite(err) else None,
        )
