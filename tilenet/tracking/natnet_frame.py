"""``NAT_FRAMEOFDATA`` payloads: parse and encode, in every stream version's layout.

Frame layout (all little-endian; which parts a version has:
:func:`~tilenet.tracking.natnet_types.frame_layout`)::

    i32 frame number
    each section: i32 count, then (≥ 4.1) i32 section size in bytes
    marker sets      name (NUL-terminated), i32 n, n × 3 f32
    unlabeled        3 f32 each ("other markers")
    rigid bodies     i32 id, 3 f32 position, 4 f32 quaternion (qx qy qz qw),
                     (< 3.0) i32 n, n × 3 f32, n × i32 ids, n × f32 sizes,
                     f32 mean marker error, (≥ 2.6) i16 params (bit 0: tracking valid)
    skeletons (≥2.1) i32 id, i32 n, n rigid bodies
    assets (≥ 4.1)   i32 id, i32 n, n rigid bodies, i32 m, m labeled markers
    labeled  (≥ 2.3) i32 id, 3 f32 position, f32 size, (≥ 2.6) i16 params,
                     (≥ 3.0) f32 residual
    force plates     (≥ 2.9) i32 id, i32 channels, per channel: i32 n, n f32
    devices          (≥ 2.11) as force plates
    suffix           (< 3.0) f32 software latency, u32 timecode, u32 timecode sub,
                     timestamp (≥ 2.7 f64, 2.6 f32, older none),
                     (≥ 3.0) u64 × 3 (camera mid-exposure, data received, transmit),
                     (≥ 4.1) u32 precision seconds, u32 fraction,
                     (≥ 2.6) i16 frame params, i32 end-of-data tag

Strictness: every field the version has must be there, the declared section
sizes must match what the sections held, and the end-of-data tag must end the
payload. A truncated frame or one in another version's layout therefore
raises :class:`~tilenet.tracking.errors.NatNetParseError` — it is never read
with shifted fields. Bytes after the header's declared length are the
datagram's business, not the frame's (see ``natnet_packets``).
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import replace
from typing import Any, TypeVar

from tilenet.tracking.errors import NatNetParseError
from tilenet.tracking.natnet_reader import PacketReader
from tilenet.tracking.natnet_types import (
    AnalogDevice,
    Asset,
    FrameLayout,
    FrameOfData,
    LabeledMarker,
    MarkerSet,
    NatNetVersion,
    RigidBody,
    Skeleton,
    frame_layout,
)

__all__ = ["encode_frame_payload", "parse_frame", "project_frame", "trailing_frame_params"]

T = TypeVar("T")

_I16 = struct.Struct("<h")
_I32 = struct.Struct("<i")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_F32 = struct.Struct("<f")
_F64 = struct.Struct("<d")
_VEC3 = struct.Struct("<3f")
_BODY_HEAD = struct.Struct("<i7f")  # id, position, quaternion
_BODY_TAIL = struct.Struct("<f")  # mean error
_BODY_TAIL_PARAMS = struct.Struct("<fh")  # mean error, params
_BODY_30 = struct.Struct("<i7ffh")  # NatNet ≥ 3.0: head, mean error, params
_LABELED_HEAD = struct.Struct("<i4f")  # id, position, size
#: Labeled marker records by (has params, has residual).
_LABELED = {
    (False, False): _LABELED_HEAD,
    (True, False): struct.Struct("<i4fh"),
    (True, True): struct.Struct("<i4fhf"),
    (False, True): struct.Struct("<i4ff"),
}


# ---- reading ---------------------------------------------------------------------------


def _rigid_body_min_size(lay: FrameLayout) -> int:
    return (
        _BODY_HEAD.size
        + 4
        + (4 if lay.rigid_body_markers else 0)
        + (2 if lay.rigid_body_params else 0)
    )


def _labeled_min_size(lay: FrameLayout) -> int:
    return (
        _LABELED_HEAD.size + (2 if lay.labeled_params else 0) + (4 if lay.labeled_residual else 0)
    )


def _body_tail(lay: FrameLayout) -> struct.Struct:
    """Mean error and, from 2.6, params: what follows a body's markers."""
    return _BODY_TAIL_PARAMS if lay.rigid_body_params else _BODY_TAIL


