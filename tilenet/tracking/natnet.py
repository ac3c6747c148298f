"""OptiTrack NatNet client: one rigid body, streamed by Motive, as an ObjectTracker.

Transport: asyncio UDP (``loop.create_datagram_endpoint``), one socket.

* **multicast** (Motive's default): bind the data port (1511) on all interfaces
  and join the group (239.255.42.99) on ``local``. If the stream version is not
  given, one ``NAT_CONNECT`` is sent to the command port to learn it.
* **unicast**: bind ``local``:``data_port`` (0 = any free port), send
  ``NAT_CONNECT`` to ``host``:1510 until ``NAT_SERVERINFO`` answers, then
  ``NAT_KEEPALIVE`` every ``keepalive_s``. Motive streams unicast frames to the
  address these came from, so commands and data share the socket.

Each ``NAT_FRAMEOFDATA`` is parsed by :mod:`tilenet.tracking.natnet_packets`;
a malformed datagram is counted in :attr:`NatNetClient.stats` and skipped. The
frame's rigid body ``object_id`` becomes one :class:`TrackSample`:

1. scale to mm (``units``: Motive streams metres by default);
2. Y-up → Z-up when ``up="y"`` (Motive's default): a +90° rotation about x,
   ``(x, y, z) → (x, −z, y)``, applied to positions and orientations;
3. ``array_from_mocap`` (from :mod:`tilenet.tracking.calibration`).

Yaw is the heading in the array xy plane of the body's x axis after these steps.
A body that Motive flags not tracked (params bit 0 clear), that is missing from
the frame, or has a non-finite position yields ``TrackSample.lost``.

URL: ``natnet://HOST[:COMMAND_PORT]?mode=multicast|unicast&local=IP&up=y|z
&units=m|mm&version=4.1&group=239.255.42.99&data_port=1511&keepalive=1.0
&timeout=0.25&calibration=PATH`` (see :func:`parse_natnet_url`); ``calibration``
names a file written by :meth:`CalibrationResult.save`.
"""

from __future__ import annotations

import asyncio
import ipaddress
import math
import socket
import struct
from collections.abc import Coroutine
from dataclasses import dataclass, field, replace
from typing import Any, Literal
from urllib.parse import parse_qs, urlsplit

import numpy as np
import structlog

