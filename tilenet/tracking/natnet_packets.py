"""NatNet packets as values: a sans-I/O parser and encoder (no sockets here).

Every packet starts with a little-endian header ``u16 message id, u16 payload
length``. This module reads and writes the messages a tracking client and a
simulated Motive exchange:

* ``NAT_FRAMEOFDATA`` (7): one mocap frame, in the layout of its stream
  version (:mod:`~tilenet.tracking.natnet_frame`);
* ``NAT_SERVERINFO`` (1): the server's reply to ``NAT_CONNECT`` —
  ``sSender_Server`` of the SDK's NatNetTypes.h::

      char[256] application name, u8[4] application version, u8[4] NatNet version,
      (NatNet ≥ 3.0 servers) u64 high-resolution clock frequency (Hz),
      u16 data port, u8 is-multicast, u8[4] multicast group address

  264 bytes from NatNet 2.x servers (Motive 1.x: sender "NatNetLib"), 279 from
  3.0 and later (the Motive 2.1 capture);
* ``NAT_CONNECT`` (0), ``NAT_KEEPALIVE`` (10), ``NAT_REQUEST`` (2) /
  ``NAT_RESPONSE`` (3), ``NAT_ECHOREQUEST`` (12) / ``NAT_ECHORESPONSE`` (13).

Rule of the parser (as for h11): any bytes either parse or raise
:class:`~tilenet.tracking.errors.NatNetParseError` — never another exception.
Bytes after the header's declared payload length are ignored (UDP gives whole
datagrams; Motive sends exactly header + payload, so extra bytes there are not
part of the message); inside the payload every field must be present.

The message values and ids are :mod:`~tilenet.tracking.natnet_types`'s, the frame
layouts :mod:`~tilenet.tracking.natnet_frame`'s: import them from there.
"""

from __future__ import annotations

import struct

from tilenet.tracking.errors import NatNetParseError
from tilenet.tracking.natnet_frame import (
    encode_frame_payload,
    parse_frame,
)
from tilenet.tracking.natnet_reader import PacketReader
from tilenet.tracking.natnet_types import (
    NAT_CONNECT,
    NAT_ECHORESPONSE,
    NAT_FRAMEOFDATA,
    NAT_KEEPALIVE,
    NAT_REQUEST,
    NAT_RESPONSE,
    NAT_SERVERINFO,
    CommandResponse,
    FrameOfData,
    NatNetMessage,
    NatNetVersion,
    OtherMessage,
    ServerInfo,
    check_version,
)

__all__ = [
    "CONNECT_PAYLOAD_BYTES",
    "DEFAULT_VERSION",
    "encode_connect",
    "encode_echo_response",
    "encode_frame_of_data",
    "encode_keepalive",
    "encode_packet",
    "encode_request",
    "encode_response",
    "encode_server_info",
    "parse_header",
    "parse_packet",
]

#: What Motive 3.1 and later stream; the default of the encoder only. The
#: client never assumes it: it learns the version from the server.
DEFAULT_VERSION: NatNetVersion = (4, 1)

_HEADER = struct.Struct("<HH")
_SENDER = struct.Struct("<256s4B4B")  # sSender: name, app version, NatNet version
_CONNECTION = struct.Struct("<QHB4B")  # clock frequency, data port, multicast, group
_CONNECT_OPTIONS = struct.Struct("<B4B")  # sConnectionOptions: subscribed only, bitstream
_U64 = struct.Struct("<Q")
_I32 = struct.Struct("<i")
_NAME_BYTES = 256
_MAX_PAYLOAD = 0xFFFF

#: ``NAT_CONNECT`` payload length as the SDK's PacketClient.cpp sends it:
#: ``sizeof(sSender) + sizeof(sConnectionOptions) + 4``.
CONNECT_PAYLOAD_BYTES = _SENDER.size + _CONNECT_OPTIONS.size + 4


# ---- reading ---------------------------------------------------------------------------


def parse_header(data: bytes) -> tuple[int, int]:
    """(message id, payload end offset) of a datagram, checked against its length."""
    if len(data) < _HEADER.size:
        raise NatNetParseError("header", 0, f"{_HEADER.size} bytes", f"{len(data)} bytes")
    message_id, length = _HEADER.unpack_from(data, 0)
    end = _HEADER.size + int(length)
    if end > len(data):
        raise NatNetParseError(
            "header", 2, f"a payload of {length} bytes", f"{len(data) - _HEADER.size} bytes"
        )
    return int(message_id), end


def _parse_server_info(buf: bytes, pos: int, end: int) -> ServerInfo:
    r = PacketReader(buf, pos, end)
    raw_name, *versions = r.unpack(_SENDER, "server info sender")
    name = bytes(raw_name).split(b"\x00", 1)[0].decode("utf-8", errors="replace")
    app = (int(versions[0]), int(versions[1]), int(versions[2]), int(versions[3]))
    nat = (int(versions[4]), int(versions[5]), int(versions[6]), int(versions[7]))
    if r.left == 0:  # a NatNet 2.x sender: no clock or connection info
        return ServerInfo(name, app, nat)
    # Anything after the connection info is a later addition, not ours to judge.
    clock, port, multicast, a, b, c, d = r.unpack(_CONNECTION, "server info connection info")
    return ServerInfo(
        name,
        app,
        nat,
        data_port=int(port),
        multicast=bool(multicast),
        multicast_address=(int(a), int(b), int(c), int(d)),
        high_resolution_clock_frequency=int(clock),
    )


