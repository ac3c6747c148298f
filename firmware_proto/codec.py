"""Sans-I/O frame codec: :func:`encode` a Message to wire bytes, :class:`Decoder` back.

Frame on the wire::

    COBS( header[12] ‖ body[msgpack] ‖ crc32_le[4] ) ‖ 0x00

CRC-32 is ISO-HDLC (zlib.crc32: poly 0x04C11DB7 reflected, init and xorout
0xFFFFFFFF; check value 0xCBF43926 for b"123456789") over header ‖ body. The
CRC is catalogue-independent, so a receiver can tell noise (CrcError) from an
intact frame of another protocol version (VersionMismatch) or another catalogue
(SchemaMismatch via the header's per-type schema tag) and nack the latter two.

Decoding order (first failure wins, each counted under its ``kind``):
cobs → truncated → crc → bad_version → unknown_type → bad_schema → bad_body.
"""

from __future__ import annotations

import dataclasses
import struct
import zlib
from collections.abc import Callable
from typing import Any

import msgpack

from firmware_proto.cobs import cobs_decode_buffer, cobs_encode
from firmware_proto.constants import DELIMITER, MAX_FRAME_WIRE_BYTES
from firmware_proto.errors import (
    ERROR_KINDS,
    BadBody,
    CobsError,
    CrcError,
    FrameTooLong,
    FrameTooLongError,
    MessageValueError,
    ProtocolError,
    SchemaMismatch,
    TruncatedError,
    UnknownType,
    VersionMismatch,
)
from firmware_proto.header import HEADER, HEADER_SIZE, HOPS_OFFSET, PROTOCOL_VERSION, Header
from firmware_proto.messages import CATALOGUE, SCHEMA_TAGS, Body, Message
from firmware_proto.messages.builders import slot_setter
from firmware_proto.messages.envelope import FLAGS_BY_BYTE

__all__ = [
    "CRC_CHECK_VALUE",
    "CRC_SIZE",
    "MAX_ENCODED_BYTES",
    "MIN_DECODED_BYTES",
    "Decoder",
    "decode_frame",
    "encode",
    "encode_frame",
    "pack_body",
    "with_hops",
]

CRC_SIZE: int = 4
#: zlib.crc32(b"123456789"): the catalogue check value of CRC-32/ISO-HDLC.
CRC_CHECK_VALUE: int = 0xCBF43926
#: Longest COBS block accepted (the delimiter takes the last byte of MAX_FRAME_WIRE_BYTES).
MAX_ENCODED_BYTES: int = MAX_FRAME_WIRE_BYTES - 1
#: Shortest valid decoded frame: header, a 1-byte msgpack body, CRC.
MIN_DECODED_BYTES: int = HEADER_SIZE + 1 + CRC_SIZE

_DELIM = bytes([DELIMITER])
_crc32 = zlib.crc32
#: CRC-32 residue: zlib.crc32(x + crc32(x).to_bytes(4, "little")) for every x, and for
#: a given x no other 4-byte trailer gives it (the CRC of the last 32 bits is a
#: bijection), so "crc32(frame) == residue" is exactly "stored CRC == computed CRC"
#: for one crc32 over the whole frame, with no slicing and no int.from_bytes.
_CRC_RESIDUE: int = 0x2144DF1C
_CRC = struct.Struct("<I")
# One long-lived Packer: msgpack.packb builds a new Packer (and parses its options)
# on every call, about as long as packing a small body. Safe to share: the C
# Packer holds the GIL for a whole pack() (no default= callback can re-enter it)
# and resets its buffer when a pack fails.
_pack = msgpack.Packer(use_single_float=True, use_bin_type=True, autoreset=True).pack
# msgpack ≥ 1.0 (pyproject pins ≥ 1.0.7) already defaults to raw=False,
# strict_map_key=True; spelling them out per call costs keyword parsing on
# every frame.
_unpackb = msgpack.unpackb
_header_pack = HEADER.pack
_header_unpack_from = HEADER.unpack_from
#: type id → (schema tag, field count, body builder, class): one lookup per frame.
_BODIES: dict[int, tuple[int, int, Callable[[Any], Body], type[Body]]] = {
    t: (SCHEMA_TAGS[t], len(cls.FIELDS), cls._FROM_WIRE, cls) for t, cls in CATALOGUE.items()
}


# A decoded Message is built without re-checking header fields the struct unpack
# bounded already, storing through the slot descriptors (see
# messages.builders.compile_builders): once per received frame.
_new = object.__new__
(
    _set_body,
    _set_seq,
    _set_src,
    _set_dst,
    _set_flags,
    _set_hops,
    _set_hop_limit,
    _set_frame_len,
) = (slot_setter(Message, f.name) for f in dataclasses.fields(Message))


