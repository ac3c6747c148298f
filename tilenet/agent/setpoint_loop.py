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
   every link (with ``chatter="change"`` only when the pose changed or the
   keep-alive is due), LinkState when due (:func:`housekeeping`);
5. a due frame of the state stream is sent.

Nothing awaits; time is the loop time passed in (s).

Quiescence (:func:`quiet_until`)
--------------------------------
A tile with nothing to do need not tick. After a tick at ``now`` the tile is
*quiescent* when

a. the setpoint generator is at rest: this tick's setpoint was not moving
   (the trajectory has finished) and no vibration is set, so every later tick
   commands the same θ with zero feed-forward; and
b. the encoders read the same angles as at the previous tick (bit for bit), so
   commanding that θ again changes nothing in the motor controller.

It then sleeps until the earliest deadline a tick would act on — the next
housekeeping (``next_housekeeping``), the heartbeat watchdog's deadline (armed
and not latched), a committed move's start time (``pending.start``), the next frame
of the state stream (``stream.next_due``) — and is ticked again at the first
period boundary at or after it, on its own phase. It wakes earlier, from the
next period boundary on, when a byte arrives on any port, when a link breaks,
or when its encoders read differently (the clock's watch). Every tick it skips
would have commanded the same θ, read the same angles and found nothing due:
the run is the same, bit for bit, except ``counters.ticks`` (ticks executed).
"""

from __future__ import annotations

import numpy as np
import structlog

from tilenet.agent.context import AgentContext
from tilenet.agent.reports import send_state

__all__ = ["housekeeping", "quiet_until", "tick", "watchdog_trip"]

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


def quiet_until(ctx: AgentContext, measured_before: np.ndarray) -> float | None:
    """After a tick: the loop time (s) until which the tile may sleep, or None.

    ``measured_before`` is ``st.measured`` as it was before that tick (the
    previous tick's encoder reading). See the module docstring for the rule.
    """
    st = ctx.st
    gen, sp = st.generator, st.setpoint
    if gen is None or sp is None or sp.moving or gen.vibration is not None:
        return None
    m, p = st.measured, measured_before
    if m is not p and not (m[0] == p[0] and m[1] == p[1] and m[2] == p[2]):
        return None
    until = st.next_housekeeping
    wd = st.watchdog
    deadline = wd.deadline
    if deadline is not None and not wd.latched and deadline < until:
        until = deadline
    pending = st.pending
    if pending is not None and pending.start < until:
        until = pending.start
    due = st.stream.next_due
    if due is not None and due < until:
        until = due
    return until


def housekeeping(ctx: AgentContext, now: float) -> None:
    """Link liveness, NeighbourPose (every time, or — ``chatter="change"`` — when the
    pose changed or ``keepalive_period`` passed), and LinkState when due."""
    st = ctx.st
    cfg = st.config
    st.next_housekeeping = now + cfg.neighbour_period
    ctx.net.refresh_links(now)
    if cfg.chatter == "periodic":
        ctx.motion.announce(now)
    elif (
        now - st.announced_at >= cfg.keepalive_period
        or (ctx.motion.current_pose_now(now), st.target_pose, st.address) != st.announce_key
    ):
        ctx.motion.announce(now)  # the pose changed, or the keep-alive is due
        st.announced_at = now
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