def _labeled_struct(lay: FrameLayout) -> struct.Struct:
    return _LABELED[(lay.labeled_params, lay.labeled_residual)]


def _read_rigid_body(r: PacketReader, lay: FrameLayout) -> RigidBody:
    if not lay.rigid_body_markers:  # NatNet ≥ 3.0: one fixed record
        bid, x, y, z, qx, qy, qz, qw, err, params = r.unpack(_BODY_30, "rigid body")
        return RigidBody(int(bid), (x, y, z), (qx, qy, qz, qw), err, int(params))
    bid, x, y, z, qx, qy, qz, qw = r.unpack(_BODY_HEAD, "rigid body")
    n = r.count("rigid body markers", 20)
    flat = r.array("f", 3 * n, "rigid body marker positions")
    markers = tuple((flat[k], flat[k + 1], flat[k + 2]) for k in range(0, 3 * n, 3))
    ids = tuple(int(v) for v in r.array("i", n, "rigid body marker ids"))
    sizes = tuple(r.array("f", n, "rigid body marker sizes"))
    err, *rest = r.unpack(_body_tail(lay), "rigid body mean error and params")
    params = int(rest[0]) if rest else 1
    return RigidBody(int(bid), (x, y, z), (qx, qy, qz, qw), err, params, markers, ids, sizes)


def _read_labeled(r: PacketReader, lay: FrameLayout) -> LabeledMarker:
    mid, x, y, z, size, *rest = r.unpack(_labeled_struct(lay), "labeled marker")
    params = int(rest[0]) if lay.labeled_params else 0
    residual = rest[-1] if lay.labeled_residual else 0.0
    return LabeledMarker(int(mid), (x, y, z), size, params, residual)


def _read_marker_set(r: PacketReader, lay: FrameLayout) -> MarkerSet:
    name = r.cstring("marker set name")
    n = r.count("marker set markers", 12)
    return MarkerSet(name, tuple(r.vec3("marker") for _ in range(n)))


def _read_unlabeled(r: PacketReader, lay: FrameLayout) -> tuple[float, float, float]:
    return r.vec3("unlabeled marker")


def _read_skeleton(r: PacketReader, lay: FrameLayout) -> Skeleton:
    sk_id = r.i32("skeleton id")
    n = r.count("skeleton rigid bodies", _rigid_body_min_size(lay))
    return Skeleton(sk_id, tuple(_read_rigid_body(r, lay) for _ in range(n)))


def _read_asset(r: PacketReader, lay: FrameLayout) -> Asset:
    a_id = r.i32("asset id")
    n = r.count("asset rigid bodies", _rigid_body_min_size(lay))
    bodies = tuple(_read_rigid_body(r, lay) for _ in range(n))
    m = r.count("asset markers", _labeled_min_size(lay))
    return Asset(a_id, bodies, tuple(_read_labeled(r, lay) for _ in range(m)))


def _read_analog(r: PacketReader, lay: FrameLayout) -> AnalogDevice:
    dev_id = r.i32("analog device id")
    n_channels = r.count("analog channel", 4)
    channels = []
    for _ in range(n_channels):
        n = r.count("analog samples", 4)
        channels.append(tuple(float(v) for v in r.array("f", n, "analog samples")))
    return AnalogDevice(dev_id, tuple(channels))


def _read_section(
    r: PacketReader,
    lay: FrameLayout,
    name: str,
    min_item: int,
    read_item: Callable[[PacketReader, FrameLayout], T],
) -> tuple[T, ...]:
    """A section's count, its byte size (≥ 4.1, checked) and its items."""
    n = r.count(name, min_item)
    size: int | None = None
    size_at = r.pos
    if lay.section_sizes:
        size = r.i32(name + " size")
        if size < 0 or size > r.left:
            raise NatNetParseError(name + " size", size_at, f"0..{r.left} bytes", size)
    start = r.pos
    items = tuple(read_item(r, lay) for _ in range(n))
    if size is not None and r.pos - start != size:
        raise NatNetParseError(
            name + " size", size_at, f"the {r.pos - start} bytes the section held", size
        )
    return items


