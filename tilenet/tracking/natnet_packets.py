"""NatNet packets as values: a sans-I/O parser and encoder (no sockets here).

NatNet is OptiTrack Motive's UDP streaming protocol. Every packet starts with a
little-endian header ``u16 message id, u16 payload length``. This module reads
and writes the messages a tracking client needs:

* ``NAT_FRAMEOFDATA`` (7): one mocap frame — marker sets, unlabeled markers,
  rigid bodies, skeletons, assets (4.1+), labeled markers, force plates,
  devices and a suffix with timecode and timestamps;
* ``NAT_SERVERINFO`` (1): the server's reply to ``NAT_CONNECT``, carrying the
  NatNet version that fixes the frame layout;
* ``NAT_CONNECT`` (0) and ``NAT_KEEPALIVE`` (10), which a unicast client sends.

Frame layout for NatNet 3.0 to 4.x (``v`` = stream version, all little-endian)::

    i32 frame number
    for each section below: i32 count, then (v >= 4.1) i32 section size in bytes
    marker sets      name (NUL-terminated), i32 n, n × 3 f32
    unlabeled        3 f32 each
    rigid bodies     i32 id, 3 f32 position, 4 f32 quaternion (qx qy qz qw),
                     f32 mean marker error, i16 params (bit 0: tracking valid)
    skeletons        i32 id, i32 n, n rigid bodies
    assets (v>=4.1)  i32 id, i32 n, n rigid bodies, i32 m, m labeled markers
    labeled markers  i32 id, 3 f32 position, f32 size, i16 params, f32 residual
    force plates     i32 id, i32 channels, per channel: i32 n, n f32
    devices          as force plates
    suffix           u32 timecode, u32 timecode sub, f64 timestamp (s),
                     u64 × 3 (camera mid-exposure, data received, transmit stamps),
                     (v >= 4.1, when present) u32 precision seconds, u32 fraction,
                     i16 params, [i32 end-of-data tag, 0]

Positions are in the units and axes Motive streams (metres and Y-up by default);
conversion to the array frame is the client's job.

Rule of the parser (as for h11): any bytes either parse or raise
:class:`~tilenet.tracking.errors.NatNetParseError` — never another exception.
Counts are checked against the bytes left before anything is allocated, strings
are decoded with replacement, and a declared section size that disagrees with
what the section held is an error. Bytes after the declared payload length are
ignored (UDP gives whole datagrams; extra bytes there are not ours to judge).

The layout follows the NatNet SDK's published packet client; it is exercised
against this module's own encoder, not yet against a live Motive.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from typing import Any

from tilenet.tracking.errors import NatNetParseError

__all__ = [
    "DEFAULT_VERSION",
    "NAT_CONNECT",
    "NAT_FRAMEOFDATA",
    "NAT_KEEPALIVE",
    "NAT_SERVERINFO",
    "AnalogDevice",
    "Asset",
    "FrameOfData",
    "LabeledMarker",
    "MarkerSet",
    "NatNetMessage",
    "NatNetVersion",
    "OtherMessage",
    "RigidBody",
    "ServerInfo",
    "Skeleton",
    "encode_connect",
    "encode_frame_of_data",
    "encode_keepalive",
    "encode_packet",
    "encode_server_info",
    "parse_packet",
]

NAT_CONNECT = 0
NAT_SERVERINFO = 1
NAT_FRAMEOFDATA = 7
NAT_KEEPALIVE = 10

NatNetVersion = tuple[int, int]
#: What Motive 3.x streams.
DEFAULT_VERSION: NatNetVersion = (4, 1)

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

_HEADER = struct.Struct("<HH")
_I32 = struct.Struct("<i")
_U32 = struct.Struct("<I")
_I16 = struct.Struct("<h")
_U16 = struct.Struct("<H")
_F64 = struct.Struct("<d")
_U64 = struct.Struct("<Q")
_F32 = struct.Struct("<f")
_VEC3 = struct.Struct("<3f")
_RIGID_BODY = struct.Struct("<i3f4ffh")
_LABELED = struct.Struct("<i3ffhf")
_SERVER_NAME_BYTES = 256
_MAX_PAYLOAD = 0xFFFF


def _check_version(version: NatNetVersion) -> None:
    if not (isinstance(version, tuple) and len(version) == 2 and 3 <= version[0] <= 4):
        raise ValueError(f"NatNet stream version must be (3|4, minor), got {version!r}")


def _has_sizes(version: NatNetVersion) -> bool:
    return version >= (4, 1)


# ---- values ---------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class RigidBody:
    """A rigid body as streamed: ``position`` in Motive units/axes, ``orientation``
    the quaternion (qx, qy, qz, qw), ``mean_error`` in Motive units, ``params``
    the raw flag word (bit 0: tracking valid)."""

    id: int
    position: Vec3
    orientation: Quat = (0.0, 0.0, 0.0, 1.0)
    mean_error: float = 0.0
    params: int = 1

    @property
    def tracking_valid(self) -> bool:
        """Motive's own verdict for this frame (params bit 0)."""
        return bool(self.params & 1)


