"""Motion requests: SetPose, SetJointAngles, Hold, Vibrate, StagePose/Commit, Stop,
EmergencyStop and Resume — thin handlers over the Motion service.

Handlers of :data:`tilenet.agent.table.HANDLERS` (``handle(ctx, msg, port, now) -> Reply``).
The receive path refuses the motion types (contract ``motion``) with LATCHED
while a latch is set, before these run.
"""

from __future__ import annotations

import numpy as np

from firmware_proto import messages as m
from firmware_proto.enums import ConfigKey, NackCode
from firmware_proto.messages import Message
from firmware_proto.timing import commit_start_offset_us
from tilenet.agent.context import AgentContext, Reply
from tilenet.agent.errors import Refused
from tilenet.agent.ports import PortState
from tilenet.agent.staging import PendingStart, Staged
from tilenet.setpoints import Mode, SetpointError

__all__ = [
    "handle_commit",
    "handle_emergency_stop",
    "handle_hold",
    "handle_resume",
    "handle_set_joint_angles",
    "handle_set_pose",
    "handle_stage_pose",
    "handle_stop",
    "handle_vibrate",
]


def _require_enumerated(ctx: AgentContext) -> None:
    if not ctx.st.enumerated:
        # Poses are array-frame: without the mounting yaw δ cannot be converted.
        raise Refused(NackCode.NOT_ENUMERATED, 0, "enumerate first (yaw unknown)")


def handle_set_pose(ctx: AgentContext, msg: Message, ps: PortState, now: float) -> Reply:
    b = msg.body
    assert isinstance(b, m.SetPose)
    _require_enumerated(ctx)
    motion = ctx.motion
    theta, pose, saturated = motion.solve_pose(b.delta, b.phi, b.r, b.saturate)
    motion.check_strain(pose, now)
    motion.start_move(theta, pose, now, saturated)
    return m.PoseTaken(*pose, saturated=saturated, request_hops=msg.hops)


def handle_set_joint_angles(ctx: AgentContext, msg: Message, ps: PortState, now: float) -> Reply:
    b = msg.body
    assert isinstance(b, m.SetJointAngles)
    theta = np.asarray(b.theta, dtype=np.float64)
    lo, hi = ctx.st.tile.theta_min, ctx.st.tile.theta_max
    bad = [i for i in range(3) if not lo <= theta[i] <= hi]
    if bad:
        raise Refused(
            NackCode.JOINT_LIMIT,
            bad[0] + 1,
            f"θ{bad[0] + 1} = {theta[bad[0]]} outside [{lo}, {hi}]",
        )
    motion = ctx.motion
    pose = motion.pose_from_theta(theta)
    motion.check_strain(pose, now)
    motion.start_move(theta, pose, now, False)
    return None


def handle_hold(ctx: AgentContext, msg: Message, ps: PortState, now: float) -> Reply:
    st = ctx.st
    gen = st.generator
    if gen is not None and gen.estopped:
        return None  # already holding after the stop ramp; the latch stays
    ctx.motion.hold_here(now)
    st.safe_hold = True
    ctx.motion.announce(now)
    return None


def handle_vibrate(ctx: AgentContext, msg: Message, ps: PortState, now: float) -> Reply:
    b = msg.body
    assert isinstance(b, m.Vibrate)
    gen = ctx.st.generator
    assert gen is not None
    if b.amplitude == 0.0:
        if gen.mode is Mode.VIBRATE:
            gen.hold(now)
        return None
    try:
        gen.vibrate(now, b.amplitude, b.frequency)
    except SetpointError as exc:
        raise Refused(NackCode.BAD_VALUE, 0, str(exc)) from None
    ctx.st.safe_hold = False
    return None


def handle_stage_pose(ctx: AgentContext, msg: Message, ps: PortState, now: float) -> Reply:
    b = msg.body
    assert isinstance(b, m.StagePose)
    _require_enumerated(ctx)
    theta, pose, saturated = ctx.motion.solve_pose(b.delta, b.phi, b.r, b.saturate)
    # No strain check here: the neighbours' targets after the Commit are their own
    # staged moves, which this tile cannot know; checking against their current
    # targets would refuse valid coordinated transitions. The coordinator checks
    # the whole staged set with the same margin.
    ctx.st.staged = Staged(b.batch, theta, pose, saturated)
    return m.PoseTaken(*pose, saturated=saturated, request_hops=msg.hops)


def handle_commit(ctx: AgentContext, msg: Message, ps: PortState, now: float) -> Reply:
    """Start the staged move at t_rx + start_delay − (time the frame took to get here)."""
    b = msg.body
    assert isinstance(b, m.Commit)
    st = ctx.st
    staged = st.staged
    if staged is None or staged.batch != b.batch:
        raise Refused(NackCode.NO_STAGED_MOVE, b.batch, "nothing staged under this batch")
    st.staged = None
    v = st.variables
    offset_us = commit_start_offset_us(
        b.start_delay_us, msg.hops, msg.frame_len, v[ConfigKey.LINK_BAUD], v[ConfigKey.HOP_LATENCY]
    )
    st.saturated = staged.saturated
    st.last_commit_rx = now
    st.pending = PendingStart(now + offset_us * 1e-6, staged.theta, staged.pose)
    return None


def handle_stop(ctx: AgentContext, msg: Message, ps: PortState, now: float) -> Reply:
    ctx.motion.stop(now)
    return None


def handle_emergency_stop(ctx: AgentContext, msg: Message, ps: PortState, now: float) -> Reply:
    ctx.motion.emergency_stop(now)
    return None


def handle_resume(ctx: AgentContext, msg: Message, ps: PortState, now: float) -> Reply:
    """Clear the watchdog and emergency-stop latches, and a motor fault whose cause
    is gone (:meth:`~tilenet.agent.motor_faults.MotorWatch.resume`)."""
    st = ctx.st
    gen = st.generator
    assert gen is not None
    st.watchdog.resume()
    if gen.estopped:
        gen.release(now)
    if st.motor.fault:
        r = ctx.motion.driver.read_angles(now).tolist()
        h = st.measured.tolist()
        if st.motor.resume((r[0], r[1], r[2]), (h[0], h[1], h[2]), now):
            ctx.motion.hold_here(now)
    return None
