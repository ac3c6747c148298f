"""Reliability: a retransmitted command (same src and seq) executes once and is answered again;
another request reusing that (src, seq) is executed, not answered with the old reply."""

from __future__ import annotations

from firmware_proto import messages as m
from firmware_proto.conformance.case import case, require
from firmware_proto.conformance.clauses import clause
from firmware_proto.conformance.endpoint import Endpoint
from firmware_proto.contract import request_flags, success_reply_kind
from firmware_proto.header import Flags
from firmware_proto.session import ReplyTimeout

#: A reachable pose near neutral (δ, φ, r): array frame, rad and mm.
_POSE = (0.0, 0.0, 85.0)


async def executed_per_read(ep: Endpoint, tile: int) -> tuple[int, int]:
    """(executed counter now, how much one GetState itself adds to it: 0 or 1)."""
    first = (await ep.state(tile)).executed
    second = (await ep.state(tile)).executed
    return second, second - first


@case(
    "reliability.duplicate",
    clause=clause("reliability.duplicate"),
    title=(
        "a duplicate sequence number executes once (executed counter) and is answered again;"
        " another request under it is executed"
    ),
)
async def duplicate(ep: Endpoint) -> None:
    rule = clause("reliability.duplicate")
    tile = ep.root
    await ep.settle(tile)
    ep.touched(tile)
    before, per_read = await executed_per_read(ep, tile)
    require(
        per_read in (0, 1),
        clause("state.counters"),
        "executed counter growth over one GetState",
        expected="0 or 1",
        got=per_read,
    )
    body = m.SetPose(*_POSE)
    request = ep.session.make(body, dst=tile, flags=request_flags(body))
    answer = success_reply_kind(request)  # PoseTaken, as it is asked for
    assert answer is not None
    replies = [await ep.session.exchange(request, retransmit=False)]
    # The same frame again, and once more marked as a retransmission.
    replies.append(await ep.session.exchange(request, retransmit=False))
    again = m.Message(
        request.body,
        seq=request.seq,
        src=request.src,
        dst=request.dst,
        flags=request.flags | Flags.RETRANSMIT,
        hop_limit=request.hop_limit,
    )
    replies.append(await ep.session.exchange(again, retransmit=False))
    kinds = [type(r.body).__name__ for r in replies]
    require(
        all(isinstance(r.body, answer) for r in replies),
        rule,
        "reply to each copy",
        expected=f"{answer.__name__} ×3",
        got=kinds,
    )
    require(
        replies[1].body == replies[0].body == replies[2].body,
        rule,
        "the repeated reply",
        expected=replies[0].body,
        got=[r.body for r in replies[1:]],
    )
    after = (await ep.state(tile)).executed
    require(
        after - before == per_read + 1,
        rule,
        "executed counter after 3 copies of one SetPose",
        expected=f"+{per_read + 1} (1 SetPose + {per_read} for GetState)",
        got=f"+{after - before}",
    )
    # A new session may reuse the seq inside the window: another request is new.
    other = m.Message(m.GetState(), seq=request.seq, src=request.src, dst=request.dst)
    try:
        reply = await ep.session.exchange(other)
    except ReplyTimeout:
        reply = None
    require(
        reply is not None and reply.seq == request.seq and isinstance(reply.body, m.StateReport),
        rule,
        "reply to a GetState reusing the SetPose's seq",
        expected=f"StateReport under seq {request.seq}",
        got="no reply (the cached PoseTaken, presumably)"
        if reply is None
        else f"{type(reply.body).__name__} under seq {reply.seq}",
    )