@dataclass(frozen=True, slots=True)
class MarkerSet:
    name: str
    markers: tuple[Vec3, ...] = ()


@dataclass(frozen=True, slots=True)
class Skeleton:
    id: int
    rigid_bodies: tuple[RigidBody, ...] = ()


@dataclass(frozen=True, slots=True)
class LabeledMarker:
    id: int
    position: Vec3
    size: float = 0.0
    params: int = 0
    residual: float = 0.0


@dataclass(frozen=True, slots=True)
class Asset:
    id: int
    rigid_bodies: tuple[RigidBody, ...] = ()
    markers: tuple[LabeledMarker, ...] = ()


@dataclass(frozen=True, slots=True)
class AnalogDevice:
    """A force plate or other device: per channel, the samples of this frame."""

    id: int
    channels: tuple[tuple[float, ...], ...] = ()


@dataclass(frozen=True, slots=True)
class FrameOfData:
    """One NAT_FRAMEOFDATA message. ``timestamp`` is Motive's clock, s."""

    frame_number: int
    marker_sets: tuple[MarkerSet, ...] = ()
    unlabeled_markers: tuple[Vec3, ...] = ()
    rigid_bodies: tuple[RigidBody, ...] = ()
    skeletons: tuple[Skeleton, ...] = ()
    assets: tuple[Asset, ...] = ()
    labeled_markers: tuple[LabeledMarker, ...] = ()
    force_plates: tuple[AnalogDevice, ...] = ()
    devices: tuple[AnalogDevice, ...] = ()
    timecode: int = 0
    timecode_sub: int = 0
    timestamp: float = 0.0
    stamp_camera_mid_exposure: int = 0
    stamp_data_received: int = 0
    stamp_transmit: int = 0
    precision_timestamp_s: int = 0
    precision_timestamp_frac: int = 0
    params: int = 0

    def rigid_body(self, body_id: int) -> RigidBody | None:
        """The top-level rigid body with ``body_id``, or None if absent."""
        for body in self.rigid_bodies:
            if body.id == body_id:
                return body
        return None


@dataclass(frozen=True, slots=True)
class ServerInfo:
    """NAT_SERVERINFO: who is streaming, and the NatNet version of its frames."""

    application_name: str
    application_version: tuple[int, int, int, int] = (3, 0, 0, 0)
    natnet_version: tuple[int, int, int, int] = (4, 1, 0, 0)
    data_port: int | None = None
    multicast: bool | None = None
    multicast_address: tuple[int, int, int, int] | None = None

    @property
    def stream_version(self) -> NatNetVersion:
        """(major, minor) of the frame layout the server sends."""
        return (self.natnet_version[0], self.natnet_version[1])


