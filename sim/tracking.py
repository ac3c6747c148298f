"""Simulated object tracking: ground truth with noise, latency and dropouts, and a
fake Motive server that streams real NatNet packets.

:class:`GroundTruthTracker` samples a callable returning the true object pose at
``rate_hz`` on the loop clock, delays it by ``latency_s`` (a delay line: the
sample published at time t is the truth captured at the latest tick ≤ t −
latency), adds seeded Gaussian noise, and can simulate tracking loss over
intervals — either as samples flagged invalid (what Motive does when a body is
occluded) or as silence (a cable pulled; the tracker's state goes STALE).

What it does not model: Motive's rigid-body solver (noise is white and
independent per axis), marker swaps, jitter in the frame period, or the
correlation between speed and error.

:class:`FakeMotiveServer` answers ``NAT_CONNECT`` with ``NAT_SERVERINFO`` and
streams ``NAT_FRAMEOFDATA`` to connected clients (or to a multicast group) from
:mod:`tilenet.tracking.natnet_packets`, so ``NatNetClient`` can be exercised — and
``tilenet run --tracker natnet://127.0.0.1`` pointed at a virtual array.
"""

from __future__ import annotations

import asyncio
import math
import socket
from collections import deque
from collections.abc import Callable, Coroutine, Sequence
from types import TracebackType
from typing import Any, Literal, Self

import numpy as np

from tilenet.tracking.base import DEFAULT_TIMEOUT_S, ObjectTracker, TrackSample
from tilenet.tracking.natnet_packets import (
    DEFAULT_VERSION,
    NAT_CONNECT,
    NAT_KEEPALIVE,
    FrameOfData,
    NatNetVersion,
    RigidBody,
    ServerInfo,
    encode_frame_of_data,
    encode_server_info,
)

__all__ = [
    "FakeMotiveServer",
    "GroundTruthTracker",
    "TruePose",
    "motive_body_from_array",
]

#: What ``state_fn`` returns: (x, y, z) or (x, y, z, yaw) in mm / rad, array
#: frame; None when the object is not there to be seen.
TruePose = Sequence[float] | None

DropoutMode = Literal["invalid", "silent"]


