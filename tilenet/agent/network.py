"""Port I/O of one tile: what leaves on which port, and the link state routing needs.

Everything a tile sends goes through :class:`Network`:

* :meth:`Network.send_on` — one message on one physical port (hops + 1 on a
  cardinal link: the receiver counts the link it came over);
* :meth:`Network.send_on_links` — one encoded frame on every connected cardinal
  port (link-local chatter: NeighbourPose, LinkState, Assign);
* :meth:`Network.originate` — a frame this tile created, by the routing rules;
* **forwarding, one path**: :meth:`Network.forward` (a decoded frame) and
  :meth:`Network.forward_frame` (an intact frame this tile cannot decode: another
  version, type or schema) both hand :meth:`Network._fan_out` the frame's two
  wire forms — as it leaves on USB (hops as received) and as it leaves on a
  cardinal link (hops + 1) — each built at most once, however many ports it
  leaves on. A decoded frame is encoded; an undecodable one keeps its own bytes
  and only its hops byte changes (:func:`firmware_proto.codec.with_hops`, CRC
  recomputed);
* :meth:`Network.reply` / :meth:`Network.reply_route` — answers, back out of the
  arrival port when the request was link-local or came from the host on USB,
  otherwise by routing.

Link state (docs/protocol.md §9.4): a port is up when something intact was heard
on it within ``link_timeout`` (:meth:`PortState.is_up`); :meth:`Network.refresh_links`
recomputes the up set (array directions), rebuilds the route context and tells
the neighbours (LinkState) when it changed.

Nothing here awaits: frames go into the ports' transmit queues, drained by the
writer tasks the agent owns (the firmware's TX ring buffers).
"""

from __future__ import annotations

import structlog

from firmware_proto import messages as m
from firmware_proto.addresses import HOST, LOCAL, Port
from firmware_proto.codec import encode, with_hops
from firmware_proto.errors import FrameTooLong, ProtocolError
from firmware_proto.header import Header
from firmware_proto.messages import Message
from firmware_proto.routing import RouteContext, route
from tilenet.agent.ports import CARDINAL, PortState
from tilenet.agent.state import AgentState

__all__ = ["Network"]

_log = structlog.get_logger("tilenet.agent")


class _Encoded:
    """A decoded frame's wire forms: encoded on demand."""

    __slots__ = ("msg",)

    def __init__(self, msg: Message) -> None:
        self.msg = msg

    def usb(self) -> bytes:
        return encode(self.msg)

    def cardinal(self) -> bytes:
        return encode(self.msg.forwarded())


class _Raw:
    """An undecodable frame's wire forms: its own bytes, hops + 1 on a cardinal link."""

    __slots__ = ("frame", "hops")

    def __init__(self, frame: bytes, hops: int) -> None:
        self.frame = frame
        self.hops = hops

    def usb(self) -> bytes:
        return self.frame

    def cardinal(self) -> bytes:
        return with_hops(self.frame, min(self.hops + 1, 0xFF))