@dataclass(frozen=True, slots=True)
class OtherMessage:
    """A well-framed message this module does not interpret."""

    message_id: int
    payload: bytes = field(repr=False)


NatNetMessage = FrameOfData | ServerInfo | OtherMessage


# ---- reading ---------------------------------------------------------------------------


class _Reader:
    __slots__ = ("buf", "end", "pos")

    def __init__(self, buf: bytes, pos: int, end: int) -> None:
        self.buf = buf
        self.pos = pos
        self.end = end

    def _need(self, n: int, section: str) -> int:
        if self.end - self.pos < n:
            raise NatNetParseError(
                section, self.pos, f"{n} more bytes", f"{self.end - self.pos} left"
            )
        at = self.pos
        self.pos += n
        return at

    def unpack(self, st: struct.Struct, section: str) -> tuple[Any, ...]:
        return st.unpack_from(self.buf, self._need(st.size, section))

    def i32(self, section: str) -> int:
        return int(_I32.unpack_from(self.buf, self._need(4, section))[0])

    def count(self, section: str, min_item: int) -> int:
        at = self.pos
        n = self.i32(section + " count")
        if n < 0 or n * min_item > self.end - self.pos:
            raise NatNetParseError(
                section + " count",
                at,
                f"0 ≤ count ≤ {(self.end - self.pos) // max(min_item, 1)} "
                f"(items of ≥ {min_item} bytes in what is left)",
                n,
            )
        return n

    def vec3(self, section: str) -> Vec3:
        x, y, z = _VEC3.unpack_from(self.buf, self._need(12, section))
        return (x, y, z)

    def cstring(self, section: str) -> str:
        at = self.pos
        nul = self.buf.find(b"\x00", at, self.end)
        if nul < 0:
            raise NatNetParseError(section, at, "a NUL-terminated name", "no NUL before the end")
        self.pos = nul + 1
        return self.buf[at:nul].decode("utf-8", errors="replace")


def _read_rigid_body(r: _Reader, section: str) -> RigidBody:
    bid, x, y, z, qx, qy, qz, qw, err, params = r.unpack(_RIGID_BODY, section)
    return RigidBody(
        id=int(bid),
        position=(float(x), float(y), float(z)),
        orientation=(float(qx), float(qy), float(qz), float(qw)),
        mean_error=float(err),
        params=int(params),
    )


def _read_labeled(r: _Reader, section: str) -> LabeledMarker:
    mid, x, y, z, size, params, residual = r.unpack(_LABELED, section)
    return LabeledMarker(
        id=int(mid),
        position=(float(x), float(y), float(z)),
        size=float(size),
        params=int(params),
        residual=float(residual),
    )


def _read_analog(r: _Reader, section: str) -> AnalogDevice:
    dev_id = r.i32(section)
    n_channels = r.count(section + " channel", 4)
    channels = []
    for _ in range(n_channels):
        n = r.count(section + " samples", 4)
        at = r._need(4 * n, section)
        channels.append(tuple(float(v) for v in struct.unpack_from(f"<{n}f", r.buf, at)))
    return AnalogDevice(dev_id, tuple(channels))


class _Section:
    """Reads a section's count and, for v ≥ 4.1, checks its declared byte size."""

    def __init__(self, r: _Reader, name: str, min_item: int, sized: bool) -> None:
        self.r = r
        self.name = name
        self.n = r.count(name, min_item)
        self.size: int | None = None
        self.size_at = r.pos
        if sized:
            self.size = r.i32(name + " size")
            if self.size < 0 or self.size > r.end - r.pos:
                raise NatNetParseError(
                    name + " size", self.size_at, f"0..{r.end - r.pos} bytes", self.size
                )
        self.start = r.pos

    def done(self) -> None:
        if self.size is not None and self.r.pos - self.start != self.size:
            raise NatNetParseError(
                self.name + " size",
                self.size_at,
                f"the {self.r.pos - self.start} bytes the section held",
                self.size,
            )


