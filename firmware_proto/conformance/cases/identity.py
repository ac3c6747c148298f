"""Ping, Info, Identify and the schema fingerprint; frames of another version, schema or type."""

from __future__ import annotations

from firmware_proto import messages as m
from firmware_proto.codec import pack_body
from firmware_proto.conformance.case import case, require
from firmware_proto.conformance.clauses import clause
from firmware_proto.conformance.endpoint import Endpoint
from firmware_proto.conformance.expect import expect_frame_nack, require_nack
from firmware_proto.conformance.frames import header_for, raw_frame, unknown_type_id
from firmware_proto.contract import request_flags
from firmware_proto.enums import NackCode
from firmware_proto.header import PROTOCOL_VERSION
from firmware_proto.messages import SCHEMA_FINGERPRINT


@case("messages.ping", clause=clause("messages.ping"), title="Ping is answered by Pong(nonce)")
async def ping(ep: Endpoint) -> None:
    rule = clause("messages.ping")
    for nonce in (0, 1, 0x8000_0000, 0xFFFF_FFFF, 0x1234_5678):
        pong = await ep.session.call(m.Ping(nonce), dst=ep.root, expect=m.Pong)
        require(pong.nonce == nonce, rule, "Pong.nonce", expected=nonce, got=pong.nonce)
        require(
            pong.request_hops == 0,
            rule,
            "Pong.request_hops from the USB tile",
            expected=0,
            got=pong.request_hops,
        )


@case(
    "messages.info",
    clause=clause("messages.info"),
    title="Info reports our protocol version, schema fingerprint and a unique id",
)
async def info(ep: Endpoint) -> None:
    rule = clause("messages.info")
    ids: dict[bytes, int] = {}
    for tile in ep.tiles:
        got = await ep.info(tile)
        require(
            got.protocol_version == PROTOCOL_VERSION,
            rule,
            f"tile 0x{tile:04x} Info.protocol_version",
            expected=PROTOCOL_VERSION,
            got=got.protocol_version,
        )
        require(
            got.schema_fingerprint == SCHEMA_FINGERPRINT,
            rule,
            f"tile 0x{tile:04x} Info.schema_fingerprint",
            expected=f"0x{SCHEMA_FINGERPRINT:08x}",
            got=f"0x{got.schema_fingerprint:08x}",
        )
        require(bool(got.firmware), rule, "Info.firmware", expected="non-empty", got="''")
        require(bool(got.unique_id), rule, "Info.unique_id", expected="non-empty", got="b''")
        other = ids.setdefault(got.unique_id, tile)
        require(
            other == tile,
            rule,
            "Info.unique_id distinct per tile",
            expected="distinct ids",
            got=f"0x{other:04x} and 0x{tile:04x} both {got.unique_id.hex()}",
        )


@case(
    "header.version_mismatch",
    clause=clause("header.version"),
    title="a frame of another protocol version is rejected with Nack VERSION_MISMATCH",
)
async def version_mismatch(ep: Endpoint) -> None:
    rule = clause("header.version")
    request = ep.session.make(m.Ping(0x7E55_0002), dst=ep.root)
    frame = raw_frame(header_for(request, version=PROTOCOL_VERSION + 1), pack_body(request.body))
    nack = await expect_frame_nack(
        ep,
        frame,
        seq=request.seq,
        request_type=m.Ping.TYPE,
        rule=rule,
        what="reply to a version-2 Ping",
    )
    require_nack(
        nack,
        rule,
        NackCode.VERSION_MISMATCH,
        detail=PROTOCOL_VERSION,
        detail_what="the tile's version",
    )


@case(
    "header.schema_mismatch",
    clause=clause("header.schema"),
    title="a frame with another schema tag is rejected with Nack SCHEMA_MISMATCH",
)
async def schema_mismatch(ep: Endpoint) -> None:
    rule = clause("header.schema")
    request = ep.session.make(m.Ping(0x5C4E_0003), dst=ep.root)
    tag = m.SCHEMA_TAGS[m.Ping.TYPE] ^ 0x5A
    frame = raw_frame(header_for(request, schema=tag), pack_body(request.body))
    nack = await expect_frame_nack(
        ep, frame, seq=request.seq, request_type=m.Ping.TYPE, rule=rule, what="reply"
    )
    require_nack(
        nack,
        rule,
        NackCode.SCHEMA_MISMATCH,
        detail=SCHEMA_FINGERPRINT,
        detail_what="the tile's fingerprint",
        show=lambda value: f"0x{value:08x}",
    )


@case(
    "messages.unknown_type",
    clause=clause("messages.unknown"),
    title="a message type outside the catalogue is nacked UNKNOWN_TYPE",
)
async def unknown_type(ep: Endpoint) -> None:
    rule = clause("messages.unknown")
    type_id = unknown_type_id()
    template = ep.session.make(m.Ping(0), dst=ep.root)
    frame = raw_frame(header_for(template, type=type_id, schema=0), b"\x90")
    nack = await expect_frame_nack(
        ep,
        frame,
        seq=template.seq,
        request_type=type_id,
        rule=rule,
        what=f"reply to type 0x{type_id:02x}",
    )
    require_nack(nack, rule, NackCode.UNKNOWN_TYPE, detail=type_id, detail_what="the type id")


@case(
    "messages.identify",
    clause=clause("messages.identify"),
    title="Identify is acknowledged in every mode, latched included, and moves nothing",
)
async def identify(ep: Endpoint) -> None:
    rule = clause("messages.identify")
    tile = ep.root
    before = await ep.settle(tile)
    await ep.command(tile, m.EmergencyStop())
    ep.touched(tile)
    try:
        body = m.Identify(2.0)
        reply = await ep.session.exchange(
            ep.session.make(body, dst=tile, flags=request_flags(body))
        )
        require(
            isinstance(reply.body, m.Ack),
            rule,
            f"reply to Identify sent to latched tile 0x{tile:04x}",
            expected="Ack (Identify is not a motion request: no latch refuses it)",
            got=reply.body,
        )
        after = await ep.state(tile)
        require(
            after.joint_target == before.joint_target and not after.moving,
            rule,
            f"tile 0x{tile:04x} joint target after Identify",
            expected=f"unchanged {before.joint_target}, not moving",
            got=f"{after.joint_target}, moving {after.moving}",
        )
    finally:
        await ep.command(tile, m.Identify(0.0))
        await ep.command(tile, m.Resume())
