"""What a tile reports about itself: StateReport, NeighbourReport and the state stream.

Built from :class:`~tilenet.agent.state.AgentState` by the query handlers
(GetState, GetNeighbours), the enumeration handlers (an unsolicited
NeighbourReport after taking an identity) and the setpoint loop (a due frame of
the state stream). Poses array-frame (δ rad, φ rad, r mm), joint angles rad.
"""

from __future__ import annotations

import math

import numpy as np

from firmware_proto import messages as m
from firmware_proto.addresses import HOST, Port
from firmware_proto.budget import UNKNOWN_ARRAY_TILES
from firmware_proto.enums import ConfigKey, Fault
from firmware_proto.messages import Message
from tilenet.agent.context import AgentContext
from tilenet.agent.ports import CARDINAL
from tilenet.agent.streaming import stream_rate_cap

__all__ = [
    "neighbour_report",
    "report_neighbours",
    "send_state",
    "start_stream",
    "state_report",
]

_U32 = 0xFFFFFFFF


def _faults(ctx: AgentContext) -> Fault:
    st = ctx.st
    gen = st.generator
    faults = Fault.NONE
    if st.watchdog.latched:
        faults |= Fault.WATCHDOG_LATCHED
    if gen is not None and gen.estopped:
        faults |= Fault.ESTOP_LATCHED
    if not st.calibrated:
        faults |= Fault.NOT_CALIBRATED
    if not st.enumerated:
        faults |= Fault.NOT_ENUMERATED
    if st.saturated:
        faults |= Fault.SATURATED
    faults |= st.motor.fault
    return faults


def state_report(ctx: AgentContext, now: float) -> m.StateReport:
    """The tile's StateReport at ``now``."""
    st = ctx.st
    gen = st.generator
    assert gen is not None
    target = np.clip(gen.target, -math.pi, math.pi)
    measured = np.clip(st.measured, -math.pi, math.pi)
    return m.StateReport(
        *ctx.motion.current_pose_now(now),
        joint_target=(float(target[0]), float(target[1]), float(target[2])),
        joint_measured=(float(measured[0]), float(measured[1]), float(measured[2])),
        moving=st.moving,
        mode=st.mode,
        faults=int(_faults(ctx)),
        decode_errors=tuple(min(n, _U32) for n in st.decode_error_counts()),
        route_drops=min(st.counters.route_drops, _U32),
        executed=min(st.counters.executed, _U32),
    )


def neighbour_report(ctx: AgentContext, now: float) -> m.NeighbourReport:
    """The tile's NeighbourReport (per physical port) at ``now``."""
    ports, net = ctx.st.ports, ctx.net
    return m.NeighbourReport(
        yaw=ctx.st.yaw_turns,
        link_up=tuple(net.port_up(p, now) for p in CARDINAL),
        neighbour=tuple(ports[p].neighbour for p in CARDINAL),
        neighbour_port=tuple(ports[p].neighbour_port for p in CARDINAL),
        miswired=tuple(ports[p].miswired for p in CARDINAL),
    )


def _to_host_or_dst(ctx: AgentContext, body: m.Body, dst: int) -> None:
    st = ctx.st
    msg = Message(body, seq=st.next_seq(), src=st.address, dst=dst)
    if dst == HOST and st.host_attached:
        ctx.net.send_on(Port.USB, msg)
    else:
        ctx.net.originate(msg)


def send_state(ctx: AgentContext, dst: int, now: float) -> None:
    """An unsolicited StateReport to ``dst`` (a stream frame)."""
    _to_host_or_dst(ctx, state_report(ctx, now), dst)


def report_neighbours(ctx: AgentContext, now: float) -> None:
    """An unsolicited NeighbourReport to the host (after taking an identity)."""
    _to_host_or_dst(ctx, neighbour_report(ctx, now), HOST)


def start_stream(ctx: AgentContext, rate: float, dst: int, now: float) -> float:
    """(Re)start the state stream to ``dst`` at ``rate`` Hz, capped by the link
    budget shared by the array; returns the granted rate (0: stopped)."""
    st = ctx.st
    n_tiles = st.grid_rows * st.grid_cols or UNKNOWN_ARRAY_TILES  # §1.3: unknown → 1024
    cap = stream_rate_cap(n_tiles, st.variables[ConfigKey.LINK_BAUD], st.config.stream_share)
    st.stream_dst = dst
    granted = st.stream.start(rate, cap, now)
    st.variables[ConfigKey.STREAM_RATE] = granted
    return granted
