"""What a request handler is given: the tile's state and its services.

A handler is a plain function ``handle(ctx, msg, port, now) -> Reply``:

* ``ctx`` — an :class:`AgentContext`: the :class:`~tilenet.agent.state.AgentState`
  (``ctx.st``), port I/O (``ctx.net``, :class:`~tilenet.agent.network.Network`), the
  Motion service (``ctx.motion``), the persistent store and ``retime`` (the
  agent's hook to move its setpoint clock after SETPOINT_RATE changed);
* ``msg`` — the decoded request, addressed to this tile, LOCAL or BROADCAST;
* ``port`` — the :class:`~tilenet.agent.ports.PortState` it arrived on;
* ``now`` — loop time, s.

It returns its typed reply body (Pong, PoseTaken, ...), or None when the
request is answered with an Ack (or not at all: the contract and the frame's
flags decide, in the receive path), and raises
:class:`~tilenet.agent.errors.Refused` to refuse. The table of handlers is
:data:`tilenet.agent.table.HANDLERS`, keyed by message class. A test can build
an AgentContext and call one handler with no event loop.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

from firmware_proto import messages as m
from firmware_proto.messages import Message
from tilenet.agent.motion import Motion
from tilenet.agent.network import Network
from tilenet.agent.persistence import TileStore
from tilenet.agent.ports import PortState
from tilenet.agent.reply_cache import ReplyCache
from tilenet.agent.state import AgentState

__all__ = ["AgentContext", "Handler", "Reply"]

#: What a handler returns: its typed reply body, or None (Ack or no answer).
Reply = m.Body | None

#: ``handle(ctx, msg, port, now) -> Reply`` (see the module docstring).
Handler = Callable[["AgentContext", Message, PortState, float], Reply]


def _no_retime() -> None:
    return None


@dataclass(slots=True, eq=False)
class AgentContext:
    """One tile's state and services, as its handlers and receive path see them."""

    st: AgentState
    net: Network
    motion: Motion
    store: TileStore
    #: Message class → handler (the request table, possibly wrapped by a fault).
    handlers: Mapping[type[m.Body], Handler]
    #: Command de-duplication cache.
    replies: ReplyCache
    #: Called after the setpoint period changed (the agent moves its clock).
    retime: Callable[[], None] = _no_retime