def _parse_response(buf: bytes, pos: int, end: int) -> CommandResponse:
    if end - pos == 4:
        return CommandResponse(code=int(_I32.unpack_from(buf, pos)[0]))
    text = buf[pos:end].split(b"\x00", 1)[0].decode("utf-8", errors="replace")
    return CommandResponse(text=text)


def parse_packet(data: bytes, version: NatNetVersion | None = DEFAULT_VERSION) -> NatNetMessage:
    """Parse one datagram. ``version`` (major, minor) fixes the frame layout.

    Returns :class:`FrameOfData`, :class:`ServerInfo`, :class:`CommandResponse`
    or :class:`OtherMessage`; raises :class:`NatNetParseError` for anything
    malformed, and nothing else. A frame with ``version=None`` (not known yet)
    raises :class:`NatNetParseError` too; a version outside 2.0–4.x raises
    ValueError (that is the caller's bug, not the peer's).
    """
    if version is not None:
        check_version(version)
    buf = bytes(data)
    message_id, end = parse_header(buf)
    if message_id == NAT_FRAMEOFDATA:
        if version is None:
            raise NatNetParseError("frame", 0, "a known stream version", "none yet")
        return parse_frame(buf, _HEADER.size, end, version)
    if message_id == NAT_SERVERINFO:
        return _parse_server_info(buf, _HEADER.size, end)
    if message_id == NAT_RESPONSE:
        return _parse_response(buf, _HEADER.size, end)
    return OtherMessage(message_id, buf[_HEADER.size : end])


# ---- writing ---------------------------------------------------------------------------


def encode_packet(message_id: int, payload: bytes) -> bytes:
    """Header plus ``payload``. Raises ValueError above 65535 payload bytes."""
    if len(payload) > _MAX_PAYLOAD:
        raise ValueError(f"NatNet payload must be ≤ {_MAX_PAYLOAD} bytes, got {len(payload)}")
    return _HEADER.pack(message_id, len(payload)) + payload


def _name_field(name: str) -> bytes:
    raw = name.encode("utf-8")
    if len(raw) >= _NAME_BYTES or b"\x00" in raw:
        raise ValueError(f"name must be < {_NAME_BYTES} bytes without NUL, got {raw!r}")
    return raw


def encode_connect(bitstream_version: tuple[int, int, int, int] = (0, 0, 0, 0)) -> bytes:
    """``NAT_CONNECT`` exactly as the SDK's ``PacketClient.cpp`` sends it.

    Payload (273 bytes): a zeroed ``sSender`` (264), ``sConnectionOptions``
    (``subscribedDataOnly`` 0, ``BitstreamVersion`` — (0, 0, 0, 0) asks for
    whatever the server streams, which is what this client does) and 4 zero
    bytes. NatNetLib 3.0 sends only an ``sSender`` ("NatNetLib", 3.0.0.0 ×2);
    Motive answers both with ``NAT_SERVERINFO``.
    """
    options = _CONNECT_OPTIONS.pack(0, *bitstream_version)
    return encode_packet(NAT_CONNECT, bytes(_SENDER.size) + options + bytes(4))


def encode_keepalive() -> bytes:
    """``NAT_KEEPALIVE`` with an empty payload (what unicast clients send)."""
    return encode_packet(NAT_KEEPALIVE, b"")


def encode_request(command: str) -> bytes:
    """``NAT_REQUEST`` carrying ``command`` NUL-terminated (e.g. ``"Bitstream"``)."""
    raw = command.encode("utf-8")
    if b"\x00" in raw:
        raise ValueError(f"command must not contain NUL, got {command!r}")
    return encode_packet(NAT_REQUEST, raw + b"\x00")


def encode_response(response: CommandResponse) -> bytes:
    """``NAT_RESPONSE``: the 4-byte ``code`` or the NUL-terminated ``text``."""
    if response.code is not None:
        return encode_packet(NAT_RESPONSE, _I32.pack(response.code))
    raw = (response.text or "").encode("utf-8")
    if b"\x00" in raw or len(raw) == 3:  # 4 bytes with the NUL would read as a code
        raise ValueError(f"response text must not contain NUL or be 3 bytes, got {raw!r}")
    return encode_packet(NAT_RESPONSE, raw + b"\x00")


def encode_echo_response(request_stamp: int, server_stamp: int) -> bytes:
    """``NAT_ECHORESPONSE``: the request's u64 stamp echoed, then the server's clock ticks."""
    return encode_packet(NAT_ECHORESPONSE, _U64.pack(request_stamp) + _U64.pack(server_stamp))


def encode_server_info(info: ServerInfo) -> bytes:
    """``NAT_SERVERINFO`` (``sSender_Server``); connection info when ``data_port`` is set.

    The high-resolution clock frequency precedes the data port, as in
    NatNetTypes.h (0 when ``high_resolution_clock_frequency`` is None).
    """
    name = _name_field(info.application_name)
    out = _SENDER.pack(name, *info.application_version, *info.natnet_version)
    if info.data_port is not None:
        out += _CONNECTION.pack(
            info.high_resolution_clock_frequency or 0,
            info.data_port,
            1 if info.multicast else 0,
            *(info.multicast_address or (0, 0, 0, 0)),
        )
    return encode_packet(NAT_SERVERINFO, out)


def encode_frame_of_data(frame: FrameOfData, version: NatNetVersion = DEFAULT_VERSION) -> bytes:
    """The ``NAT_FRAMEOFDATA`` packet for ``frame`` in the layout of ``version``.

    Floats are written as float32 (the ≥ 2.7 timestamp as float64), so values
    come back from :func:`parse_packet` rounded to float32; fields the version
    lacks are not written (:func:`project_frame` says what comes back).
    """
    return encode_packet(NAT_FRAMEOFDATA, encode_frame_payload(frame, version))