class GroundTruthTracker(ObjectTracker):
    """An :class:`ObjectTracker` over the simulator's true object pose.

    ``state_fn()`` → :data:`TruePose` (mm, rad, array frame). ``noise_mm``: std
    of the Gaussian noise on each of x, y, z (mm); ``noise_yaw``: on yaw (rad).
    ``latency_s``: delay (s) between capture and publication. ``rate_hz``:
    frame rate. ``seed``: for the noise. ``dropouts``: ``(start, end)`` loop
    times in s relative to the tracker's start during which tracking is lost;
    ``dropout_mode`` says how that looks ("invalid" samples, or "silent").
    """

    def __init__(
        self,
        state_fn: Callable[[], TruePose],
        *,
        noise_mm: float = 0.0,
        noise_yaw: float = 0.0,
        latency_s: float = 0.0,
        rate_hz: float = 120.0,
        seed: int | None = None,
        object_id: int = 0,
        dropouts: Sequence[tuple[float, float]] = (),
        dropout_mode: DropoutMode = "invalid",
        timeout_s: float = DEFAULT_TIMEOUT_S,
    ) -> None:
        super().__init__(name=f"ground truth {object_id}", timeout_s=timeout_s)
        if not noise_mm >= 0 or not noise_yaw >= 0:
            raise ValueError(f"noise must be ≥ 0, got {noise_mm!r} mm, {noise_yaw!r} rad")
        if not latency_s >= 0:
            raise ValueError(f"latency_s must be ≥ 0 s, got {latency_s!r}")
        if not (rate_hz > 0 and math.isfinite(rate_hz)):
            raise ValueError(f"rate_hz must be > 0, got {rate_hz!r}")
        for start, end in dropouts:
            if not end > start:
                raise ValueError(f"dropout interval must have end > start, got ({start}, {end})")
        self.state_fn = state_fn
        self.noise_mm = float(noise_mm)
        self.noise_yaw = float(noise_yaw)
        self.latency_s = float(latency_s)
        self.period_s = 1.0 / rate_hz
        self.object_id = object_id
        self._rng = np.random.default_rng(seed)
        self._dropouts: list[tuple[float, float, DropoutMode]] = [
            (float(a), float(b), dropout_mode) for a, b in dropouts
        ]
        self._t0 = 0.0
        self._line: deque[tuple[float, TruePose]] = deque()

    def drop_out(self, duration_s: float, *, mode: DropoutMode = "invalid") -> None:
        """Lose tracking from now for ``duration_s`` seconds (loop clock)."""
        now = asyncio.get_running_loop().time() - self._t0
        self._dropouts.append((now, now + duration_s, mode))

    def _dropout_at(self, t_rel: float) -> DropoutMode | None:
        for start, end, mode in self._dropouts:
            if start <= t_rel < end:
                return mode
        return None

    async def _open(self) -> None:
        self._t0 = asyncio.get_running_loop().time()

    def _background(self) -> list[Coroutine[Any, Any, None]]:
        return [self._pump()]

    async def _pump(self) -> None:
        loop = asyncio.get_running_loop()
        tick = 0
        while True:
            now = loop.time()
            self._line.append((now, self.state_fn()))
            # 1 ns slack: tick times are sums of floats, the latency an exact multiple.
            cutoff = now - self.latency_s + 1e-9
            while len(self._line) > 1 and self._line[1][0] <= cutoff:
                self._line.popleft()
            captured, pose = self._line[0]
            if captured <= cutoff:
                self._emit(now, captured, pose)
            tick += 1
            await asyncio.sleep(max(0.0, self._t0 + tick * self.period_s - loop.time()))

    def _emit(self, now: float, captured: float, pose: TruePose) -> None:
        mode = self._dropout_at(now - self._t0)
        if mode == "silent":
            return
        if mode == "invalid" or pose is None:
            self._publish(TrackSample.lost(now, object_id=self.object_id, source_time=captured))
            return
        if len(pose) not in (3, 4):
            raise ValueError(f"state_fn must return (x, y, z[, yaw]) or None, got {pose!r}")
        noise = self._rng.normal(0.0, self.noise_mm, 3) if self.noise_mm else np.zeros(3)
        yaw: float | None = None
        if len(pose) == 4:
            yaw = float(pose[3])
            if self.noise_yaw:
                yaw += float(self._rng.normal(0.0, self.noise_yaw))
        self._publish(
            TrackSample(
                time=now,
                x=float(pose[0]) + float(noise[0]),
                y=float(pose[1]) + float(noise[1]),
                z=float(pose[2]) + float(noise[2]),
                yaw=yaw,
                source_time=captured,
                object_id=self.object_id,
            )
        )


