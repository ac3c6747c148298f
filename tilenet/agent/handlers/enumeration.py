"""Enumeration requests: Enumerate, Assign and GetNeighbours, and the identity they give.

Enumerate (from the host, usually on USB) makes the receiver the root at the
given coordinate; it then sends Assign on every connected link, and each tile
assigned a coordinate passes Assign on (docs/protocol.md §7.4). Handlers of
:data:`tilenet.agent.table.HANDLERS` (``handle(ctx, msg, port, now) -> Reply``).
"""

from __future__ import annotations

from firmware_proto import messages as m
from firmware_proto.addresses import (
    LOCAL,
    MAX_COORD,
    Port,
    direction_of_port,
    is_tile_address,
    neighbour_coord,
    tile_address,
    tile_coord,
    yaw_from_link,
)
from firmware_proto.enums import NackCode
from firmware_proto.messages import Message
from tilenet.agent.context import AgentContext, Reply
from tilenet.agent.errors import Refused
from tilenet.agent.ports import CARDINAL, PortState
from tilenet.agent.reports import neighbour_report, report_neighbours

__all__ = ["handle_assign", "handle_enumerate", "handle_get_neighbours", "send_assign_on"]


def take_identity(
    ctx: AgentContext,
    address: int,
    yaw: int,
    root: int,
    epoch: int,
    grid: tuple[int, int],
    now: float,
) -> None:
    """Become ``address`` with mounting ``yaw`` under (``root``, ``epoch``) in a
    ``grid`` = (rows, cols) array (0 = unknown)."""
    st = ctx.st
    st.address = address
    st.set_yaw(yaw)
    st.root = root
    st.epoch = epoch
    rows, cols = grid
    st.grid_rows = rows
    st.grid_cols = cols
    st.neighbours.entries.clear()  # filed under directions that depended on the yaw
    st.neighbour_links.clear()
    st.links_up = frozenset()
    ctx.net.refresh_links(now)
    ctx.net.rebuild_route()
    ctx.net.send_link_state(now)


def send_assign_on(ctx: AgentContext, port: Port, depth: int = 1) -> None:
    """Assign the tile on physical ``port`` its coordinate (it is one hop away)."""
    st = ctx.st
    assert st.root is not None
    body = m.Assign(
        direction=direction_of_port(port, st.yaw_turns),
        sender_port=int(port),
        root=st.root,
        rows=st.grid_rows,
        cols=st.grid_cols,
        depth=min(depth, 255),
        epoch=st.epoch or 0,
    )
    ctx.net.send_on(port, Message(body, seq=st.next_seq(), src=st.address, dst=LOCAL, hop_limit=1))


def _send_assigns(ctx: AgentContext, exclude: Port | None, depth: int) -> None:
    for p in CARDINAL:
        if p is not exclude and ctx.st.ports[p].link is not None:
            send_assign_on(ctx, p, depth)


def _clear_miswired(ctx: AgentContext) -> None:
    for p in CARDINAL:
        ctx.st.ports[p].miswired = False


def handle_enumerate(ctx: AgentContext, msg: Message, ps: PortState, now: float) -> Reply:
    b = msg.body
    assert isinstance(b, m.Enumerate)
    if (b.rows and b.row >= b.rows) or (b.cols and b.col >= b.cols):
        raise Refused(NackCode.BAD_VALUE, 0, f"root ({b.row}, {b.col}) outside {b.rows}×{b.cols}")
    address = tile_address(b.row, b.col)
    ctx.st.host_attached = ps.port is Port.USB
    _clear_miswired(ctx)
    take_identity(ctx, address, b.yaw, address, b.epoch, (b.rows, b.cols), now)
    _send_assigns(ctx, None, 1)
    report_neighbours(ctx, now)
    return None


def handle_assign(ctx: AgentContext, msg: Message, ps: PortState, now: float) -> Reply:
    b = msg.body
    assert isinstance(b, m.Assign)
    st = ctx.st
    if ps.port is Port.USB or b.direction is Port.USB or not is_tile_address(msg.src):
        raise Refused(NackCode.BAD_VALUE, 0, "Assign must come from a tile over a cardinal link")
    row, col = neighbour_coord(*tile_coord(msg.src), b.direction)
    yaw = yaw_from_link(b.direction, ps.port)
    ps.neighbour = msg.src
    ps.neighbour_port = b.sender_port
    if not (0 <= row <= MAX_COORD and 0 <= col <= MAX_COORD):
        ps.miswired = True
        raise Refused(NackCode.BAD_VALUE, 0, f"assigned coordinate ({row}, {col}) off the grid")
    address = tile_address(row, col)
    if not st.enumerated or (b.root, b.epoch) != (st.root, st.epoch):
        # First assignment, or another enumeration (root or epoch differs, §7.4.4):
        # drop the old identity, take this one and report again.
        _clear_miswired(ctx)
        st.host_attached = False
        take_identity(ctx, address, yaw, b.root, b.epoch, (b.rows, b.cols), now)
        _send_assigns(ctx, ps.port, b.depth + 1)
        report_neighbours(ctx, now)
    elif (address, yaw) != (st.address, st.yaw_turns):
        ps.miswired = True
    return None


def handle_get_neighbours(ctx: AgentContext, msg: Message, ps: PortState, now: float) -> Reply:
    return neighbour_report(ctx, now)