class Network:
    """Port I/O and link state of one tile (see the module docstring)."""

    __slots__ = ("st",)

    def __init__(self, st: AgentState) -> None:
        self.st = st

    # ------------------------------------------------------------------ sending

    def send_on(self, port: Port, msg: Message) -> bool:
        """Encode and queue ``msg`` on physical ``port`` (hops + 1 on cardinal links)."""
        ps = self.st.ports[port]
        if ps.link is None:
            return False
        try:
            frame = encode(msg if port is Port.USB else msg.forwarded())
        except FrameTooLong as exc:
            _log.error("frame_too_long", tile=self.st.name, type=msg.type, error=str(exc))
            return False
        return ps.send(frame)

    def send_on_links(self, frame: bytes) -> None:
        """Queue one encoded frame on every connected cardinal port."""
        ports = self.st.ports
        for p in CARDINAL:
            ps = ports[p]
            if ps.link is not None:
                ps.send(frame)

    def originate(self, msg: Message) -> None:
        """Send a frame this tile created (a reply or a report) by the routing rules."""
        decision = route(self.st.route, msg, None)
        if decision.deliver:
            return  # addressed to ourselves: nothing to send
        if not decision.forward:
            self.st.counters.route_drops += 1
            return
        self.forward(msg, decision.forward, None)

    # ------------------------------------------------------------------ forwarding

    def forward(self, msg: Message, directions: tuple[Port, ...], arrival: Port | None) -> None:
        """Send decoded ``msg`` toward each array direction (or USB).

        ``arrival`` is the array direction it came from (None: originated here);
        routing never lists it, and the core never uses it (a fault wrapper does).
        """
        self._fan_out(directions, _Encoded(msg))

    def forward_frame(
        self, frame: bytes, header: Header, directions: tuple[Port, ...], arrival: Port | None
    ) -> None:
        """Send an intact frame this tile cannot decode (``frame`` with its 0x00)
        toward each direction: its own bytes, only hops changed (as MAVLink does)."""
        self._fan_out(directions, _Raw(frame, header.hops))

    def _fan_out(self, directions: tuple[Port, ...], copies: _Encoded | _Raw) -> None:
        st = self.st
        ports, dir_port = st.ports, st.dir_port
        usb: bytes | None = None
        cardinal: bytes | None = None
        try:
            for d in directions:
                if d is Port.USB:
                    if usb is None:
                        usb = copies.usb()
                    ports[Port.USB].send(usb)
                else:
                    if cardinal is None:
                        cardinal = copies.cardinal()
                    ports[dir_port[d]].send(cardinal)
        except (FrameTooLong, ProtocolError):
            st.counters.route_drops += 1
            return
        st.counters.forwarded += 1

    # ------------------------------------------------------------------ replies

    def reply(self, ps: PortState, request: Message, body: m.Body) -> None:
        """Answer ``request`` (received on ``ps``) with ``body``."""
        self.reply_route(ps, request.dst == LOCAL, request.reply(body, src=self.st.address))

    def reply_route(self, ps: PortState, link_local: bool, reply: Message) -> None:
        """Send a reply: back out of the arrival port for link-local requests and
        for the host talking to us directly on USB; otherwise by routing."""
        if link_local or (ps.port is Port.USB and reply.dst == HOST):
            self.send_on(ps.port, reply)
            return
        decision = route(self.st.route, reply, None)
        if decision.forward:
            self.forward(reply, decision.forward, None)
        elif not decision.deliver:
            # Unroutable (e.g. not enumerated): the arrival port is the only way back.
            self.send_on(ps.port, reply)

    # ------------------------------------------------------------------ link state

    def port_up(self, port: Port, now: float) -> bool:
        """Whether physical ``port`` is usable at ``now``."""
        ps = self.st.ports[port]
        if port is Port.USB:
            return ps.link is not None and not ps.broken
        return ps.is_up(now, self.st.config.link_timeout)

    def refresh_links(self, now: float) -> None:
        """Recompute the up links; on a change rebuild the route and send LinkState."""
        st = self.st
        timeout = st.config.link_timeout
        ports, port_dir = st.ports, st.port_dir
        up = frozenset(port_dir[p] for p in CARDINAL if ports[p].is_up(now, timeout))
        if up != st.links_up:
            st.links_up = up
            self.rebuild_route()
            self.send_link_state(now)

    def rebuild_route(self) -> None:
        """The route context from the identity and link state in force."""
        st = self.st
        st.route = RouteContext(
            me=st.address,
            links_up=st.links_up,
            root=st.root,
            host_attached=st.host_attached,
            rows=st.grid_rows,
            cols=st.grid_cols,
            neighbour_links=st.neighbour_links,
        )

    def send_link_state(self, now: float) -> None:
        """LinkState (my up links by array direction) on every connected cardinal port.

        Sent once enumerated, on every change and every ``linkstate_period``
        (docs/protocol.md §9.4); neighbours use it for the one-hop look-ahead.
        """
        st = self.st
        if not st.enumerated:
            return
        st.next_link_state = now + st.config.linkstate_period
        up = st.links_up
        msg = Message(
            m.LinkState(tuple(d in up for d in CARDINAL)),
            seq=st.next_seq(),
            src=st.address,
            dst=LOCAL,
            hop_limit=0,
        )
        self.send_on_links(encode(msg.forwarded()))
