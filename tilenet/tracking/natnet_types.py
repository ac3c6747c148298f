"""NatNet message values and the frame layout of every stream version (no I/O, no parsing).

NatNet is OptiTrack Motive's UDP streaming protocol. The bytes of a
``NAT_FRAMEOFDATA`` depend on the stream ("bitstream") version. Which fields a
version has is declared once, in :func:`frame_layout`; the parser
(:mod:`~tilenet.tracking.natnet_frame`) and the encoder read the same table.

Sources of the table, checked against real traffic:

* the NatNet SDK 4.1 ``PacketClient.cpp`` (``UnpackFrameData`` and friends) and
  ``NatNetTypes.h`` (``sFrameOfMocapData``), copy in
  jimmy900909/cyclops-LED-tagging-and-stimulation ``NatNetSDK/``;
* 518 real Motive 2.1 (NatNet 3.0) frames and real Motive 1.5/1.7/1.9
  (NatNet 2.5/2.7/2.9) frames (``/work/shared/data/natnet``, tests).

Where they disagree the captures win: a real NatNet 2.5 frame has neither a
timestamp nor frame params (``PacketClient.cpp`` reads a float timestamp and
the params for every version; nordmoen/natnet-decode and the captures say
2.6+). NatNet 2.x skeleton bones carry their markers like top-level rigid
bodies (optirx and natnet-decode, after the SDK 2.x ``PacketClient.cpp``).

**4.0's precision timestamp.** The SDK samples disagree: ``PacketClient.cpp``
reads ``PrecisionTimestampSecs``/``…FractionalSecs`` only for NatNet ≥ 4.1
(``(major == 4 && minor > 0) || major > 4``), the SDK 4.1 ``PythonClient``
for ``major >= 4``. We follow ``PacketClient.cpp``: 4.0 has none, 4.1 and
later always have both. Reasons: the PythonClient's own comment above that
line says "Version 4.1 and later", so its ``major >= 4`` is a slip; the C++
sample is the SDK's reference depacketizer and agrees with that comment; the
2025 NaturalPoint PythonClient (a vendored copy is in the search index) names
its suffix readers ``…_3_to_4`` ("inclusive from NatNet 3 to NatNet 4", no
precision timestamp) and ``…_4_1_to_present`` (with it); and section sizes
and assets, the other fields Motive 3.1 added, are 4.1-only in every sample.
A 4.0 frame that does carry the 8 bytes is refused (trailing bytes), never
misread; so is a 4.1 frame without them.

Units: positions are in what Motive streams (metres by default, its own axes,
Y-up by default); conversion is :mod:`tilenet.tracking.mocap_frame`'s job.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from typing import Final

__all__ = [
    "FRAME_PARAM_BITSTREAM_CHANGED",
    "NAT_CONNECT",
    "NAT_DISCOVERY",
    "NAT_ECHOREQUEST",
    "NAT_ECHORESPONSE",
    "NAT_FRAMEOFDATA",
    "NAT_KEEPALIVE",
    "NAT_MESSAGESTRING",
    "NAT_REQUEST",
    "NAT_REQUEST_MODELDEF",
    "NAT_RESPONSE",
    "NAT_SERVERINFO",
    "NAT_UNRECOGNIZED_REQUEST",
    "AnalogDevice",
    "Asset",
    "CommandResponse",
    "FrameLayout",
    "FrameOfData",
    "LabeledMarker",
    "MarkerSet",
    "NatNetMessage",
    "NatNetVersion",
    "OtherMessage",
    "Quat",
    "RigidBody",
    "ServerInfo",
    "Skeleton",
    "Vec3",
    "check_version",
    "frame_layout",
]

# Message ids (NatNetTypes.h / PacketClient.cpp).
NAT_CONNECT: Final = 0
NAT_SERVERINFO: Final = 1
NAT_REQUEST: Final = 2
NAT_RESPONSE: Final = 3
NAT_REQUEST_MODELDEF: Final = 4
NAT_FRAMEOFDATA: Final = 7
NAT_MESSAGESTRING: Final = 8
NAT_KEEPALIVE: Final = 10
NAT_ECHOREQUEST: Final = 12
NAT_ECHORESPONSE: Final = 13
NAT_DISCOVERY: Final = 14
NAT_UNRECOGNIZED_REQUEST: Final = 100

#: Frame params bit 3 (``sFrameOfMocapData.params`` in NatNetTypes.h): the
#: bitstream version changed with this frame.
FRAME_PARAM_BITSTREAM_CHANGED: Final = 0x08

NatNetVersion = tuple[int, int]
Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


def check_version(version: NatNetVersion) -> None:
    """Raise ValueError unless ``version`` is a (major, minor) this module reads (2.0–4.x)."""
    if not (
        isinstance(version, tuple)
        and len(version) == 2
        and all(isinstance(v, int) for v in version)
        and 2 <= version[0] <= 4
        and 0 <= version[1] <= 255
    ):
        raise ValueError(f"NatNet stream version must be (2|3|4, minor 0..255), got {version!r}")


@dataclass(frozen=True, slots=True)
class FrameLayout:
    """Which fields a ``NAT_FRAMEOFDATA`` of one stream version has (see module doc)."""

    version: NatNetVersion
    section_sizes: bool  #: ≥ 4.1: an i32 byte count after every section count
    rigid_body_markers: bool  #: < 3.0: each body lists its markers, ids and sizes
    rigid_body_params: bool  #: ≥ 2.6: i16 params (bit 0: tracking valid)
    skeletons: bool  #: ≥ 2.1
    assets: bool  #: ≥ 4.1
    labeled_markers: bool  #: ≥ 2.3
    labeled_params: bool  #: ≥ 2.6
    labeled_residual: bool  #: ≥ 3.0
    force_plates: bool  #: ≥ 2.9
    devices: bool  #: ≥ 2.11
    software_latency: bool  #: < 3.0: f32 latency before the timecode
    timestamp_bytes: int  #: 0 (< 2.6), 4 (f32, 2.6) or 8 (f64, ≥ 2.7)
    hires_stamps: bool  #: ≥ 3.0: three u64 clock stamps
    precision_timestamp: bool  #: ≥ 4.1: u32 seconds, u32 fraction
    frame_params: bool  #: ≥ 2.6: i16 frame params before the end-of-data tag


def frame_layout(version: NatNetVersion) -> FrameLayout:
    """The layout of ``version``'s frames. Raises ValueError for versions outside 2.0–4.x."""
    check_version(version)
    return _layout(version)


