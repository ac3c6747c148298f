"""Framing: COBS + 0x00 delimiter, CRC-32, bounded frames, resynchronisation."""

from __future__ import annotations

import asyncio

from firmware_proto import messages as m
from firmware_proto.addresses import HOST
from firmware_proto.codec import encode, pack_body
from firmware_proto.conformance.case import case, require
from firmware_proto.conformance.clauses import clause
from firmware_proto.conformance.endpoint import Endpoint
from firmware_proto.conformance.expect import expect_frame_pong
from firmware_proto.conformance.frames import bad_crc_frame, header_for, raw_frame
from firmware_proto.constants import MAX_FRAME_WIRE_BYTES
from firmware_proto.errors import ERROR_KINDS
from firmware_proto.header import Flags

_CRC = ERROR_KINDS.index("crc")
_TOO_LONG = ERROR_KINDS.index("too_long")


async def _require_counted(ep: Endpoint, kind: int, before: int, what: str) -> None:
    """Require the root's ``decode_errors[kind]`` to have risen above ``before``."""
    after = (await ep.state(ep.root)).decode_errors[kind]
    require(
        after >= before + 1,
        clause("state.counters"),
        what,
        expected=f"≥ {before + 1}",
        got=after,
    )


@case(
    "framing.valid_frame",
    clause=clause("framing"),
    title="a valid frame is answered, the reply's envelope echoes the request",
)
async def valid_frame(ep: Endpoint) -> None:
    rule = clause("header.reply")
    request = ep.session.make(m.Ping(0x5EED_0001), dst=ep.root)
    reply = await ep.session.exchange(request)
    require(isinstance(reply.body, m.Pong), rule, "reply type", expected="Pong", got=reply.body)
    require(reply.seq == request.seq, rule, "reply seq", expected=request.seq, got=reply.seq)
    require(reply.dst == HOST, rule, "reply dst", expected=f"HOST 0x{HOST:04x}", got=hex(reply.dst))
    require(reply.src == ep.root, rule, "reply src", expected=hex(ep.root), got=hex(reply.src))
    require(
        bool(reply.flags & Flags.RESPONSE), rule, "RESPONSE flag", expected="set", got=reply.flags
    )


@case(
    "framing.bad_crc",
    clause=clause("framing.crc"),
    title="a frame with a bad CRC is ignored and counted",
)
async def bad_crc(ep: Endpoint) -> None:
    rule = clause("framing.crc")
    before = (await ep.state(ep.root)).decode_errors[_CRC]
    request = ep.session.make(m.Ping(0xBADC_0C00), dst=ep.root)
    reply = await ep.session.exchange_frame(
        bad_crc_frame(request),
        seq=request.seq,
        dst=request.dst,
        request_type=m.Ping.TYPE,
        wait_s=ep.options.quiet_s,
    )
    require(reply is None, rule, "reply to a bad-CRC frame", expected="none", got=reply)
    await _require_counted(ep, _CRC, before, "crc error counter in StateReport.decode_errors")


@case(
    "framing.garbage_then_valid",
    clause=clause("framing.resync"),
    title="garbage ended by a delimiter, then a valid frame: the frame is answered",
)
async def garbage_then_valid(ep: Endpoint) -> None:
    rule = clause("framing.resync")
    errors_before = sum((await ep.state(ep.root)).decode_errors)
    garbage = bytes([0x55, 0xAA, 0x13, 0x11, 0xFF, 0x7E, 0x80]) * 6 + b"\x00"
    request = ep.session.make(m.Ping(0x6A4B_A6E0), dst=ep.root)
    await expect_frame_pong(ep, request, garbage + encode(request), "framing.resync")
    errors_after = sum((await ep.state(ep.root)).decode_errors)
    require(
        errors_after >= errors_before + 1,
        rule,
        "decode error counters (StateReport.decode_errors) after garbage",
        expected=f"total ≥ {errors_before + 1}",
        got=errors_after,
    )


@case(
    "framing.split_writes",
    clause=clause("framing"),
    title="a frame split across many writes (one byte each) is answered",
)
async def split_writes(ep: Endpoint) -> None:
    request = ep.session.make(m.Ping(0x5B11_7000), dst=ep.root)
    frame = encode(request)
    for i in range(len(frame) - 1):
        await ep.session.send_raw(frame[i : i + 1])
        await asyncio.sleep(0.001)
    # The last byte (the delimiter) completes the frame; the reply is awaited from here.
    await expect_frame_pong(ep, request, frame[-1:], "framing")


@case(
    "framing.oversized",
    clause=clause("framing.max_frame"),
    title="a frame longer than the maximum is dropped and counted; the next one is answered",
)
async def oversized(ep: Endpoint) -> None:
    rule = clause("framing.max_frame")
    before = (await ep.state(ep.root)).decode_errors[_TOO_LONG]
    request = ep.session.make(m.Ping(0x0BE5_12ED), dst=ep.root)
    # A Ping whose body carries a long extra field: intact CRC, so a receiver with an
    # unbounded buffer would decode it and nack BAD_BODY. A conforming one drops it.
    payload = pack_body(request.body)  # 0x91 (array of 1) + the nonce
    padded = b"\x92" + payload[1:] + b"\xc5\x01\x2c" + b"\x01" * 300  # + bin16 of 300 bytes
    frame = raw_frame(header_for(request), padded)
    require(
        len(frame) > MAX_FRAME_WIRE_BYTES,
        rule,
        "test frame length",
        expected=f"> {MAX_FRAME_WIRE_BYTES}",
        got=len(frame),
    )
    reply = await ep.session.exchange_frame(
        frame, seq=request.seq, dst=request.dst, request_type=m.Ping.TYPE, wait_s=ep.options.quiet_s
    )
    require(reply is None, rule, "reply to an oversized frame", expected="none", got=reply)
    follow = ep.session.make(m.Ping(0x0BE5_12EE), dst=ep.root)
    await expect_frame_pong(ep, follow, encode(follow), "framing.max_frame")
    await _require_counted(ep, _TOO_LONG, before, "too_long counter in StateReport.decode_errors")