def _parse_frame(buf: bytes, pos: int, end: int, version: NatNetVersion) -> FrameOfData:
    r = _Reader(buf, pos, end)
    sized = _has_sizes(version)
    frame_number = r.i32("frame number")

    s = _Section(r, "marker sets", 5, sized)
    marker_sets = []
    for _ in range(s.n):
        name = r.cstring("marker set name")
        n = r.count("marker set markers", 12)
        marker_sets.append(MarkerSet(name, tuple(r.vec3("marker") for _ in range(n))))
    s.done()

    s = _Section(r, "unlabeled markers", 12, sized)
    unlabeled = tuple(r.vec3("unlabeled marker") for _ in range(s.n))
    s.done()

    s = _Section(r, "rigid bodies", _RIGID_BODY.size, sized)
    bodies = tuple(_read_rigid_body(r, "rigid body") for _ in range(s.n))
    s.done()

    s = _Section(r, "skeletons", 8, sized)
    skeletons = []
    for _ in range(s.n):
        sk_id = r.i32("skeleton id")
        n = r.count("skeleton rigid bodies", _RIGID_BODY.size)
        skeletons.append(
            Skeleton(sk_id, tuple(_read_rigid_body(r, "skeleton rigid body") for _ in range(n)))
        )
    s.done()

    assets = []
    if version >= (4, 1):
        s = _Section(r, "assets", 12, sized)
        for _ in range(s.n):
            a_id = r.i32("asset id")
            n = r.count("asset rigid bodies", _RIGID_BODY.size)
            a_bodies = tuple(_read_rigid_body(r, "asset rigid body") for _ in range(n))
            m = r.count("asset markers", _LABELED.size)
            a_markers = tuple(_read_labeled(r, "asset marker") for _ in range(m))
            assets.append(Asset(a_id, a_bodies, a_markers))
        s.done()

    s = _Section(r, "labeled markers", _LABELED.size, sized)
    labeled = tuple(_read_labeled(r, "labeled marker") for _ in range(s.n))
    s.done()

    s = _Section(r, "force plates", 8, sized)
    plates = tuple(_read_analog(r, "force plate") for _ in range(s.n))
    s.done()

    s = _Section(r, "devices", 8, sized)
    devices = tuple(_read_analog(r, "device") for _ in range(s.n))
    s.done()

    (timecode,) = r.unpack(_U32, "suffix timecode")
    (timecode_sub,) = r.unpack(_U32, "suffix timecode sub")
    (timestamp,) = r.unpack(_F64, "suffix timestamp")
    (mid,) = r.unpack(_U64, "suffix camera mid-exposure stamp")
    (received,) = r.unpack(_U64, "suffix data received stamp")
    (transmit,) = r.unpack(_U64, "suffix transmit stamp")
    prec_s: Any = 0
    prec_frac: Any = 0
    # The SDK's own sample reads 4.1 suffixes both with and without the precision
    # timestamp; they differ in length (≥ 10 bytes left with it, 2 or 6 without).
    if version >= (4, 1) and r.end - r.pos >= 10:
        (prec_s,) = r.unpack(_U32, "suffix precision seconds")
        (prec_frac,) = r.unpack(_U32, "suffix precision fraction")
    (params,) = r.unpack(_I16, "suffix params")
    # The end-of-data tag is optional in what servers send; anything after it is ignored.
    return FrameOfData(
        frame_number=frame_number,
        marker_sets=tuple(marker_sets),
        unlabeled_markers=unlabeled,
        rigid_bodies=bodies,
        skeletons=tuple(skeletons),
        assets=tuple(assets),
        labeled_markers=labeled,
        force_plates=plates,
        devices=devices,
        timecode=int(timecode),
        timecode_sub=int(timecode_sub),
        timestamp=float(timestamp),
        stamp_camera_mid_exposure=int(mid),
        stamp_data_received=int(received),
        stamp_transmit=int(transmit),
        precision_timestamp_s=int(prec_s),
        precision_timestamp_frac=int(prec_frac),
        params=int(params),
    )