@lru_cache(maxsize=64)
def _layout(version: NatNetVersion) -> FrameLayout:
    return FrameLayout(
        version=version,
        section_sizes=version >= (4, 1),
        rigid_body_markers=version < (3, 0),
        rigid_body_params=version >= (2, 6),
        skeletons=version >= (2, 1),
        assets=version >= (4, 1),
        labeled_markers=version >= (2, 3),
        labeled_params=version >= (2, 6),
        labeled_residual=version >= (3, 0),
        force_plates=version >= (2, 9),
        devices=version >= (2, 11),
        software_latency=version < (3, 0),
        timestamp_bytes=8 if version >= (2, 7) else 4 if version >= (2, 6) else 0,
        hires_stamps=version >= (3, 0),
        precision_timestamp=version >= (4, 1),
        frame_params=version >= (2, 6),
    )


# ---- values ---------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class RigidBody:
    """A rigid body as streamed.

    ``position`` in Motive units and axes; ``orientation`` the quaternion
    (qx, qy, qz, qw); ``mean_error`` in Motive units; ``params`` the raw flag
    word (bit 0: tracking valid). NatNet < 3.0 also lists the body's markers:
    ``markers`` (positions), ``marker_ids`` and ``marker_sizes``, same length.
    """

    id: int
    position: Vec3
    orientation: Quat = (0.0, 0.0, 0.0, 1.0)
    mean_error: float = 0.0
    params: int = 1
    markers: tuple[Vec3, ...] = ()
    marker_ids: tuple[int, ...] = ()
    marker_sizes: tuple[float, ...] = ()

    @property
    def tracking_valid(self) -> bool:
        """Motive's own verdict for this frame (params bit 0)."""
        return bool(self.params & 1)


@dataclass(frozen=True, slots=True)
class MarkerSet:
    """A named marker set: marker positions in Motive units and axes."""

    name: str
    markers: tuple[Vec3, ...] = ()


@dataclass(frozen=True, slots=True)
class Skeleton:
    """A skeleton: its bones as rigid bodies."""

    id: int
    rigid_bodies: tuple[RigidBody, ...] = ()


