"""The setpoint loop: what a tile does every setpoint period (the firmware's timer ISR).

:func:`tick` runs every ``1/SETPOINT_RATE`` s on absolute deadlines
``t0 + k·period`` (the agent's :class:`~tilenet.agent.ticker.DeadlineTimer`, or
a simulator's shared :class:`~tilenet.agent.ticker.SharedTicker`). In order:

1. a committed move whose start time has come starts (Motion service);
2. the setpoint generator emits the period's setpoint (θ never outside the
   limits) and the motor driver is commanded; the encoders are read back;
3. the heartbeat watchdog is checked: a trip holds the measured angles and
   latches (:func:`watchdog_trip`);
4. every ``neighbour_period``, housekeeping: link liveness, NeighbourPose on
   every link, LinkState when due (:func:`housekeeping`);
5. a due frame of the state stream is sent.

Nothing awaits; time is the loop time passed in (s).
"""

from __future__ import annotations

import structlog

from tilenet.agent.context import AgentContext
from tilenet.agent.reports import send_state

__all__ = ["housekeeping", "tick", "watchdog_trip"]

_log = structlog.get_logger("tilenet.agent")


def tick(ctx: AgentContext, now: float) -> None:
    """One setpoint period at loop time ``now`` (s)."""
    st = ctx.st
    gen = st.generator
    assert gen is not None
    pending = st.pending
    if pending is not None and now >= pending.start:
        st.pending = None
        ctx.motion.start_committed(pending, now)
    sp = gen.tick(now)
    st.setpoint = sp
    driver = ctx.motion.driver
    driver.command(sp.theta, sp.velocity_ff, now)
    st.measured = driver.read_angles(now)
    st.counters.ticks += 1
    wd = st.watchdog
    deadline = wd.deadline
    if deadline is not None and now >= deadline and wd.check(now):
        watchdog_trip(ctx, now)
    if now >= st.next_housekeeping:
        housekeeping(ctx, now)
    stream = st.stream
    due = stream.next_due
    if due is not None and now >= due and stream.due(now):
        send_state(ctx, st.stream_dst, now)


def housekeeping(ctx: AgentContext, now: float) -> None:
    """Link liveness, the periodic NeighbourPose, and LinkState when due."""
    st = ctx.st
    st.next_housekeeping = now + st.config.neighbour_period
    ctx.net.refresh_links(now)
    ctx.motion.announce(now)
    if now >= st.next_link_state:
        ctx.net.send_link_state(now)


def watchdog_trip(ctx: AgentContext, now: float) -> None:
    """Heartbeats stopped: hold the measured angles (unless already stopping) and latch."""
    st = ctx.st
    _log.warning("watchdog_tripped", tile=st.name, address=st.address, t=now)
    gen = st.generator
    if gen is None or not gen.estopped:
        ctx.motion.hold_here(now)
    st.safe_hold = True