def _parse_server_info(buf: bytes, pos: int, end: int) -> ServerInfo:
    r = _Reader(buf, pos, end)
    at = r._need(_SERVER_NAME_BYTES, "server info application name")
    raw = buf[at : at + _SERVER_NAME_BYTES].split(b"\x00", 1)[0]
    name = raw.decode("utf-8", errors="replace")
    app = tuple(r.unpack(struct.Struct("<4B"), "server info application version"))
    nat = tuple(r.unpack(struct.Struct("<4B"), "server info NatNet version"))
    data_port: int | None = None
    multicast: bool | None = None
    address: tuple[int, int, int, int] | None = None
    if end - r.pos >= 7:
        (port,) = r.unpack(_U16, "server info data port")
        (mc,) = r.unpack(struct.Struct("<B"), "server info multicast flag")
        a = r.unpack(struct.Struct("<4B"), "server info multicast address")
        data_port = int(port)
        multicast = bool(mc)
        address = (int(a[0]), int(a[1]), int(a[2]), int(a[3]))
    return ServerInfo(
        name,
        (int(app[0]), int(app[1]), int(app[2]), int(app[3])),
        (int(nat[0]), int(nat[1]), int(nat[2]), int(nat[3])),
        data_port,
        multicast,
        address,
    )


def parse_packet(data: bytes, version: NatNetVersion = DEFAULT_VERSION) -> NatNetMessage:
    """Parse one datagram. ``version`` (major, minor) fixes the frame layout.

    Returns :class:`FrameOfData`, :class:`ServerInfo` or :class:`OtherMessage`;
    raises :class:`NatNetParseError` for anything malformed, and nothing else.
    """
    _check_version(version)
    buf = bytes(data)
    if len(buf) < _HEADER.size:
        raise NatNetParseError("header", 0, f"{_HEADER.size} bytes", f"{len(buf)} bytes")
    message_id, length = _HEADER.unpack_from(buf, 0)
    end = _HEADER.size + length
    if end > len(buf):
        raise NatNetParseError(
            "header", 2, f"a payload of {length} bytes", f"{len(buf) - _HEADER.size} bytes"
        )
    if message_id == NAT_FRAMEOFDATA:
        return _parse_frame(buf, _HEADER.size, end, version)
    if message_id == NAT_SERVERINFO:
        return _parse_server_info(buf, _HEADER.size, end)
    return OtherMessage(message_id, buf[_HEADER.size : end])


# ---- writing ---------------------------------------------------------------------------


def encode_packet(message_id: int, payload: bytes) -> bytes:
    """Header plus ``payload``. Raises ValueError above 65535 payload bytes."""
    if len(payload) > _MAX_PAYLOAD:
        raise ValueError(f"NatNet payload must be ≤ {_MAX_PAYLOAD} bytes, got {len(payload)}")
    return _HEADER.pack(message_id, len(payload)) + payload


def encode_connect() -> bytes:
    """NAT_CONNECT as the SDK sends it (a NUL-terminated "Ping")."""
    return encode_packet(NAT_CONNECT, b"Ping\x00")


def encode_keepalive() -> bytes:
    """NAT_KEEPALIVE with an empty payload."""
    return encode_packet(NAT_KEEPALIVE, b"")