def _read_suffix(r: PacketReader, lay: FrameLayout) -> dict[str, Any]:
    out: dict[str, Any] = {}
    if lay.software_latency:
        out["software_latency"] = float(r.unpack(_F32, "suffix software latency")[0])
    out["timecode"] = int(r.unpack(_U32, "suffix timecode")[0])
    out["timecode_sub"] = int(r.unpack(_U32, "suffix timecode sub")[0])
    if lay.timestamp_bytes:
        st = _F64 if lay.timestamp_bytes == 8 else _F32
        out["timestamp"] = float(r.unpack(st, "suffix timestamp")[0])
    if lay.hires_stamps:
        out["stamp_camera_mid_exposure"] = int(r.unpack(_U64, "suffix mid-exposure stamp")[0])
        out["stamp_data_received"] = int(r.unpack(_U64, "suffix data received stamp")[0])
        out["stamp_transmit"] = int(r.unpack(_U64, "suffix transmit stamp")[0])
    if lay.precision_timestamp:
        out["precision_timestamp_s"] = int(r.unpack(_U32, "suffix precision seconds")[0])
        out["precision_timestamp_frac"] = int(r.unpack(_U32, "suffix precision fraction")[0])
    if lay.frame_params:
        out["params"] = int(r.unpack(_I16, "suffix frame params")[0])
    r.i32("suffix end-of-data tag")
    r.expect_end("end of frame")
    return out


def parse_frame(buf: bytes, pos: int, end: int, version: NatNetVersion) -> FrameOfData:
    """The frame in ``buf[pos:end]`` (the payload) in ``version``'s layout.

    Raises :class:`NatNetParseError` for anything short, long or inconsistent,
    ValueError for a version outside 2.0–4.x.
    """
    lay = frame_layout(version)
    r = PacketReader(buf, pos, end)
    frame_number = r.i32("frame number")
    marker_sets = _read_section(r, lay, "marker sets", 5, _read_marker_set)
    unlabeled = _read_section(r, lay, "unlabeled markers", 12, _read_unlabeled)
    body_size = _rigid_body_min_size(lay)
    bodies = _read_section(r, lay, "rigid bodies", body_size, _read_rigid_body)
    skeletons = _read_section(r, lay, "skeletons", 8, _read_skeleton) if lay.skeletons else ()
    assets = _read_section(r, lay, "assets", 12, _read_asset) if lay.assets else ()
    labeled: tuple[LabeledMarker, ...] = ()
    if lay.labeled_markers:
        labeled = _read_section(r, lay, "labeled markers", _labeled_min_size(lay), _read_labeled)
    plates = _read_section(r, lay, "force plates", 8, _read_analog) if lay.force_plates else ()
    devices = _read_section(r, lay, "devices", 8, _read_analog) if lay.devices else ()
    return FrameOfData(
        frame_number=frame_number,
        marker_sets=marker_sets,
        unlabeled_markers=unlabeled,
        rigid_bodies=bodies,
        skeletons=skeletons,
        assets=assets,
        labeled_markers=labeled,
        force_plates=plates,
        devices=devices,
        **_read_suffix(r, lay),
    )


def trailing_frame_params(payload: bytes) -> int | None:
    """The frame params a NatNet ≥ 2.6 frame payload ends with (before the end tag).

    Read at a fixed place from the end — as ``PacketClient.cpp`` does — so the
    bitstream-changed flag can be seen before the layout is known. None if the
    payload is too short to hold them.
    """
    if len(payload) < 6:
        return None
    return int(_I16.unpack_from(payload, len(payload) - 6)[0])


# ---- writing ---------------------------------------------------------------------------