def pack_body(body: Body) -> bytes:
    """The msgpack bytes of a body: a positional array, floats as float32, bytes as bin."""
    # body._GET(body) is body.to_wire() without the extra Python frame (hot path).
    out: bytes = _pack(body._GET(body))
    return out


def encode_frame(header: Header, payload: bytes) -> bytes:
    """Frame arbitrary header and body bytes (delimiter included).

    The building block of :func:`encode`; public so tests and the conformance
    suite can build frames of another version, type or schema on purpose.
    Raises :class:`FrameTooLong`.
    """
    raw = header.pack() + payload
    raw += _CRC.pack(_crc32(raw))
    enc = cobs_encode(raw)
    if len(enc) > MAX_ENCODED_BYTES:
        raise FrameTooLong(len(enc) + 1, MAX_FRAME_WIRE_BYTES)
    return enc + _DELIM


def encode(message: Message) -> bytes:
    """One whole frame for ``message``, delimiter included. Raises FrameTooLong."""
    body = message.body
    t = body.TYPE
    raw = _header_pack(
        PROTOCOL_VERSION,
        t,
        SCHEMA_TAGS[t],
        message.flags,
        message.seq,
        message.src,
        message.dst,
        message.hops,
        message.hop_limit,
    ) + _pack(body._GET(body))
    raw += _CRC.pack(_crc32(raw))
    enc = cobs_encode(raw)
    if len(enc) > MAX_ENCODED_BYTES:
        raise FrameTooLong(len(enc) + 1, MAX_FRAME_WIRE_BYTES)
    return enc + _DELIM


def with_hops(frame: bytes, hops: int) -> bytes:
    """``frame`` re-encoded with its header's ``hops`` set to ``hops`` (CRC recomputed).

    The one alteration a forwarder makes (docs/protocol.md §9.3), done on the
    bytes so it works for frames this catalogue cannot decode (another version,
    an unknown type or schema: the header layout is common to every version).
    ``frame`` is one whole encoded frame, trailing 0x00 included; so is the result.

    The frame must be intact: a CRC that does not match raises :class:`CrcError`
    (recomputing it would turn noise into a valid frame), a bad COBS block
    :class:`CobsError`, a frame shorter than MIN_DECODED_BYTES
    :class:`TruncatedError`. ``hops`` outside 0..255, or a frame not ending in
    exactly one delimiter, raise ValueError.
    """
    if type(hops) is not int or not 0 <= hops <= 0xFF:
        raise ValueError(f"hops must be an int in 0..255, got {hops!r}")
    if len(frame) < 2 or frame[-1] != DELIMITER:
        raise ValueError(f"expected one whole frame ending in 0x00, got {frame[-8:].hex()}")
    block = frame[:-1]
    raw = cobs_decode_buffer(block)
    n = len(raw)
    if n < MIN_DECODED_BYTES:
        raise TruncatedError(n, MIN_DECODED_BYTES, block)
    if _crc32(raw) != _CRC_RESIDUE:
        (got,) = _CRC.unpack_from(raw, n - CRC_SIZE)
        raise CrcError(_crc32(memoryview(raw)[:-CRC_SIZE]), got, block)
    if raw[HOPS_OFFSET] == hops:
        return bytes(frame)
    raw[HOPS_OFFSET] = hops
    del raw[-CRC_SIZE:]
    raw += _CRC.pack(_crc32(raw))
    return cobs_encode(bytes(raw)) + _DELIM


def decode_frame(frame: bytes) -> Message | ProtocolError:
    """Decode one COBS block (delimiter stripped). Never raises on bad input.

    The message's ``frame_len`` is ``len(frame) + 1`` (the delimiter counted).
    """
    try:
        raw = cobs_decode_buffer(frame)
    except CobsError as e:
        return e
    n = len(raw)
    if n < MIN_DECODED_BYTES:
        return TruncatedError(n, MIN_DECODED_BYTES, frame)
    if _crc32(raw) != _CRC_RESIDUE:
        (got,) = _CRC.unpack_from(raw, n - CRC_SIZE)
        return CrcError(_crc32(memoryview(raw)[:-CRC_SIZE]), got, frame)
    version, t, schema, flags, seq, src, dst, hops, hop_limit = _header_unpack_from(raw)
    if version != PROTOCOL_VERSION:
        return VersionMismatch(Header.unpack(raw), PROTOCOL_VERSION, frame)
    entry = _BODIES.get(t)
    if entry is None:
        return UnknownType(Header.unpack(raw), frame)
    tag, n_fields, from_wire, cls = entry
    if schema != tag:
        return SchemaMismatch(Header.unpack(raw), tag, frame)
    try:
        items: Any = _unpackb(raw[HEADER_SIZE:-CRC_SIZE])
    except Exception as e:  # msgpack raises many types (ExtraData, FormatError, ValueError...)
        return BadBody(Header.unpack(raw), f"msgpack: {type(e).__name__}: {e}", frame)
    if type(items) is not list:
        return BadBody(Header.unpack(raw), f"body is {type(items).__name__}, not an array", frame)
    if len(items) != n_fields:
        return BadBody(
            Header.unpack(raw),
            f"{cls.__name__} has {n_fields} fields, body has {len(items)}",
            frame,
        )
    try:
        body = from_wire(items)
    except MessageValueError as e:
        return BadBody(Header.unpack(raw), str(e), frame)
    message = _new(Message)
    _set_body(message, body)
    _set_seq(message, seq)
    _set_src(message, src)
    _set_dst(message, dst)
    _set_flags(message, FLAGS_BY_BYTE[flags])
    _set_hops(message, hops)
    _set_hop_limit(message, hop_limit)
    _set_frame_len(message, len(frame) + 1)
    return message