def encode_server_info(info: ServerInfo) -> bytes:
    """NAT_SERVERINFO; connection info is written when ``data_port`` is set."""
    name = info.application_name.encode("utf-8")
    if len(name) >= _SERVER_NAME_BYTES or b"\x00" in name:
        raise ValueError(
            f"application name must be < {_SERVER_NAME_BYTES} bytes without NUL, got {name!r}"
        )
    out = bytearray(name.ljust(_SERVER_NAME_BYTES, b"\x00"))
    out += bytes(info.application_version) + bytes(info.natnet_version)
    if info.data_port is not None:
        out += _U16.pack(info.data_port)
        out += bytes([1 if info.multicast else 0])
        out += bytes(info.multicast_address or (0, 0, 0, 0))
    return encode_packet(NAT_SERVERINFO, bytes(out))


def _pack_rigid_body(b: RigidBody) -> bytes:
    return _RIGID_BODY.pack(b.id, *b.position, *b.orientation, b.mean_error, b.params)


def _pack_labeled(m: LabeledMarker) -> bytes:
    return _LABELED.pack(m.id, *m.position, m.size, m.params, m.residual)


def _pack_analog(d: AnalogDevice) -> bytes:
    out = bytearray(_I32.pack(d.id) + _I32.pack(len(d.channels)))
    for ch in d.channels:
        out += _I32.pack(len(ch)) + struct.pack(f"<{len(ch)}f", *ch)
    return bytes(out)


def encode_frame_of_data(frame: FrameOfData, version: NatNetVersion = DEFAULT_VERSION) -> bytes:
    """The NAT_FRAMEOFDATA packet for ``frame`` in the layout of ``version``.

    Floats are written as float32 (the suffix timestamp as float64), so values
    come back from :func:`parse_packet` rounded to float32.
    """
    _check_version(version)
    sized = _has_sizes(version)

    def section(items: list[bytes]) -> bytes:
        body = b"".join(items)
        head = _I32.pack(len(items))
        return head + (_I32.pack(len(body)) if sized else b"") + body

    out = bytearray(_I32.pack(frame.frame_number))
    ms = []
    for s in frame.marker_sets:
        name = s.name.encode("utf-8")
        if b"\x00" in name:
            raise ValueError(f"marker set name must not contain NUL, got {s.name!r}")
        ms.append(
            name + b"\x00" + _I32.pack(len(s.markers)) + b"".join(_VEC3.pack(*m) for m in s.markers)
        )
    out += section(ms)
    out += section([_VEC3.pack(*m) for m in frame.unlabeled_markers])
    out += section([_pack_rigid_body(b) for b in frame.rigid_bodies])
    out += section(
        [
            _I32.pack(s.id)
            + _I32.pack(len(s.rigid_bodies))
            + b"".join(_pack_rigid_body(b) for b in s.rigid_bodies)
            for s in frame.skeletons
        ]
    )
    if version >= (4, 1):
        out += section(
            [
                _I32.pack(a.id)
                + _I32.pack(len(a.rigid_bodies))
                + b"".join(_pack_rigid_body(b) for b in a.rigid_bodies)
                + _I32.pack(len(a.markers))
                + b"".join(_pack_labeled(m) for m in a.markers)
                for a in frame.assets
            ]
        )
    elif frame.assets:
        raise ValueError(f"assets need NatNet ≥ 4.1, version is {version}")
    out += section([_pack_labeled(m) for m in frame.labeled_markers])
    out += section([_pack_analog(d) for d in frame.force_plates])
    out += section([_pack_analog(d) for d in frame.devices])
    out += _U32.pack(frame.timecode) + _U32.pack(frame.timecode_sub)
    out += _F64.pack(frame.timestamp)
    out += _U64.pack(frame.stamp_camera_mid_exposure)
    out += _U64.pack(frame.stamp_data_received)
    out += _U64.pack(frame.stamp_transmit)
    if version >= (4, 1):
        out += _U32.pack(frame.precision_timestamp_s) + _U32.pack(frame.precision_timestamp_frac)
    out += _I16.pack(frame.params)
    out += _I32.pack(0)  # end-of-data tag
    return encode_packet(NAT_FRAMEOFDATA, bytes(out))
