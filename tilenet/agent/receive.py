"""The receive path: one routing decision per frame, then execute, forward or drop.

Theory of operation
-------------------
The agent's port readers feed every decoded item of a port to
:func:`on_message` (a :class:`~firmware_proto.messages.Message`) or
:func:`on_error` (a :class:`~firmware_proto.errors.ProtocolError`). Nothing here
awaits: a frame is routed and executed in one step, as firmware does in its
UART poll loop. Every function here takes ``(ctx, frame, port, now)``, in the
order of a handler's ``(ctx, msg, port, now)``. Every frame goes through one decision,
:func:`firmware_proto.routing.route`, with the tile's route context:

=====================  ==============================================================
frame                  what happens
=====================  ==============================================================
BROADCAST              de-duplicated on (src, seq) *before* routing; the first copy
                       is flooded (never back out of its arrival port) and delivered
LOCAL                  delivered (link-local: a neighbour or the host on USB)
for this tile          delivered
for another tile       forwarded with fail-over; no route → dropped, and nacked
                       (NO_ROUTE / HOP_LIMIT) if the sender asked for an answer
HOST, arrived on USB   a host frame looped back: dropped
intact, undecodable    routed by its header like any frame: forwarded as its own
(HeaderError)          bytes, flooded once, or — for this tile — nacked with the
                       reason (VERSION_MISMATCH, UNKNOWN_TYPE, SCHEMA_MISMATCH, ...)
corrupt (CRC, COBS...) counted by the port's decoder, nothing else
=====================  ==============================================================

:func:`deliver` executes a request through the handler table
(:data:`tilenet.agent.table.HANDLERS`) under the message contract
(``type(body).CONTRACT``, :mod:`firmware_proto.contract`):

1. a reply (Flags.RESPONSE) or a reply type sent as a request is counted and
   dropped;
2. ``dedup`` types, unicast: a retransmission is answered from the reply cache
   (:class:`~tilenet.agent.reply_cache.ReplyCache`) and not executed again;
3. ``motion`` types are refused (LATCHED) while a latch is set;
4. the handler runs; a :class:`~tilenet.agent.errors.Refused` — or a handler
   bug, as INTERNAL — becomes a Nack;
5. the answer follows the flag rule: an executed unicast request with
   ACK_REQUESTED gets its typed reply or an Ack, one without gets none unless
   it is a query; a refused unicast request always gets a Nack; a broadcast
   and link-local chatter are never answered.

Nothing here raises out to the reader for a bad frame (errors are counted and
nacked), and a Nack never moves a motor.
"""

from __future__ import annotations

import structlog

from firmware_proto import messages as m
from firmware_proto.addresses import BROADCAST, HOST, LOCAL, Port
from firmware_proto.contract import refusal_answered, success_reply_kind
from firmware_proto.enums import NackCode
from firmware_proto.errors import HeaderError, ProtocolError
from firmware_proto.header import Flags
from firmware_proto.messages import Contract, Message, nack_for_error
from firmware_proto.routing import DropReason, route
from tilenet.agent.context import AgentContext, Handler
from tilenet.agent.errors import Refused
from tilenet.agent.ports import PortState

__all__ = ["deliver", "on_error", "on_message"]

_log = structlog.get_logger("tilenet.agent")
_DELIM = b"\x00"
_NACKED_DROPS = (DropReason.NO_ROUTE, DropReason.HOP_LIMIT)


def on_message(ctx: AgentContext, msg: Message, ps: PortState, now: float) -> None:
    """A decoded frame arrived on ``ps`` at loop time ``now`` (s)."""
    st = ctx.st
    ps.rx_frames += 1
    last = ps.last_rx
    ps.last_rx = now
    port = ps.port
    if port is not Port.USB and (last is None or now - last > st.config.link_timeout):
        ctx.net.refresh_links(now)  # the link just came (back) up
    arrival = st.port_dir[port]
    dst = msg.dst
    if dst == BROADCAST:
        if st.flood.seen(msg.src, msg.seq, now):
            st.counters.flood_duplicates += 1
            return
        decision = route(st.route, msg, arrival)
        if decision.forward:
            ctx.net.forward(msg, decision.forward, arrival)
        deliver(ctx, msg, ps, now)
        return
    if dst == LOCAL:
        deliver(ctx, msg, ps, now)
        return
    if dst == HOST and port is Port.USB:
        return  # a host frame looped back to us; never send it back
    decision = route(st.route, msg, arrival)
    if decision.deliver:
        deliver(ctx, msg, ps, now)
    elif decision.forward:
        ctx.net.forward(msg, decision.forward, arrival)
    else:
        _drop(ctx, msg, ps, decision.drop)


