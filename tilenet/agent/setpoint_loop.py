"""The setpoint loop: what a tile does every setpoint period (the firmware's timer ISR).

:func:`tick` runs every ``1/SETPOINT_RATE`` s on absolute deadlines
``t0 + k·period`` (the agent's :class:`~tilenet.agent.ticker.DeadlineTimer`, or
a simulator's shared :class:`~tilenet.agent.ticker.SharedTicker`). In order:

1. a committed move whose start time has come starts (Motion service);
2. the setpoint generator emits the period's setpoint (θ never outside the
   limits) and the motor driver is commanded; the encoders are read back and
   checked (:mod:`tilenet.agent.motor_faults`): an encoder fault or a stall
   holds the last valid reading and latches (:func:`motor_fault_trip`). While
   an encoder fault is latched the readings are not trusted: ``st.measured``
   keeps the last valid one;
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

import math

import numpy as np
import structlog

from firmware_proto.enums import Fault
from tilenet.agent.context import AgentContext
from tilenet.agent.reports import send_state

__all__ = ["housekeeping", "motor_fault_trip", "quiet_until", "tick", "watchdog_trip"]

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
    reading = driver.read_angles(now)
    watch = st.motor
    if not watch.fault:
        th = sp.theta.tolist()
        r0, r1, r2 = reading.tolist()
        fault = watch.check((th[0], th[1], th[2]), (r0, r1, r2), now, lambda: driver.energised)
        if fault:
            motor_fault_trip(ctx, fault, now)
        else:
            st.measured = reading
    elif not watch.fault & Fault.ENCODER and math.isfinite(float(reading.sum())):
        st.measured = reading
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


def motor_fault_trip(ctx: AgentContext, fault: Fault, now: float) -> None:
    """An encoder fault or a stall latched: hold the last valid reading (unless
    already stopping after an e-stop), discard staged and pending moves."""
    st = ctx.st
    joint = st.motor.joint
    _log.warning("motor_fault", tile=st.name, fault=fault.name, joint=joint, t=now)
    gen = st.generator
    st.staged = None
    if gen is None or not gen.estopped:
        ctx.motion.hold_here(now)
    st.safe_hold = True


def watchdog_trip(ctx: AgentContext, now: float) -> None:
    """Heartbeats stopped: hold the measured angles (unless already stopping) and latch."""
    st = ctx.st
    _log.warning("watchdog_tripped", tile=st.name, address=st.address, t=now)
    gen = st.generator
    if gen is None or not gen.estopped:
        ctx.motion.hold_here(now)
    st.safe_hold = True