class Decoder:
    """Streaming frame decoder: feed it bytes, get the frames those bytes completed.

    The buffer never holds more than MAX_ENCODED_BYTES; a longer run without a
    delimiter is reported once as FrameTooLongError and skipped up to the next
    delimiter (resynchronisation). Empty frames (consecutive delimiters) are
    idle fill and are ignored. ``counters`` counts each error kind plus
    ``"frames"`` (messages delivered).
    """

    __slots__ = ("_buf", "_skipping", "counters")

    def __init__(self) -> None:
        self._buf = bytearray()
        self._skipping = False
        self.counters: dict[str, int] = dict.fromkeys(("frames", *ERROR_KINDS), 0)

    @property
    def buffered(self) -> int:
        """Bytes held waiting for a delimiter."""
        return len(self._buf)

    @property
    def errors(self) -> int:
        """Total errors of every kind."""
        return sum(v for k, v in self.counters.items() if k != "frames")

    def error_counts(self) -> tuple[int, ...]:
        """Error counters in ERROR_KINDS order (as StateReport.decode_errors)."""
        c = self.counters
        return tuple(c[k] for k in ERROR_KINDS)

    def reset(self) -> None:
        """Drop any partial frame (counters kept)."""
        self._buf.clear()
        self._skipping = False

    def feed(self, data: bytes | bytearray | memoryview) -> list[Message | ProtocolError]:
        """Consume ``data``; return the messages and protocol errors it completed, in order."""
        data = bytes(data)
        n = len(data)
        # Fast path for the usual Link.receive chunk: exactly one whole frame (the cheap
        # state checks first: with bytes held the search would be done twice).
        if (
            not self._buf
            and not self._skipping
            and 1 < n <= MAX_ENCODED_BYTES + 1
            and data.find(DELIMITER) == n - 1
        ):
            return [self._decode(data[:-1])]
        return self._feed_stream(data)

    def _feed_stream(self, data: bytes) -> list[Message | ProtocolError]:
        # The general path: any number of frames, partial ones buffered across calls.
        out: list[Message | ProtocolError] = []
        start, n = 0, len(data)
        while start < n:
            k = data.find(DELIMITER, start)
            if k < 0:
                self._hold(data[start:], out)
                break
            frame = self._complete(data, start, k)
            start = k + 1
            if frame:
                out.append(self._decode(frame))
        return out

    def _hold(self, tail: bytes, out: list[Message | ProtocolError]) -> None:
        # Bytes with no delimiter yet: keep them, or report the run as too long.
        if self._skipping:
            return
        buf = self._buf
        if len(buf) + len(tail) > MAX_ENCODED_BYTES:
            err = FrameTooLongError(len(buf) + len(tail), MAX_ENCODED_BYTES, bytes(buf[:64]))
            self.counters[err.kind] += 1
            out.append(err)
            buf.clear()
            self._skipping = True
        else:
            buf += tail

    def _complete(self, data: bytes, start: int, end: int) -> bytes | None:
        # The frame a delimiter at data[end] completes; None while skipping a long run.
        if self._skipping:
            self._skipping = False
            return None
        buf = self._buf
        if not buf:
            return data[start:end]
        buf += data[start:end]
        frame = bytes(buf)
        buf.clear()
        return frame

    def _decode(self, frame: bytes) -> Message | ProtocolError:
        if len(frame) > MAX_ENCODED_BYTES:
            result: Message | ProtocolError = FrameTooLongError(
                len(frame), MAX_ENCODED_BYTES, frame[:64]
            )
        else:
            result = decode_frame(frame)
        if isinstance(result, Message):
            self.counters["frames"] += 1
        else:
            self.counters[result.kind] += 1
        return result
