"""Forwarding decisions as pure functions (no clock, no I/O).

Theory of operation
-------------------
A tile receives a frame on an *arrival* port (an array direction N/E/S/W, or
``Port.USB``, or ``None`` for a frame it originated) and asks :func:`route`
what to do. Directions here are **array** directions; the agent maps them to its
physical ports with :func:`firmware_proto.addresses.port_of_direction`.

=================  ===========================================================
dst                decision
=================  ===========================================================
LOCAL              deliver; never forward
BROADCAST          deliver; flood to every up cardinal link except arrival
                   (the caller de-duplicates on (src, seq) *before* routing)
my address         deliver
HOST               root tile: forward on USB; others: unicast toward root
other tile         unicast: dimension order, **X (columns, E/W) first, then Y
                   (rows, N/S)**; if that link is down or is the arrival port,
                   the other productive dimension; if neither, a perpendicular
                   detour, then the reverse; never back out of the arrival
                   port; one-hop look-ahead skips a neighbour that would be a
                   dead end (neighbour link states from LinkState)
=================  ===========================================================

``hops`` counts tile-to-tile links travelled. A frame is forwarded on a cardinal
link only if ``hops < hop_limit`` and is sent with ``hops + 1``
(:func:`outgoing`); the USB hop to the host does not count.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Protocol

from firmware_proto.addresses import (
    BROADCAST,
    HOST,
    LOCAL,
    MAX_COORD,
    Port,
    is_tile_address,
    neighbour_coord,
    opposite,
    tile_coord,
)
from firmware_proto.messages import Message

__all__ = [
    "CARDINAL",
    "DropReason",
    "RouteContext",
    "RouteDecision",
    "next_hop",
    "outgoing",
    "route",
]

CARDINAL: tuple[Port, ...] = (Port.N, Port.E, Port.S, Port.W)


class DropReason(enum.Enum):
    """Why a frame went no further. NO_ROUTE and HOP_LIMIT map to the same Nack codes."""

    NO_ROUTE = "no_route"
    HOP_LIMIT = "hop_limit"
    NOT_ENUMERATED = "not_enumerated"
    BAD_ADDRESS = "bad_address"


class Routable(Protocol):
    """What routing reads from a frame (a Message or a Header)."""

    @property
    def dst(self) -> int: ...
    @property
    def hops(self) -> int: ...
    @property
    def hop_limit(self) -> int: ...


@dataclass(frozen=True, slots=True)
class RouteContext:
    """What a tile knows when it routes.

    ``me``: own address (UNASSIGNED before enumeration). ``links_up``: array
    directions whose link is usable. ``root``: address of the tile the host is
    attached to (learned at enumeration; None before). ``host_attached``: the host
    is on my USB port. ``rows``/``cols``: grid size, 0 = unknown.
    ``neighbour_links``: for each array direction, the array directions whose
    links are up at the neighbour there (from its LinkState messages); optional,
    but without it a frame can dead-end at a cut near the grid's edge.
    """

    me: int
    links_up: frozenset[Port]
    root: int | None = None
    host_attached: bool = False
    rows: int = 0
    cols: int = 0
    neighbour_links: Mapping[Port, frozenset[Port]] | None = None


@dataclass(frozen=True, slots=True)
class RouteDecision:
    """``deliver``: hand to the local application. ``forward``: ports to send on
    (array directions, or USB). ``drop``: why the frame stops here short of its
    destination (None when delivered or forwarded)."""

    deliver: bool
    forward: tuple[Port, ...] = ()
    drop: DropReason | None = None


_DELIVER = RouteDecision(deliver=True)


def route(ctx: RouteContext, frame: Routable, arrival: Port | None) -> RouteDecision:
    """Decide what to do with ``frame`` that arrived on ``arrival``."""
    dst = frame.dst
    if dst == LOCAL or dst == ctx.me:
        return _DELIVER
    if dst == BROADCAST:
        if frame.hops >= frame.hop_limit:
            return RouteDecision(deliver=True, drop=DropReason.HOP_LIMIT)
        ports = tuple(p for p in CARDINAL if p in ctx.links_up and p != arrival)
        return RouteDecision(deliver=True, forward=ports)
    target = _unicast_target(ctx, dst, arrival)
    if isinstance(target, RouteDecision):
        return target
    return _toward(ctx, frame, target, arrival)


def _unicast_target(ctx: RouteContext, dst: int, arrival: Port | None) -> int | RouteDecision:
    """The tile a unicast for ``dst`` heads for (the root, for HOST), or the decision already."""
    if dst == HOST:
        if ctx.host_attached:
            if arrival is Port.USB:
                return RouteDecision(deliver=False, drop=DropReason.NO_ROUTE)
            return RouteDecision(deliver=False, forward=(Port.USB,))
        if ctx.root is None:
            return RouteDecision(deliver=False, drop=DropReason.NOT_ENUMERATED)
        return ctx.root
    if is_tile_address(dst):
        return dst
    return RouteDecision(deliver=False, drop=DropReason.BAD_ADDRESS)


def _toward(ctx: RouteContext, frame: Routable, target: int, arrival: Port | None) -> RouteDecision:
    """Forward ``frame`` one link toward tile ``target``, or say why it cannot go."""
    if not is_tile_address(ctx.me):
        return RouteDecision(deliver=False, drop=DropReason.NOT_ENUMERATED)
    if ctx.rows and ctx.cols:
        row, col = tile_coord(target)
        if row >= ctx.rows or col >= ctx.cols:
            return RouteDecision(deliver=False, drop=DropReason.NO_ROUTE)
    if frame.hops >= frame.hop_limit:
        return RouteDecision(deliver=False, drop=DropReason.HOP_LIMIT)
    port = next_hop(ctx.me, target, ctx.links_up, arrival, ctx.neighbour_links)
    if port is None:
        return RouteDecision(deliver=False, drop=DropReason.NO_ROUTE)
    return RouteDecision(deliver=False, forward=(port,))


def next_hop(
    me: int,
    target: int,
    links_up: frozenset[Port],
    arrival: Port | None,
    neighbour_links: Mapping[Port, frozenset[Port]] | None = None,
) -> Port | None:
    """The array direction to send a unicast frame from tile ``me`` toward ``target``.

    Candidates in order: productive X (E/W), productive Y (N/S), the
    perpendicular detours, then the reverse direction; never ``arrival`` and only
    links that are up. With ``neighbour_links`` (array directions up at the
    neighbour in each direction, from its LinkState) a candidate is skipped when
    the neighbour would be a dead end for this frame (one-hop look-ahead), which
    is what lets a frame get round a cut at the grid's edge without backing out.
    None if no link qualifies (or me == target).
    """
    r0, c0 = tile_coord(me)
    r1, c1 = tile_coord(target)
    if (r0, c0) == (r1, c1):
        return None
    for p in _candidates(r0, c0, r1, c1):
        if p not in links_up or p == arrival:
            continue
        if neighbour_links is not None and p in neighbour_links:
            nr, nc = neighbour_coord(r0, c0, p)
            if (nr, nc) != (r1, c1) and 0 <= nr <= MAX_COORD and 0 <= nc <= MAX_COORD:
                back = opposite(p)
                ahead = neighbour_links[p]
                # Count only forward-going moves: a neighbour whose sole way on is to
                # reverse would send the frame round in a loop.
                onward = _candidates(nr, nc, r1, c1, onward_only=True)
                if not any(q in ahead and q != back for q in onward):
                    continue
        return p
    return None


def _candidates(r0: int, c0: int, r1: int, c1: int, onward_only: bool = False) -> list[Port]:
    x = (Port.E if c1 > c0 else Port.W) if c1 != c0 else None
    y = (Port.S if r1 > r0 else Port.N) if r1 != r0 else None
    out: list[Port] = []
    if x is not None:
        out.append(x)
    if y is not None:
        out.append(y)
    if onward_only:
        if x is None or y is None:
            out += [Port.N, Port.S] if y is None else [Port.E, Port.W]
        return out
    if x is not None and y is not None:
        out += [opposite(x), opposite(y)]
    elif x is not None:
        out += [Port.N, Port.S, opposite(x)]
    elif y is not None:
        out += [Port.E, Port.W, opposite(y)]
    return out


def outgoing(message: Message, port: Port) -> Message:
    """The copy to send on ``port``: hops + 1 on a cardinal link, unchanged on USB."""
    return message if port is Port.USB else message.forwarded()
