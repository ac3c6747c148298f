"""More deliberate misbehaviours (issue 9's new conformance cases), wrapping as
:mod:`tilenet.agent.faults` does — a handler, the port decoder or port I/O —
never a branch in the core. :class:`tilenet.agent.faults.AgentFaults` selects them:

==========================  ==========================================================
flag                        what is wrapped, and the rule it breaks
==========================  ==========================================================
``ignore_hold``             the Hold handler acks and does nothing (no safe hold)
``ignore_vibrate``          the Vibrate handler acks and does nothing
``unchecked_config``        SetConfig outside a key's range answers ConfigValue (the
                            value in force, unchanged) instead of Nack BAD_VALUE
``forget_calibration``      SetCalibration acks without storing
``silent_bad_body``         the port decoder drops ``bad_body`` frames: no Nack
``silent_route_drops``      port I/O swallows NO_ROUTE / HOP_LIMIT Nacks (still counted)
``forget_neighbour_poses``  the NeighbourPose handler, then its pose is forgotten: the
                            strain check never sees a neighbour
``ignore_link_state``       the LinkState handler does nothing: routing has no look-ahead
==========================  ==========================================================
"""

from __future__ import annotations

from firmware_proto import messages as m
from firmware_proto.codec import Decoder
from firmware_proto.enums import CONFIG_SPECS, NackCode
from firmware_proto.errors import BadBody, ProtocolError
from firmware_proto.messages import Message
from tilenet.agent.context import AgentContext, Handler, Reply
from tilenet.agent.network import Network
from tilenet.agent.ports import PortState

__all__ = [
    "BadBodyBlindDecoder",
    "SilentDropNetwork",
    "acking_only",
    "forgetting_poses",
    "unchecked_config",
]

_FORWARDER_CODES = (NackCode.NO_ROUTE, NackCode.HOP_LIMIT)


def acking_only(handler: Handler) -> Handler:
    """ignore_hold / ignore_vibrate / forget_calibration: executed as a no-op (Ack)."""

    def handle(ctx: AgentContext, msg: Message, ps: PortState, now: float) -> Reply:
        return None

    handle.__doc__ = f"{handler.__name__}, broken: does nothing"
    return handle


def forgetting_poses(handler: Handler) -> Handler:
    """forget_neighbour_poses: NeighbourPose handled (addresses, Assign), pose dropped."""

    def handle(ctx: AgentContext, msg: Message, ps: PortState, now: float) -> Reply:
        reply = handler(ctx, msg, ps, now)
        ctx.st.neighbours.entries.pop(ctx.st.port_dir[ps.port], None)
        return reply

    return handle


def unchecked_config(handler: Handler) -> Handler:
    """unchecked_config: an out-of-range SetConfig answered as if accepted (value unchanged)."""

    def handle(ctx: AgentContext, msg: Message, ps: PortState, now: float) -> Reply:
        b = msg.body
        assert isinstance(b, m.SetConfig)
        spec = CONFIG_SPECS[b.key]
        if not spec.lo <= b.value <= spec.hi:
            return m.ConfigValue(b.key, ctx.st.variables[b.key])
        return handler(ctx, msg, ps, now)

    return handle


class BadBodyBlindDecoder(Decoder):
    """silent_bad_body: a port decoder that drops frames whose body does not decode."""

    __slots__ = ()

    def feed(self, data: bytes | bytearray | memoryview) -> list[Message | ProtocolError]:
        return [item for item in super().feed(data) if not isinstance(item, BadBody)]


class SilentDropNetwork(Network):
    """silent_route_drops: a forwarder's NO_ROUTE / HOP_LIMIT Nack is never sent."""

    __slots__ = ()

    def reply_route(self, ps: PortState, link_local: bool, reply: Message) -> None:
        body = reply.body
        if isinstance(body, m.Nack) and body.code in _FORWARDER_CODES:
            return
        super().reply_route(ps, link_local, reply)