def _pack_rigid_body(b: RigidBody, lay: FrameLayout) -> bytes:
    out = bytearray(_BODY_HEAD.pack(b.id, *b.position, *b.orientation))
    if lay.rigid_body_markers:
        n = len(b.markers)
        if len(b.marker_ids) != n or len(b.marker_sizes) != n:
            raise ValueError(
                f"rigid body {b.id}: markers, marker_ids and marker_sizes must have one length,"
                f" got {n}, {len(b.marker_ids)}, {len(b.marker_sizes)}"
            )
        out += _I32.pack(n) + b"".join(_VEC3.pack(*m) for m in b.markers)
        out += struct.pack(f"<{n}i{n}f", *b.marker_ids, *b.marker_sizes)
    out += _F32.pack(b.mean_error)
    if lay.rigid_body_params:
        out += _I16.pack(b.params)
    return bytes(out)


def _pack_labeled(m: LabeledMarker, lay: FrameLayout) -> bytes:
    out = _LABELED_HEAD.pack(m.id, *m.position, m.size)
    if lay.labeled_params:
        out += _I16.pack(m.params)
    if lay.labeled_residual:
        out += _F32.pack(m.residual)
    return out


def _pack_analog(d: AnalogDevice, lay: FrameLayout) -> bytes:
    out = bytearray(_I32.pack(d.id) + _I32.pack(len(d.channels)))
    for ch in d.channels:
        out += _I32.pack(len(ch)) + struct.pack(f"<{len(ch)}f", *ch)
    return bytes(out)


def _pack_marker_set(s: MarkerSet, lay: FrameLayout) -> bytes:
    name = s.name.encode("utf-8")
    if b"\x00" in name:
        raise ValueError(f"marker set name must not contain NUL, got {s.name!r}")
    return name + b"\x00" + _I32.pack(len(s.markers)) + b"".join(_VEC3.pack(*m) for m in s.markers)


def _pack_skeleton(s: Skeleton, lay: FrameLayout) -> bytes:
    bones = b"".join(_pack_rigid_body(b, lay) for b in s.rigid_bodies)
    return _I32.pack(s.id) + _I32.pack(len(s.rigid_bodies)) + bones


def _pack_asset(a: Asset, lay: FrameLayout) -> bytes:
    bodies = b"".join(_pack_rigid_body(b, lay) for b in a.rigid_bodies)
    markers = b"".join(_pack_labeled(m, lay) for m in a.markers)
    return (
        _I32.pack(a.id)
        + _I32.pack(len(a.rigid_bodies))
        + bodies
        + _I32.pack(len(a.markers))
        + markers
    )


def _pack_section(
    items: tuple[T, ...], lay: FrameLayout, pack: Callable[[T, FrameLayout], bytes]
) -> bytes:
    body = b"".join(pack(item, lay) for item in items)
    return _I32.pack(len(items)) + (_I32.pack(len(body)) if lay.section_sizes else b"") + body


def _pack_timestamp(t: float, lay: FrameLayout) -> bytes:
    if lay.timestamp_bytes == 8:
        return _F64.pack(t)
    if lay.timestamp_bytes == 4:
        try:
            return _F32.pack(t)
        except OverflowError:
            raise ValueError(f"timestamp {t!r} s does not fit NatNet 2.6's f32") from None
    return b""


def _pack_suffix(f: FrameOfData, lay: FrameLayout) -> bytes:
    out = bytearray(_F32.pack(f.software_latency) if lay.software_latency else b"")
    out += _U32.pack(f.timecode) + _U32.pack(f.timecode_sub) + _pack_timestamp(f.timestamp, lay)
    if lay.hires_stamps:
        out += _U64.pack(f.stamp_camera_mid_exposure) + _U64.pack(f.stamp_data_received)
        out += _U64.pack(f.stamp_transmit)
    if lay.precision_timestamp:
        out += _U32.pack(f.precision_timestamp_s) + _U32.pack(f.precision_timestamp_frac)
    if lay.frame_params:
        out += _I16.pack(f.params)
    return bytes(out + _I32.pack(0))  # end-of-data tag


