"""Motion requests: SetPose, SetJointAngles, Hold, Vibrate, StagePose/Commit, Stop,
EmergencyStop and Resume.

Methods of :class:`tilenet.agent.TileAgent` (a mixin over
:class:`~tilenet.agent.tile_agent.AgentCore`), named in the dispatch table
:data:`tilenet.agent.dispatch.RULES`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from firmware_proto import messages as m
from firmware_proto.codec import encode
from firmware_proto.enums import ConfigKey, NackCode
from firmware_proto.messages import Message
from firmware_proto.timing import commit_start_offset_us
from tilenet.agent.dispatch import Refused
from tilenet.agent.ports import PortState
from tilenet.agent.staging import PendingStart as _PendingStart
from tilenet.agent.staging import Staged as _Staged
from tilenet.setpoints import Mode, SetpointError

if TYPE_CHECKING:
    from tilenet.agent.tile_agent import AgentCore as _Base
else:
    _Base = object

__all__ = ["MotionHandlers"]


class MotionHandlers(_Base):
    """Motion requests handlers of a tile agent."""

    # ------------------------------------------------------------------ motion requests

    def on_set_pose(self, msg: Message, ps: PortState, now: float) -> m.Body:
        b = msg.body
        assert isinstance(b, m.SetPose)
        self._require_enumerated()
        theta, pose, saturated = self._solve_pose(b.delta, b.phi, b.r, b.saturate)
        self._check_strain(pose, now)
        self._start_move(theta, pose, now, saturated)
        return m.PoseTaken(*pose, saturated=saturated, request_hops=msg.hops)

    def _require_enumerated(self) -> None:
        if not self.enumerated:
            # Poses are array-frame: without the mounting yaw δ cannot be converted.
            raise Refused(NackCode.NOT_ENUMERATED, 0, "enumerate first (yaw unknown)")

    def on_set_joint_angles(self, msg: Message, ps: PortState, now: float) -> None:
        b = msg.body
        assert isinstance(b, m.SetJointAngles)
        theta = np.asarray(b.theta, dtype=np.float64)
        lo, hi = self.tile.theta_min, self.tile.theta_max
        bad = [i for i in range(3) if not lo <= theta[i] <= hi]
        if bad:
            raise Refused(
                NackCode.JOINT_LIMIT,
                bad[0] + 1,
                f"θ{bad[0] + 1} = {theta[bad[0]]} outside [{lo}, {hi}]",
            )
        pose = self._pose_from_theta(theta)
        self._check_strain(pose, now)
        self._start_move(theta, pose, now, False)
        return None

    def on_hold(self, msg: Message, ps: PortState, now: float) -> None:
        gen = self.generator
        if gen is not None and gen.estopped:
            return None  # already holding after the stop ramp; the latch stays
        self._hold_measured(now)
        self._target_pose = self._current_pose
        self._safe_hold = True
        self._announce_pose(now)
        return None

    def on_vibrate(self, msg: Message, ps: PortState, now: float) -> None:
        b = msg.body
        assert isinstance(b, m.Vibrate)
        gen = self.generator
        assert gen is not None
        if b.amplitude == 0.0:
            if gen.mode is Mode.VIBRATE:
                gen.hold(now)
            return None
        try:
            gen.vibrate(now, b.amplitude, b.frequency)
        except SetpointError as exc:
            raise Refused(NackCode.BAD_VALUE, 0, str(exc)) from None
        self._safe_hold = False
        return None

    def on_stage_pose(self, msg: Message, ps: PortState, now: float) -> m.Body:
        b = msg.body
        assert isinstance(b, m.StagePose)
        self._require_enumerated()
        theta, pose, saturated = self._solve_pose(b.delta, b.phi, b.r, b.saturate)
        # No strain check here: the neighbours' targets after the Commit are their own
        # staged moves, which this tile cannot know; checking against their current
        # targets would refuse valid coordinated transitions. The coordinator checks
        # the whole staged set with the same margin.
        self._staged = _Staged(b.batch, theta, pose, saturated)
        return m.PoseTaken(*pose, saturated=saturated, request_hops=msg.hops)

    def on_commit(self, msg: Message, ps: PortState, now: float) -> None:
        b = msg.body
        assert isinstance(b, m.Commit)
        staged = self._staged
        if staged is None or staged.batch != b.batch:
            raise Refused(NackCode.NO_STAGED_MOVE, b.batch, "nothing staged under this batch")
        self._staged = None
        frame_bytes = len(encode(msg))
        offset_us = commit_start_offset_us(
            b.start_delay_us,
            msg.hops,
            frame_bytes,
            self.variables[ConfigKey.LINK_BAUD],
            self.variables[ConfigKey.HOP_LATENCY],
        )
        self._saturated = staged.saturated
        self.last_commit_rx = now
        self._pending = _PendingStart(now + offset_us * 1e-6, staged.theta, staged.pose)
        return None

    def on_stop(self, msg: Message, ps: PortState, now: float) -> None:
        gen = self.generator
        assert gen is not None
        self._pending = None
        self._staged = None  # §7.3: Stop discards a staged move
        gen.hold(now)
        self._target_pose = self._pose_from_theta(gen.target)
        return None

    def on_emergency_stop(self, msg: Message, ps: PortState, now: float) -> None:
        gen = self.generator
        assert gen is not None
        self._pending = None
        self._staged = None
        gen.emergency_stop(now)
        self._target_pose = self._pose_from_theta(gen.target)
        return None

    def on_resume(self, msg: Message, ps: PortState, now: float) -> None:
        gen = self.generator
        assert gen is not None
        self.watchdog.resume()
        if gen.estopped:
            gen.release(now)
        return None
