"""Simple requests: Ping, GetInfo, Identify, GetState, StreamState and Heartbeat.

Handlers of :data:`tilenet.agent.table.HANDLERS` (``handle(ctx, msg, port, now) -> Reply``).
"""

from __future__ import annotations

import math

import structlog

from firmware_proto import messages as m
from firmware_proto.header import PROTOCOL_VERSION
from firmware_proto.messages import SCHEMA_FINGERPRINT, Message
from tilenet.agent.context import AgentContext, Reply
from tilenet.agent.ports import PortState
from tilenet.agent.reports import start_stream, state_report

__all__ = [
    "handle_get_info",
    "handle_get_state",
    "handle_heartbeat",
    "handle_identify",
    "handle_ping",
    "handle_stream_state",
]

_log = structlog.get_logger("tilenet.agent")


def handle_ping(ctx: AgentContext, msg: Message, ps: PortState, now: float) -> Reply:
    b = msg.body
    assert isinstance(b, m.Ping)
    return m.Pong(b.nonce, msg.hops)


def handle_get_info(ctx: AgentContext, msg: Message, ps: PortState, now: float) -> Reply:
    st = ctx.st
    return m.Info(
        firmware=st.config.firmware,
        protocol_version=PROTOCOL_VERSION,
        schema_fingerprint=SCHEMA_FINGERPRINT,
        unique_id=st.unique_id,
        capabilities=st.config.capabilities,
    )


def handle_identify(ctx: AgentContext, msg: Message, ps: PortState, now: float) -> Reply:
    """Blink the indicator until ``now + seconds`` (0 stops it); any mode, nothing moves."""
    b = msg.body
    assert isinstance(b, m.Identify)
    ctx.st.identify_until = now + b.seconds if b.seconds > 0.0 else -math.inf
    _log.info("identify", tile=ctx.st.name, seconds=b.seconds, t=now)
    return None


def handle_get_state(ctx: AgentContext, msg: Message, ps: PortState, now: float) -> Reply:
    return state_report(ctx, now)


def handle_stream_state(ctx: AgentContext, msg: Message, ps: PortState, now: float) -> Reply:
    b = msg.body
    assert isinstance(b, m.StreamState)
    start_stream(ctx, b.rate, msg.src, now)
    return None


def handle_heartbeat(ctx: AgentContext, msg: Message, ps: PortState, now: float) -> Reply:
    """Keep the watchdog fed (it arms on the first heartbeat; a latch stays set)."""
    ctx.st.watchdog.feed(now)
    return None