def encode_frame_payload(frame: FrameOfData, version: NatNetVersion) -> bytes:
    """The payload of ``frame`` in ``version``'s layout (no header).

    Writes only what the layout has (:func:`project_frame` is what comes
    back); floats are written as float32 (the ≥ 2.7 timestamp as float64).
    Raises ValueError for a frame the layout cannot hold (a NUL in a name,
    marker lists of different lengths, a value out of its field's range).
    """
    lay = frame_layout(version)
    try:
        out = bytearray(_I32.pack(frame.frame_number))
        out += _pack_section(frame.marker_sets, lay, _pack_marker_set)
        out += _pack_section(frame.unlabeled_markers, lay, lambda m, _: _VEC3.pack(*m))
        out += _pack_section(frame.rigid_bodies, lay, _pack_rigid_body)
        if lay.skeletons:
            out += _pack_section(frame.skeletons, lay, _pack_skeleton)
        if lay.assets:
            out += _pack_section(frame.assets, lay, _pack_asset)
        if lay.labeled_markers:
            out += _pack_section(frame.labeled_markers, lay, _pack_labeled)
        if lay.force_plates:
            out += _pack_section(frame.force_plates, lay, _pack_analog)
        if lay.devices:
            out += _pack_section(frame.devices, lay, _pack_analog)
        out += _pack_suffix(frame, lay)
    except struct.error as exc:
        raise ValueError(f"frame {frame.frame_number} does not fit NatNet {version}: {exc}") from (
            exc
        )
    return bytes(out)


def _project_body(b: RigidBody, lay: FrameLayout) -> RigidBody:
    if not lay.rigid_body_markers:
        b = replace(b, markers=(), marker_ids=(), marker_sizes=())
    return b if lay.rigid_body_params else replace(b, params=1)


def _project_labeled(m: LabeledMarker, lay: FrameLayout) -> LabeledMarker:
    return replace(
        m,
        params=m.params if lay.labeled_params else 0,
        residual=m.residual if lay.labeled_residual else 0.0,
    )


def _project_suffix(frame: FrameOfData, lay: FrameLayout) -> dict[str, Any]:
    """The suffix fields ``lay`` lacks, zeroed; a 2.6 timestamp rounded to float32."""
    out: dict[str, Any] = {}
    if not lay.software_latency:
        out["software_latency"] = 0.0
    if lay.timestamp_bytes == 0:
        out["timestamp"] = 0.0
    elif lay.timestamp_bytes == 4:
        out["timestamp"] = float(_F32.unpack(_pack_timestamp(frame.timestamp, lay))[0])
    if not lay.hires_stamps:
        out.update(stamp_camera_mid_exposure=0, stamp_data_received=0, stamp_transmit=0)
    if not lay.precision_timestamp:
        out.update(precision_timestamp_s=0, precision_timestamp_frac=0)
    if not lay.frame_params:
        out["params"] = 0
    return out


def _project_sections(frame: FrameOfData, lay: FrameLayout) -> dict[str, Any]:
    def bodies(items: tuple[RigidBody, ...]) -> tuple[RigidBody, ...]:
        return tuple(_project_body(b, lay) for b in items)

    def labeled(items: tuple[LabeledMarker, ...]) -> tuple[LabeledMarker, ...]:
        return tuple(_project_labeled(m, lay) for m in items)

    skeletons = tuple(Skeleton(s.id, bodies(s.rigid_bodies)) for s in frame.skeletons)
    assets = tuple(Asset(a.id, bodies(a.rigid_bodies), labeled(a.markers)) for a in frame.assets)
    return {
        "rigid_bodies": bodies(frame.rigid_bodies),
        "skeletons": skeletons if lay.skeletons else (),
        "assets": assets if lay.assets else (),
        "labeled_markers": labeled(frame.labeled_markers) if lay.labeled_markers else (),
        "force_plates": frame.force_plates if lay.force_plates else (),
        "devices": frame.devices if lay.devices else (),
    }


def project_frame(frame: FrameOfData, version: NatNetVersion) -> FrameOfData:
    """What ``frame`` becomes after a trip through ``version``'s layout.

    Fields the version lacks are emptied or zeroed (a rigid body without
    params — NatNet < 2.6 — counts as tracked); a 2.6 timestamp is rounded to
    float32. Other floats are assumed float32 already.
    """
    lay = frame_layout(version)
    return replace(frame, **_project_sections(frame, lay), **_project_suffix(frame, lay))
