"""Sending one tick's commands: what changed, the material check, the exchange.

The :class:`Sender` remembers what each tile was last told *and accepted*
(kind, target pose, vibration) and, given the controller's
:class:`~tilenet.control.CommandSet`, sends only the tiles whose command
changed — a tile that refused or did not answer is retried at the next tick:

1. the material check on the array's predicted poses, acted on per
   ``material_policy`` (:func:`~tilenet.control.apply_material_policy`; the
   same set as last tick is not judged again);
2. moves: one changed pose → SetPose; several → StagePose to each, then one
   broadcast Commit so they start together (one :meth:`ArrayClient.cycle` each);
3. Vibrate to the vibrating tiles that took their pose, then Hold — each one cycle.

All of it within ``runtime.send_deadline_s``: a cycle cut short by the deadline
ends the tick's sending (the tiles still waiting are neither applied nor
counted silent). Every refusal, silence and pose taken is emitted, and replies
and silences are handed to :class:`~tilenet.coordinator.liveness.Liveness`.
"""

from __future__ import annotations

import asyncio
from dataclasses import dataclass, field
from typing import TypeVar

import numpy as np
import numpy.typing as npt

from firmware_proto import messages as m
from firmware_proto.session import Nacked
from tilenet.aliases import Pose, TileIndex
from tilenet.control.commands import CommandKind, CommandSet
from tilenet.control.config import ControllerConfig
from tilenet.control.material_policy import MaterialDecision, apply_material_policy
from tilenet.coordinator.events import EventKind, EventSink
from tilenet.coordinator.liveness import Liveness
from tilenet.geometry import ArrayGeometry
from tilenet.host import ArrayClient
from tilenet.host import requests as rq
from tilenet.host.requests import Outcome, TileRequest, Timeout

__all__ = ["SendReport", "Sender", "same_poses", "wire_pose"]

FloatArray = npt.NDArray[np.float64]
B = TypeVar("B", bound=m.Body)

_POSE_TOL = 1e-6
_UNKNOWN = -1


@dataclass(slots=True)
class SendReport:
    """What one tick's exchange did: tiles applied, refused (nacked) and silent;
    ``cut_short`` when the send deadline passed before every tile answered."""

    applied: list[TileIndex] = field(default_factory=list)
    refused: dict[TileIndex, str] = field(default_factory=dict)
    silent: list[TileIndex] = field(default_factory=list)
    cut_short: bool = False