# ---- fake Motive ------------------------------------------------------------------------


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

    Inverse of the client's conversion: mm → ``units``, Z-up → Y-up
    ``(x, y, z) → (x, z, −y)`` when ``up="y"``; yaw about array z becomes a
    rotation about Motive's up axis.
    """
    scale = 1e-3 if units == "m" else 1.0
    x, y, z = (float(v) * scale for v in position_mm)
    s, c = math.sin(yaw / 2), math.cos(yaw / 2)
    if up == "y":
        position = (x, z, -y)
        quat = (0.0, s, 0.0, c)  # about +y (Motive up) = about array +z
    else:
        position = (x, y, z)
        quat = (0.0, 0.0, s, c)
    return RigidBody(body_id, position, quat, mean_error_mm * scale, 1 if tracked else 0)


class _ServerProtocol(asyncio.DatagramProtocol):
    def __init__(self, server: FakeMotiveServer) -> None:
        self.server = server

    def datagram_received(self, data: bytes, addr: tuple[str | Any, int]) -> None:
        self.server._on_command(data, (str(addr[0]), int(addr[1])))


class FakeMotiveServer:
    """A NatNet command/data endpoint on ``host``:``command_port`` (0 = any free port).

    Unicast clients register with CONNECT (answered with SERVERINFO) or
    KEEPALIVE; :meth:`send_frame` sends to each of them, or to ``to`` (e.g. a
    multicast group — set ``multicast_interface``/``multicast_ttl``; TTL 0 keeps
    the datagrams on this host).
    """

    def __init__(
        self,
        *,
        host: str = "127.0.0.1",
        command_port: int = 0,
        version: NatNetVersion = DEFAULT_VERSION,
        application_name: str = "tilenet fake Motive",
        multicast_interface: str | None = None,
        multicast_ttl: int = 0,
    ) -> None:
        self.host = host
        self.version = version
        self.info = ServerInfo(application_name, (3, 0, 0, 0), (version[0], version[1], 0, 0))
        self.clients: set[tuple[str, int]] = set()
        self.connects = 0
        self.keepalives = 0
        self._requested_port = command_port
        self._multicast_interface = multicast_interface
        self._multicast_ttl = multicast_ttl
        self._transport: asyncio.DatagramTransport | None = None
        self._frame_number = 0

    @property
    def command_port(self) -> int:
        if self._transport is None:
            raise RuntimeError("FakeMotiveServer is not open")
        return int(self._transport.get_extra_info("sockname")[1])

    async def __aenter__(self) -> Self:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM, socket.IPPROTO_UDP)
        try:
            sock.bind((self.host, self._requested_port))
            if self._multicast_interface is not None:
                sock.setsockopt(
                    socket.IPPROTO_IP,
                    socket.IP_MULTICAST_IF,
                    socket.inet_aton(self._multicast_interface),
                )
                sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, self._multicast_ttl)
                sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
            sock.setblocking(False)
        except BaseException:
            sock.close()
            raise
        loop = asyncio.get_running_loop()
        self._transport, _ = await loop.create_datagram_endpoint(
            lambda: _ServerProtocol(self), sock=sock
        )
        return self

    async def __aexit__(
        self, et: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None
    ) -> None:
        if self._transport is not None:
            self._transport.close()
            self._transport = None

    def _on_command(self, data: bytes, addr: tuple[str, int]) -> None:
        if len(data) < 4:
            return
        message_id = int.from_bytes(data[:2], "little")
        if message_id == NAT_CONNECT:
            self.connects += 1
            self.clients.add(addr)
            self.send_raw(encode_server_info(self.info), addr)
        elif message_id == NAT_KEEPALIVE:
            self.keepalives += 1
            self.clients.add(addr)

    def send_raw(self, data: bytes, to: tuple[str, int] | None = None) -> None:
        """Send ``data`` to ``to``, or to every registered client."""
        if self._transport is None:
            raise RuntimeError("FakeMotiveServer is not open")
        for addr in [to] if to is not None else sorted(self.clients):
            self._transport.sendto(data, addr)

    def send_frame(self, frame: FrameOfData, to: tuple[str, int] | None = None) -> None:
        self.send_raw(encode_frame_of_data(frame, self.version), to)

    def send_bodies(
        self, bodies: Sequence[RigidBody], *, timestamp: float, to: tuple[str, int] | None = None
    ) -> None:
        """One frame holding ``bodies`` (frame numbers count up from 1)."""
        self._frame_number += 1
        self.send_frame(
            FrameOfData(self._frame_number, rigid_bodies=tuple(bodies), timestamp=timestamp), to
        )

    async def stream(
        self,
        state_fn: Callable[[], TruePose],
        *,
        body_id: int,
        rate_hz: float = 120.0,
        up: Literal["y", "z"] = "y",
        units: Literal["m", "mm"] = "m",
        to: tuple[str, int] | None = None,
    ) -> None:
        """Stream ``state_fn``'s pose as rigid body ``body_id`` until cancelled."""
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        tick = 0
        while True:
            pose = state_fn()
            now = loop.time()
            if pose is None:
                body = RigidBody(body_id, (0.0, 0.0, 0.0), params=0)
            else:
                yaw = float(pose[3]) if len(pose) == 4 else 0.0
                body = motive_body_from_array(body_id, pose[:3], yaw=yaw, up=up, units=units)
            self.send_bodies([body], timestamp=now - t0, to=to)
            tick += 1
            await asyncio.sleep(max(0.0, t0 + tick / rate_hz - loop.time()))
