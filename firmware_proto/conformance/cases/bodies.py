"""Bodies (§6.1): malformed ones are nacked BAD_BODY; the canonical msgpack set is accepted."""

from __future__ import annotations

from firmware_proto import messages as m
from firmware_proto.conformance.case import case, require
from firmware_proto.conformance.clauses import clause
from firmware_proto.conformance.endpoint import Endpoint
from firmware_proto.conformance.expect import expect_frame_nack, expect_frame_pong
from firmware_proto.conformance.frames import header_for, raw_frame
from firmware_proto.enums import NackCode
from firmware_proto.header import Flags

#: Ping bodies a receiver MUST reject (what is wrong → msgpack bytes). Ping is [nonce: uint32].
BAD_PING_BODIES: dict[str, bytes] = {
    "not an array (fixint 5)": b"\x05",
    "two elements for one field": b"\x92\x05\x06",
    "an empty array": b"\x90",
    "a str where a uint belongs": b"\x91\xa1x",
    "a bool where a uint belongs": b"\x91\xc3",
    "a negative value for a uint (int8 −1)": b"\x91\xd0\xff",
    "a float32 where a uint belongs": b"\x91\xca\x3f\x80\x00\x00",
    "a byte after the array": b"\x91\x05\xc0",
}

#: Encodings of Ping(nonce = 5) inside the canonical set (§6.1) a receiver MUST accept:
#: every integer width of the set, not only the shortest.
CANONICAL_PING_BODIES: dict[str, bytes] = {
    "positive fixint": b"\x91\x05",
    "uint8": b"\x91\xcc\x05",
    "uint16": b"\x91\xcd\x00\x05",
    "uint32": b"\x91\xce\x00\x00\x00\x05",
}


@case(
    "messages.bad_body",
    clause=clause("messages.body"),
    title="bodies not an array, of the wrong count, type or range, or trailing → Nack BAD_BODY",
)
async def bad_body(ep: Endpoint) -> None:
    rule = clause("messages.body")
    for what, payload in BAD_PING_BODIES.items():
        template = ep.session.make(m.Ping(0), dst=ep.root, flags=Flags.ACK_REQUESTED)
        frame = raw_frame(header_for(template), payload)
        nack = await expect_frame_nack(
            ep,
            frame,
            seq=template.seq,
            request_type=m.Ping.TYPE,
            rule=rule,
            what=f"reply to a Ping with {what} ({payload.hex()})",
        )
        require(
            nack.code == NackCode.BAD_BODY,
            rule,
            f"Nack.code for a Ping with {what}",
            expected="BAD_BODY",
            got=nack.code.name,
        )


@case(
    "messages.canonical_encoding",
    clause=clause("messages.body"),
    title="every integer width of the canonical msgpack set is accepted (Ping nonce 5 → Pong 5)",
)
async def canonical_encoding(ep: Endpoint) -> None:
    for what, payload in CANONICAL_PING_BODIES.items():
        template = ep.session.make(m.Ping(5), dst=ep.root)
        await expect_frame_pong(
            ep,
            template,
            raw_frame(header_for(template), payload),
            "messages.body",
            f"reply to a Ping whose nonce is a {what} ({payload.hex()})",
        )
