"""Test-only requests: LinkDisable and InjectMotorFault (each needs its capability).

Handlers of :data:`tilenet.agent.table.HANDLERS` (``handle(ctx, msg, port, now) -> Reply``).
"""

from __future__ import annotations

from firmware_proto import messages as m
from firmware_proto.addresses import Port
from firmware_proto.enums import Capability, NackCode
from firmware_proto.messages import Message
from tilenet.agent.context import AgentContext, Reply
from tilenet.agent.errors import Refused
from tilenet.agent.motor_faults import FaultInjectable
from tilenet.agent.ports import PortState

__all__ = ["handle_inject_motor_fault", "handle_link_disable"]


def handle_link_disable(ctx: AgentContext, msg: Message, ps: PortState, now: float) -> Reply:
    """Behave as if the cable on ``port`` were cut (or reconnect it)."""
    b = msg.body
    assert isinstance(b, m.LinkDisable)
    st = ctx.st
    if not st.config.capabilities & Capability.LINK_DISABLE:
        raise Refused(NackCode.NOT_CAPABLE, int(Capability.LINK_DISABLE), "no LINK_DISABLE")
    target = st.ports[Port(b.port)]
    target.disabled = b.disabled
    if b.disabled:
        target.tx_queue.clear()
        st.neighbours.forget(st.port_dir[target.port])
    ctx.net.refresh_links(now)
    return None


def handle_inject_motor_fault(ctx: AgentContext, msg: Message, ps: PortState, now: float) -> Reply:
    """Inject (or clear) a motor fault in one leg: needs FAULT_INJECTION and motors
    that can do it (:class:`~tilenet.agent.motor_faults.FaultInjectable`)."""
    b = msg.body
    assert isinstance(b, m.InjectMotorFault)
    driver = ctx.motion.driver
    capable = ctx.st.config.capabilities & Capability.FAULT_INJECTION
    if not capable or not isinstance(driver, FaultInjectable):
        raise Refused(NackCode.NOT_CAPABLE, int(Capability.FAULT_INJECTION), "no FAULT_INJECTION")
    driver.inject_motor_fault(b.joint, b.kind)
    return None