def _drop(ctx: AgentContext, msg: Message, ps: PortState, reason: DropReason | None) -> None:
    """A unicast frame with nowhere to go: counted, and nacked if an answer was asked for."""
    st = ctx.st
    st.counters.route_drops += 1
    flags = msg.flags
    if flags & Flags.ACK_REQUESTED and not flags & Flags.RESPONSE and reason in _NACKED_DROPS:
        code = NackCode.HOP_LIMIT if reason is DropReason.HOP_LIMIT else NackCode.NO_ROUTE
        ctx.net.reply_route(ps, False, msg.nack(code, src=st.address, detail=msg.dst))


def deliver(ctx: AgentContext, msg: Message, ps: PortState, now: float) -> None:
    """Execute a request addressed to this tile (or LOCAL, or broadcast) and answer it."""
    counters = ctx.st.counters
    if msg.flags & Flags.RESPONSE:
        counters.responses_ignored += 1
        return
    cls = type(msg.body)
    handler = ctx.handlers.get(cls)
    if handler is None:
        counters.responses_ignored += 1  # a reply type sent as a request
        return
    contract = cls.CONTRACT
    dedup = contract.dedup and msg.dst != BROADCAST
    if dedup:
        duplicate, cached = ctx.replies.lookup(msg, now)
        if duplicate:
            counters.duplicates += 1
            if cached is not None:
                ctx.net.reply(ps, msg, cached)
            return
    answer = _execute(ctx, handler, contract, msg, ps, now)
    if answer is None:
        return
    if dedup:
        ctx.replies.store(msg, answer)
    ctx.net.reply(ps, msg, answer)


def _execute(
    ctx: AgentContext, handler: Handler, contract: Contract, msg: Message, ps: PortState, now: float
) -> m.Body | None:
    """Run ``handler``; the answer the flag rule gives (None: no answer)."""
    st = ctx.st
    try:
        if contract.motion and st.latched:
            raise Refused(NackCode.LATCHED, 0, "a latch is set; send Resume")
        reply = handler(ctx, msg, ps, now)
    except Refused as r:
        st.counters.refused += 1
        return m.Nack(msg.type, r.code, msg.hops, r.detail) if refusal_answered(msg) else None
    except Exception as exc:  # a handler bug must not kill the tile
        st.counters.handler_errors += 1
        _log.error("handler_failed", tile=st.name, type=msg.type, error=repr(exc))
        return m.Nack(msg.type, NackCode.INTERNAL, msg.hops, 0) if refusal_answered(msg) else None
    if contract.counted:
        st.counters.executed += 1
    kind = success_reply_kind(msg)
    if kind is None:
        return None
    return m.Ack(msg.type, msg.hops) if kind is m.Ack else reply


def on_error(ctx: AgentContext, err: ProtocolError, ps: PortState, now: float) -> None:
    """A frame that failed to decode (already counted by the port's decoder)."""
    if isinstance(err, HeaderError):
        _on_intact_unusable(ctx, err, ps, now)


def _on_intact_unusable(ctx: AgentContext, err: HeaderError, ps: PortState, now: float) -> None:
    """An intact frame we cannot execute (other version, type or schema; bad body).

    The header is trustworthy, so it is routed like any frame: forwarded as its
    own bytes when it is for someone else, flooded once when broadcast, and
    nacked when it is for us (a broadcast is never answered).
    """
    st = ctx.st
    h = err.header
    arrival = st.port_dir[ps.port]
    if h.dst == BROADCAST:
        if st.flood.seen(h.src, h.seq, now):
            return
        decision = route(st.route, h, arrival)
        ctx.net.forward_frame(err.frame + _DELIM, h, decision.forward, arrival)
        return
    if h.dst == LOCAL or h.dst == st.address:
        if not h.flags & Flags.RESPONSE:
            ctx.net.reply_route(ps, h.dst == LOCAL, nack_for_error(err, src=st.address))
        return
    decision = route(st.route, h, arrival)
    if decision.forward:
        ctx.net.forward_frame(err.frame + _DELIM, h, decision.forward, arrival)
    else:
        st.counters.route_drops += 1