class Sender:
    """Sends the changes of each command set to the array behind ``client``.

    ``poses`` (rows, cols, 3) is the coordinator's view of every tile's pose
    (δ rad array frame, φ rad, r mm), updated here from each PoseTaken.
    """

    def __init__(
        self,
        client: ArrayClient,
        config: ControllerConfig,
        poses: FloatArray,
        liveness: Liveness,
        events: EventSink,
    ) -> None:
        self.client = client
        self.config = config
        self.poses = poses
        self.liveness = liveness
        self.events = events
        shape = poses.shape[:2]
        # What each tile was last told and accepted: kind (−1 unknown), pose, vibration.
        self._kinds = np.full(shape, _UNKNOWN, dtype=np.int8)
        self._targets = np.full((*shape, 3), np.nan)
        self._vibration = (0.0, 0.0)
        # Our own batch ids (half the u16 range away from ArrayClient.stage's, so a
        # bring-up tool staging on the same array does not collide).
        self._batch = 0x8000
        self._decision: tuple[CommandSet, MaterialDecision] | None = None
        self._last_material_label = ""
        self.commands_sent = 0
        self.refusals = 0
        self.material_counts = {"ok": 0, "warned": 0, "saturated": 0, "refused": 0}

    def forget(self, tile: TileIndex | None = None) -> None:
        """What ``tile`` (None: every tile) was told is unknown: it is sent again."""
        if tile is None:
            self._kinds[...] = _UNKNOWN
        else:
            self._kinds[tile] = _UNKNOWN

    def changed_tiles(self, commands: CommandSet) -> list[TileIndex]:
        """Live tiles whose command differs from what they last accepted, row-major."""
        kinds = commands.kinds
        changed = kinds != self._kinds
        posed = kinds != CommandKind.HOLD
        changed |= posed & ~same_poses(commands.poses, self._targets)
        vib = (commands.vibrate_amplitude_mm, commands.vibrate_frequency_hz)
        if vib != self._vibration:
            changed |= kinds == CommandKind.VIBRATE
        dead = self.liveness.dead
        return [(int(r), int(c)) for r, c in np.argwhere(changed) if (int(r), int(c)) not in dead]

    def check(self, commands: CommandSet, geometry: ArrayGeometry) -> MaterialDecision:
        """The material check on ``commands`` against the tiles' current poses (no I/O)."""
        return apply_material_policy(commands, self.poses, geometry, self.config.material_policy)

    async def send(self, commands: CommandSet, now: float, geometry: ArrayGeometry) -> SendReport:
        """Send what changed in ``commands`` at loop time ``now``; see the module docstring."""
        report = SendReport()
        if not self.changed_tiles(commands):
            return report
        decision = self._decide(commands, now, geometry)
        if decision.commands is None:
            self.refusals += 1
            return report
        cmds = decision.commands
        moves, vibrates, holds = self._split(cmds)
        if not (moves or vibrates or holds):
            return report
        self.events.emit(
            EventKind.COMMANDS,
            now,
            label=cmds.label,
            move=[[*t, *(float(v) for v in cmds.poses[t])] for t in moves],
            vibrate=[list(t) for t in vibrates],
            hold=[list(t) for t in holds],
        )
        deadline = asyncio.get_running_loop().time() + self.config.runtime.send_deadline_s
        await self._send_moves(cmds, moves, report, deadline)
        if not report.cut_short:
            done = set(report.refused) | set(report.silent)
            vibrating = [t for t in vibrates if t not in done]
            amplitude, frequency = cmds.vibrate_amplitude_mm, cmds.vibrate_frequency_hz
            await self._send_acked(
                [rq.vibrate(t, amplitude, frequency) for t in vibrating],
                CommandKind.VIBRATE,
                cmds,
                report,
                deadline,
            )
        if not report.cut_short:
            await self._send_acked(
                [rq.hold(t) for t in holds], CommandKind.HOLD, cmds, report, deadline
            )
        if report.cut_short:
            self.events.emit(
                EventKind.DEADLINE, now, what="send", deadline_s=self.config.runtime.send_deadline_s
            )
        if vibrates:
            self._vibration = (cmds.vibrate_amplitude_mm, cmds.vibrate_frequency_hz)
        return report

    def _decide(
        self, commands: CommandSet, now: float, geometry: ArrayGeometry
    ) -> MaterialDecision:
        """The material decision on ``commands`` (cached for the same set); emitted once."""
        cached = self._decision
        if cached is not None and cached[0] is commands:
            # The same set as last tick (a tile is being retried): no new judgement.
            return cached[1]
        decision = self.check(commands, geometry)
        self._decision = (commands, decision)
        self.material_counts[decision.action] += 1
        if decision.action == "ok":
            self._last_material_label = ""
            return decision
        key = f"{decision.action}:{commands.label}"
        if key != self._last_material_label:  # once per command set, not every tick
            self.events.emit(
                EventKind.MATERIAL,
                now,
                action=decision.action,
                label=commands.label,
                violations=[str(v) for v in decision.violations],
                remaining=[str(v) for v in decision.remaining],
                adjusted=[list(t) for t in decision.adjusted],
                scale=decision.scale,
            )
        self._last_material_label = key
        return decision

    def _split(self, cmds: CommandSet) -> tuple[list[TileIndex], list[TileIndex], list[TileIndex]]:
        """The changed tiles as (to move, to vibrate, to hold); a vibrating tile not yet
        at its pose is moved there first."""
        moves: list[TileIndex] = []
        vibrates: list[TileIndex] = []
        holds: list[TileIndex] = []
        for t in self.changed_tiles(cmds):
            kind = CommandKind(int(cmds.kinds[t]))
            if kind is CommandKind.HOLD:
                holds.append(t)
                continue
            at_pose = self._kinds[t] in (CommandKind.MOVE, CommandKind.VIBRATE) and bool(
                same_poses(cmds.poses[t], self._targets[t])
            )
            if kind is CommandKind.MOVE or not at_pose:
                moves.append(t)
            if kind is CommandKind.VIBRATE:
                vibrates.append(t)
        return moves, vibrates, holds

    async def _send_moves(
        self, cmds: CommandSet, tiles: list[TileIndex], report: SendReport, deadline: float
    ) -> None:
        if not tiles:
            return
        staged = len(tiles) > 1
        batch = 0
        if staged:
            self._batch = batch = (self._batch + 1) & 0xFFFF
        wire = {t: wire_pose(cmds.poses[t]) for t in tiles}
        requests = [
            rq.stage_pose(t, wire[t], batch=batch, saturate=cmds.saturate)
            if staged
            else rq.set_pose(t, wire[t], saturate=cmds.saturate)
            for t in tiles
        ]
        loop = asyncio.get_running_loop()

        def taken(req: TileRequest[m.PoseTaken], outcome: Outcome[m.PoseTaken]) -> None:
            t, now = req.tile, loop.time()
            reply = self._settle(req, outcome, report, now)
            if reply is None:
                return
            self.poses[t] = (reply.delta, reply.phi, reply.r)
            self._kinds[t] = CommandKind.MOVE
            self._targets[t] = cmds.poses[t]
            report.applied.append(t)
            self.events.emit(
                EventKind.POSE_TAKEN,
                now,
                tile=list(t),
                requested=list(wire[t]),
                pose=[reply.delta, reply.phi, reply.r],
                saturated=reply.saturated,
                staged=staged,
            )

        # Each reply is applied as it arrives (a state poll runs alongside).
        await self.client.cycle(requests, deadline=deadline, on_outcome=taken)
        if staged and any(t in report.applied for t in tiles):
            # Also after the deadline: the tiles that staged were recorded as told.
            await self.client.commit(batch, start_delay_us=self.config.runtime.commit_delay_us)
            self.commands_sent += 1

    async def _send_acked(
        self,
        requests: list[TileRequest[m.Ack]],
        kind: CommandKind,
        cmds: CommandSet,
        report: SendReport,
        deadline: float,
    ) -> None:
        if not requests:
            return
        loop = asyncio.get_running_loop()

        def acked(req: TileRequest[m.Ack], outcome: Outcome[m.Ack]) -> None:
            t = req.tile
            if self._settle(req, outcome, report, loop.time()) is None:
                return
            self._kinds[t] = kind
            if kind is not CommandKind.HOLD:
                self._targets[t] = cmds.poses[t]
            if t not in report.applied:
                report.applied.append(t)

        await self.client.cycle(requests, deadline=deadline, on_outcome=acked)

    def _settle(
        self, req: TileRequest[B], outcome: Outcome[B], report: SendReport, now: float
    ) -> B | None:
        """The reply of one tile's outcome, or None after reporting why there is none."""
        t = req.tile
        if isinstance(outcome, Timeout):
            if outcome.deadline_passed:
                report.cut_short = True
            else:
                report.silent.append(t)
                self.liveness.missed(t, now)
            return None
        if self.liveness.answered(t, now):
            self.forget(t)
        if isinstance(outcome, Nacked):
            report.refused[t] = outcome.code.name
            self.events.emit(
                EventKind.REFUSED,
                now,
                tile=list(t),
                command=type(req.body).__name__,
                code=outcome.code.name,
                detail=outcome.detail,
            )
            return None
        self.commands_sent += 1
        return outcome


def same_poses(a: FloatArray, b: FloatArray) -> npt.NDArray[np.bool_]:
    """Pose equality over (..., 3): δ on the circle, and ignored when both are flat."""
    dd = np.abs((a[..., 0] - b[..., 0] + np.pi) % (2 * np.pi) - np.pi)
    flat = (a[..., 1] <= _POSE_TOL) & (b[..., 1] <= _POSE_TOL)
    same_delta = flat | (dd <= _POSE_TOL)
    same: npt.NDArray[np.bool_] = (
        same_delta
        & (np.abs(a[..., 1] - b[..., 1]) <= _POSE_TOL)
        & (np.abs(a[..., 2] - b[..., 2]) <= _POSE_TOL)
    )
    return same


def wire_pose(pose: FloatArray) -> Pose:
    """(δ wrapped to [−π, π), φ, r): SetPose carries δ in [−π, π]."""
    d = (float(pose[0]) + np.pi) % (2 * np.pi) - np.pi
    return (float(d), float(pose[1]), float(pose[2]))