@dataclass(frozen=True, slots=True)
class LabeledMarker:
    """A labeled marker. ``id`` packs the model id (high 16 bits) and the marker id.

    ``params`` bits (PacketClient.cpp): 0 occluded, 1 point-cloud solved,
    2 model solved, 3 has model, 4 unlabeled, 5 active. ``residual`` in Motive
    units (NatNet ≥ 3.0).
    """

    id: int
    position: Vec3
    size: float = 0.0
    params: int = 0
    residual: float = 0.0

    @property
    def model_id(self) -> int:
        """The asset (rigid body) the marker belongs to, 0 if none."""
        return (self.id >> 16) & 0xFFFF

    @property
    def marker_id(self) -> int:
        """The marker's number in its model, or its point-cloud id."""
        return self.id & 0xFFFF

    @property
    def occluded(self) -> bool:
        return bool(self.params & 0x01)

    @property
    def point_cloud_solved(self) -> bool:
        return bool(self.params & 0x02)

    @property
    def model_solved(self) -> bool:
        return bool(self.params & 0x04)


@dataclass(frozen=True, slots=True)
class Asset:
    """A NatNet ≥ 4.1 asset: its rigid bodies and markers."""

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
    """One ``NAT_FRAMEOFDATA``.

    ``timestamp`` is Motive's clock (s since its start); the three ``stamp_*``
    are ticks of the server's high-resolution clock
    (:attr:`ServerInfo.high_resolution_clock_frequency`); the precision
    timestamp is seconds + fraction of an external clock (PTP). A field the
    stream version does not have is 0 (see :func:`frame_layout`).
    """

    frame_number: int
    marker_sets: tuple[MarkerSet, ...] = ()
    unlabeled_markers: tuple[Vec3, ...] = ()
    rigid_bodies: tuple[RigidBody, ...] = ()
    skeletons: tuple[Skeleton, ...] = ()
    assets: tuple[Asset, ...] = ()
    labeled_markers: tuple[LabeledMarker, ...] = ()
    force_plates: tuple[AnalogDevice, ...] = ()
    devices: tuple[AnalogDevice, ...] = ()
    software_latency: float = 0.0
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

    @property
    def bitstream_changed(self) -> bool:
        """Params bit 3: Motive changed the bitstream version with this frame."""
        return bool(self.params & FRAME_PARAM_BITSTREAM_CHANGED)


@dataclass(frozen=True, slots=True)
class ServerInfo:
    """``NAT_SERVERINFO`` (``sSender_Server`` in NatNetTypes.h): who streams, in which version.

    ``high_resolution_clock_frequency`` (Hz), ``data_port``, ``multicast`` and
    ``multicast_address`` are the connection info NatNet ≥ 3.0 servers send;
    None from older servers.
    """

    application_name: str
    application_version: tuple[int, int, int, int] = (3, 0, 0, 0)
    natnet_version: tuple[int, int, int, int] = (4, 1, 0, 0)
    data_port: int | None = None
    multicast: bool | None = None
    multicast_address: tuple[int, int, int, int] | None = None
    high_resolution_clock_frequency: int | None = None

    @property
    def stream_version(self) -> NatNetVersion:
        """(major, minor) of the frame layout the server sends."""
        return (self.natnet_version[0], self.natnet_version[1])


@dataclass(frozen=True, slots=True)
class CommandResponse:
    """``NAT_RESPONSE`` to a ``NAT_REQUEST``: a 4-byte result ``code`` or a ``text`` reply."""

    code: int | None = None
    text: str | None = None

    @property
    def bitstream_version(self) -> NatNetVersion | None:
        """(major, minor) from a ``"Bitstream,M.m[.b[.r]]"`` reply, else None."""
        if self.text is None or not self.text.startswith("Bitstream,"):
            return None
        bits = self.text.split(",", 1)[1].split(".")
        if len(bits) < 2 or not all(b.strip().isdigit() for b in bits[:2]):
            return None
        return (int(bits[0]), int(bits[1]))


@dataclass(frozen=True, slots=True)
class OtherMessage:
    """A well-framed message this package does not interpret."""

    message_id: int
    payload: bytes = field(repr=False)


NatNetMessage = FrameOfData | ServerInfo | CommandResponse | OtherMessage