from tilenet.tracking.base import DEFAULT_TIMEOUT_S, ObjectTracker, TrackSample
from tilenet.tracking.calibration import FloatArray, RigidTransform, load_transform
from tilenet.tracking.errors import NatNetParseError, TrackerUrlError
from tilenet.tracking.natnet_packets import (
    DEFAULT_VERSION,
    FrameOfData,
    NatNetVersion,
    RigidBody,
    ServerInfo,
    encode_connect,
    encode_keepalive,
    parse_packet,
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

DEFAULT_COMMAND_PORT = 1510
DEFAULT_DATA_PORT = 1511
DEFAULT_MULTICAST_GROUP = "239.255.42.99"

_log = structlog.get_logger("tilenet.tracking.natnet")

#: Rotation taking Motive's Y-up world to Z-up: +90° about x.
_ZUP_FROM_YUP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def zup_from_yup(points: Any) -> FloatArray:
    """``(..., 3)`` Y-up coordinates to Z-up: ``(x, y, z) → (x, −z, y)``."""
    p = np.asarray(points, dtype=np.float64)
    out: FloatArray = p @ _ZUP_FROM_YUP.T
    return out


def matrix_from_quaternion(q: tuple[float, float, float, float]) -> FloatArray:
    """Rotation matrix (3, 3) from a quaternion (qx, qy, qz, qw); normalised first."""
    x, y, z, w = q
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not n > 0 or not math.isfinite(n):
        return np.eye(3)
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


@dataclass(frozen=True, slots=True)
class NatNetConfig:
    """Where and how to listen. Ports are UDP ports; ``units`` is what Motive streams."""

    host: str | None = None
    command_port: int = DEFAULT_COMMAND_PORT
    mode: Literal["multicast", "unicast"] = "multicast"
    local: str = "0.0.0.0"
    group: str = DEFAULT_MULTICAST_GROUP
    data_port: int | None = None  # None: 1511 for multicast, any free port for unicast
    up: Literal["y", "z"] = "y"
    units: Literal["m", "mm"] = "m"
    version: NatNetVersion | None = None  # None: learn from NAT_SERVERINFO
    keepalive_s: float = 1.0
    timeout_s: float = DEFAULT_TIMEOUT_S
    ttl: int | None = None  # multicast TTL for our own sends; tests use 0
    calibration: str | None = None  # path of a saved array_from_mocap transform

    @property
    def mm_per_unit(self) -> float:
        return 1000.0 if self.units == "m" else 1.0

    @property
    def bind_port(self) -> int:
        if self.data_port is not None:
            return self.data_port
        return DEFAULT_DATA_PORT if self.mode == "multicast" else 0


def _port(url: str, name: str, raw: str) -> int:
    try:
        value = int(raw)
    except ValueError:
        raise TrackerUrlError(url, name, "a UDP port 0..65535", raw) from None
    if not 0 <= value <= 65535:
        raise TrackerUrlError(url, name, "a UDP port 0..65535", raw)
    return value


def _ipv4(url: str, name: str, raw: str) -> str:
    try:
        return str(ipaddress.IPv4Address(raw))
    except ValueError:
        raise TrackerUrlError(url, name, "an IPv4 address", raw) from None


def parse_natnet_url(url: str) -> NatNetConfig:
    """Parse ``natnet://HOST[:PORT]?key=value&...`` into a :class:`NatNetConfig`.

    Raises :class:`TrackerUrlError` naming the field for anything unknown or bad.
    """
    parts = urlsplit(url)
    if parts.scheme != "natnet":
        raise TrackerUrlError(url, "scheme", "'natnet'", parts.scheme)
    try:
        port = parts.port
    except ValueError:
        raise TrackerUrlError(url, "port", "a UDP port 0..65535", parts.netloc) from None
    query = parse_qs(parts.query, keep_blank_values=True, strict_parsing=False)
    opts: dict[str, str] = {}
    for key, values in query.items():
        if len(values) != 1:
            raise TrackerUrlError(url, key, "one value", values)
        opts[key] = values[0]
    cfg = NatNetConfig(host=parts.hostname or None, command_port=port or DEFAULT_COMMAND_PORT)
    changes: dict[str, Any] = {}
    for key, raw in opts.items():
        if key == "mode":
            if raw not in ("multicast", "unicast"):
                raise TrackerUrlError(url, key, "'multicast' or 'unicast'", raw)
            changes["mode"] = raw
        elif key == "local":
            changes["local"] = _ipv4(url, key, raw)
        elif key == "group":
            addr = _ipv4(url, key, raw)
            if not ipaddress.IPv4Address(addr).is_multicast:
                raise TrackerUrlError(url, key, "a multicast address 224.0.0.0/4", raw)
            changes["group"] = addr
        elif key == "data_port":
            changes["data_port"] = _port(url, key, raw)
        elif key == "up":
            if raw.lower() not in ("y", "z"):
                raise TrackerUrlError(url, key, "'y' or 'z'", raw)
            changes["up"] = raw.lower()
        elif key == "units":
            if raw not in ("m", "mm"):
                raise TrackerUrlError(url, key, "'m' or 'mm'", raw)
            changes["units"] = raw
        elif key == "version":
            bits = raw.split(".")
            if len(bits) < 2 or not all(b.isdigit() for b in bits[:2]):
                raise TrackerUrlError(url, key, "MAJOR.MINOR with major 3 or 4", raw)
            version = (int(bits[0]), int(bits[1]))
            if not 3 <= version[0] <= 4:
                raise TrackerUrlError(url, key, "MAJOR.MINOR with major 3 or 4", raw)
            changes["version"] = version
        elif key in ("keepalive", "timeout"):
            try:
                value = float(raw)
            except ValueError:
                raise TrackerUrlError(url, key, "seconds > 0", raw) from None
            if not (value > 0 and math.isfinite(value)):
                raise TrackerUrlError(url, key, "seconds > 0", raw)
            changes["keepalive_s" if key == "keepalive" else "timeout_s"] = value
        elif key == "calibration":
            if not raw:
                raise TrackerUrlError(url, key, "the path of a calibration JSON file", raw)
            changes["calibration"] = raw
        elif key == "ttl":
            if not raw.isdigit() or int(raw) > 255:
                raise TrackerUrlError(url, key, "a TTL 0..255", raw)
            changes["ttl"] = int(raw)
        else:
            raise TrackerUrlError(
                url,
                key,
                "one of mode, local, group, data_port, up, units, version, keepalive, timeout,"
                " ttl, calibration",
                key,
            )
    cfg = replace(cfg, **changes)
    if cfg.host is not None:
        cfg = replace(cfg, host=_ipv4(url, "host", cfg.host) if _looks_ipv4(cfg.host) else cfg.host)
    if cfg.mode == "unicast" and cfg.host is None:
        raise TrackerUrlError(url, "host", "the Motive host for unicast", None)
    return cfg


def _looks_ipv4(host: str) -> bool:
    return all(part.isdigit() for part in host.split("."))


@dataclass
class NatNetStats:
    """Counters since start. ``parse_errors`` counts datagrams skipped as malformed."""

    datagrams: int = 0
    frames: int = 0
    parse_errors: int = 0
    server_infos: int = 0
    other_messages: int = 0
    frames_without_body: int = 0
    frames_not_tracked: int = 0
    send_errors: int = 0
    last_parse_error: NatNetParseError | None = None
    bodies_seen: set[int] = field(default_factory=set)


class _Protocol(asyncio.DatagramProtocol):
    def __init__(self, client: NatNetClient) -> None:
        self.client = client

    def datagram_received(self, data: bytes, addr: tuple[str | Any, int]) -> None:
        self.client._on_datagram(data)

    def error_received(self, exc: Exception) -> None:
        self.client._on_socket_error(exc)

    def connection_lost(self, exc: Exception | None) -> None:
        if exc is not None:
            self.client._on_socket_error(exc)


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
        self.stats = NatNetStats()
        self.server_info: ServerInfo | None = None
        self.version: NatNetVersion = config.version or DEFAULT_VERSION
        self._transport: asyncio.DatagramTransport | None = None
        # Combined rotation (mocap as streamed → array) and its translation, for speed.
        scale = config.mm_per_unit
        up = _ZUP_FROM_YUP if config.up == "y" else np.eye(3)
        self._rot = self.array_from_mocap.rotation @ up
        self._pos_matrix = self._rot * scale
        self._offset = self.array_from_mocap.translation
        self._mm_per_unit = scale

    @classmethod
    def from_url(
        cls, url: str, object_id: int, *, array_from_mocap: RigidTransform | None = None
    ) -> NatNetClient:
        return cls(parse_natnet_url(url), object_id, array_from_mocap=array_from_mocap)

    @property
    def local_address(self) -> tuple[str, int]:
        """(ip, port) of our socket; valid once entered."""
        if self._transport is None:
            raise RuntimeError(f"{self.name}: not open")
        host, port = self._transport.get_extra_info("sockname")[:2]
        return (str(host), int(port))

    # ---- lifetime ------------------------------------------------------------------------

    def _make_socket(self) -> socket.socket:
        cfg = self.config
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM, socket.IPPROTO_UDP)
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            if cfg.mode == "multicast":
                # Several clients on one host share Motive's data port.
                if hasattr(socket, "SO_REUSEPORT"):
                    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
                sock.bind(("", cfg.bind_port))
                mreq = struct.pack(
                    "=4s4s", socket.inet_aton(cfg.group), socket.inet_aton(cfg.local)
                )
                sock.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, mreq)
                if cfg.ttl is not None:
                    sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, cfg.ttl)
            else:
                sock.bind((cfg.local, cfg.bind_port))
            sock.setblocking(False)
        except BaseException:
            sock.close()
            raise
        return sock

    async def _open(self) -> None:
        loop = asyncio.get_running_loop()
        sock = self._make_socket()
        transport, _ = await loop.create_datagram_endpoint(lambda: _Protocol(self), sock=sock)
        self._transport = transport
        _log.info(
            "natnet.open",
            mode=self.config.mode,
            local=self.local_address,
            host=self.config.host,
            object_id=self.object_id,
        )

    async def _release(self) -> None:
        if self._transport is not None:
            self._transport.close()
            self._transport = None

    def _background(self) -> list[Coroutine[Any, Any, None]]:
        if self.config.host is None:
            return []
        return [self._command_loop()]

    async def _command_loop(self) -> None:
        """CONNECT until answered; then KEEPALIVE (unicast) every ``keepalive_s``."""
        cfg = self.config
        assert cfg.host is not None
        target = (cfg.host, cfg.command_port)
        while True:
            if self.server_info is None:
                if cfg.mode == "unicast" or cfg.version is None:
                    self._send(encode_connect(), target)
            elif cfg.mode == "unicast":
                self._send(encode_keepalive(), target)
            elif cfg.mode == "multicast":
                return
            await asyncio.sleep(cfg.keepalive_s)

    def _send(self, packet: bytes, target: tuple[str, int]) -> None:
        if self._transport is None or self._transport.is_closing():
            return
        try:
            self._transport.sendto(packet, target)
        except OSError as exc:
            self._on_socket_error(exc)

    # ---- receiving -----------------------------------------------------------------------

    def _on_socket_error(self, exc: Exception) -> None:
        # An ICMP port-unreachable (Motive not yet running) lands here; keep going.
        self.stats.send_errors += 1
        _log.debug("natnet.socket_error", error=repr(exc), count=self.stats.send_errors)

    def _on_datagram(self, data: bytes) -> None:
        st = self.stats
        st.datagrams += 1
        try:
            message = parse_packet(data, self.version)
        except NatNetParseError as exc:
            st.parse_errors += 1
            st.last_parse_error = exc
            if st.parse_errors == 1 or st.parse_errors % 1000 == 0:
                _log.warning("natnet.parse_error", error=str(exc), count=st.parse_errors)
            return
        if isinstance(message, FrameOfData):
            st.frames += 1
            self._on_frame(message)
        elif isinstance(message, ServerInfo):
            st.server_infos += 1
            self._on_server_info(message)
        else:
            st.other_messages += 1

    def _on_server_info(self, info: ServerInfo) -> None:
        first = self.server_info is None
        self.server_info = info
        version = info.stream_version
        if self.config.version is None and 3 <= version[0] <= 4:
            self.version = version
        if first:
            _log.info(
                "natnet.server_info",
                application=info.application_name,
                natnet_version=info.natnet_version,
                parsing_as=self.version,
            )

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
        pos = self._pos_matrix @ np.asarray(body.position, dtype=np.float64) + self._offset
        if not body.tracking_valid or not bool(np.all(np.isfinite(pos))):
            self.stats.frames_not_tracked += 1
            return TrackSample.lost(now, object_id=self.object_id, source_time=source_time)
        m = self._rot @ matrix_from_quaternion(body.orientation)
        yaw = math.atan2(float(m[1, 0]), float(m[0, 0]))
        err = body.mean_error * self._mm_per_unit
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
