"""Link-local neighbour state: NeighbourPose and LinkState (periodic, never answered).

Handlers of :data:`tilenet.agent.table.HANDLERS` (``handle(ctx, msg, port, now) -> Reply``).
Both file what they hear under the **array direction** of the arrival port, so
the tables do not depend on how either tile is mounted.
"""

from __future__ import annotations

from firmware_proto import messages as m
from firmware_proto.addresses import UNASSIGNED, Port, is_tile_address
from firmware_proto.messages import Message
from tilenet.agent.context import AgentContext, Reply
from tilenet.agent.handlers.enumeration import send_assign_on
from tilenet.agent.ports import CARDINAL, PortState

__all__ = ["handle_link_state", "handle_neighbour_pose"]


def handle_neighbour_pose(ctx: AgentContext, msg: Message, ps: PortState, now: float) -> Reply:
    b = msg.body
    assert isinstance(b, m.NeighbourPose)
    if ps.port is Port.USB:
        return None
    st = ctx.st
    ps.neighbour = msg.src
    st.neighbours.update(
        st.port_dir[ps.port],
        msg.src,
        (b.delta, b.phi, b.r),
        (b.target_delta, b.target_phi, b.target_r),
        now,
    )
    if msg.src == UNASSIGNED and st.enumerated and st.root is not None:
        # A restarted or late neighbour: enumerate it from here.
        send_assign_on(ctx, ps.port)
    return None


def handle_link_state(ctx: AgentContext, msg: Message, ps: PortState, now: float) -> Reply:
    b = msg.body
    assert isinstance(b, m.LinkState)
    st = ctx.st
    if ps.port is Port.USB or not is_tile_address(msg.src) or not st.enumerated:
        return None  # an unassigned sender's "array directions" mean nothing yet
    direction = st.port_dir[ps.port]
    links = frozenset(d for d, up in zip(CARDINAL, b.up, strict=True) if up)
    if st.neighbour_links.get(direction) != links:
        st.neighbour_links[direction] = links
        ctx.net.rebuild_route()
    return None
