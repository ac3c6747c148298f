"""The coordinator: the controller run against a real (or virtual) tile array.

Theory of operation. A :class:`Coordinator` owns nothing it did not open: it is
handed an entered :class:`~tilenet.tracking.ObjectTracker`, an
:class:`~tilenet.host.ArrayClient` on an open session, and a
:class:`~tilenet.control.Controller`. :meth:`Coordinator.run`:

1. *Setup* (:meth:`Coordinator.setup`): enumerate the array from the USB tile,
   discover it (tiles, mounting yaws, links), resume every tile (clears a
   watchdog latch left by an earlier run), read the strain margin the tiles
   enforce so the host's material check uses the same one, and plan around
   tiles that did not answer and links that are down.
2. *Run*, under one ``TaskGroup``: a heartbeat task broadcasts Heartbeat every
   ``runtime.heartbeat_s`` (the tiles' watchdog holds them if it stops), a poll
   task reads every tile's StateReport every ``runtime.poll_s`` (liveness, motor
   angles for the recording), a link task reads every live tile's NeighbourReport
   every ``link_poll_s`` (stretched so the polls stay within 5 % of the root
   link; :mod:`tilenet.coordinator.links`), and the control loop ticks every
   ``runtime.tick_s``:

   * read the tracker's newest sample and state, step the controller;
   * find the tiles whose command changed since it was last *applied* (a tile
     that refused or did not answer is retried next tick);
   * check the array's predicted poses against the material constraint and act
     per ``material_policy`` (:func:`~tilenet.control.apply_material_policy`);
   * send: one changed pose → SetPose; several → StagePose to each, then one
     broadcast Commit so they start together; then Vibrate and Hold;
   * log every phase change, region entry, command and the pose each tile
     actually took (PoseTaken), and record them when a recorder is given.

   A tile that misses ``runtime.dead_after`` requests in a row, or reports a
   latched fault, is declared dead: the controller plans around it and it is
   sent nothing but state polls. One that answers a poll again (a routing
   detour healed) is revived and planned with again; tiles absent at discovery
   stay dead. A link reported down at discovery, or by either of its tiles
   during the run, blocks the INTER_TILE strip between them (the two tiles no
   longer exchange poses, so the strip cannot be driven as designed) and the
   controller replans (or goes to NO_PATH when nothing else leads to the
   target); a link both ends report up again unblocks it.
3. *Exit*, in ``finally`` whatever happened (target reached, error,
   cancellation): every tile is put in safe hold (broadcast Hold, then Hold to
   each live tile), heartbeats stop.

The run ends when the controller reaches a final phase (reached, off the
array, no path), when the tracker has ended (a recording ran out) while
tracking is lost, on :meth:`Coordinator.request_stop`, or after
``max_time_s``. Time is the running loop's only, so the coordinator runs
unchanged in virtual time and in the closed-loop simulation (give it a
``GroundTruthTracker`` and an ``ArrayClient`` on the virtual array's host link).
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
import structlog

from firmware_proto import messages as m
from firmware_proto.enums import ConfigKey, Fault
from firmware_proto.session import Nacked, ReplyTimeout, SessionError
from tilenet.control.commands import CommandKind, CommandSet
from tilenet.control.config import ControllerConfig
from tilenet.control.material_policy import MaterialDecision, apply_material_policy
from tilenet.control.state_machine import Controller, Phase, StepResult
from tilenet.coordinator.links import GridLink, link_key, link_poll_period_s, link_verdicts
from tilenet.coordinator.recording import Recorder
from tilenet.geometry import ArrayGeometry
from tilenet.host import ArrayClient, ArrayTopology
from tilenet.regions import RegionId
from tilenet.tracking.base import ObjectTracker
from tilenet.transitions import NEUTRAL_POSE

__all__ = ["Coordinator", "RunOutcome", "SendReport"]

TileIndex = tuple[int, int]
FloatArray = npt.NDArray[np.float64]

_log = structlog.get_logger("tilenet.coordinator")

#: Faults that make a tile refuse motion until a human intervenes.
_LATCHED = Fault.WATCHDOG_LATCHED | Fault.ESTOP_LATCHED
_POSE_TOL = 1e-6
_UNKNOWN = -1


@dataclass(frozen=True, slots=True)
class RunOutcome:
    """How a run ended.

    ``phase`` the controller's final phase; ``reached`` True iff REACHED;
    ``time_s`` loop seconds from the first tick to the end; ``path`` the
    confirmed regions in order; ``reason`` a sentence for people;
    ``dead_tiles`` the tiles declared dead; ``ticks``, ``commands_sent``,
    ``refusals`` (material policy) and ``material`` (decisions by action) count
    since the :class:`Coordinator` was made, across repeated :meth:`~Coordinator.run` calls.
    """

    phase: Phase
    reached: bool
    time_s: float
    path: tuple[RegionId, ...]
    reason: str
    dead_tiles: tuple[TileIndex, ...]
    ticks: int
    commands_sent: int
    refusals: int
    material: dict[str, int]

    def to_dict(self) -> dict[str, Any]:
        return {
            "phase": self.phase.value,
            "reached": self.reached,
            "time_s": self.time_s,
            "path": [str(r) for r in self.path],
            "reason": self.reason,
            "dead_tiles": [list(t) for t in self.dead_tiles],
            "ticks": self.ticks,
            "commands_sent": self.commands_sent,
            "refusals": self.refusals,
            "material": dict(self.material),
        }


@dataclass(slots=True)
class SendReport:
    """What one tick's exchange did: tiles applied, refused (nacked) and silent."""

    applied: list[TileIndex] = field(default_factory=list)
    refused: dict[TileIndex, str] = field(default_factory=dict)
    silent: list[TileIndex] = field(default_factory=list)


class Coordinator:
    """Runs ``controller`` against the array behind ``client``; see the module docstring.

    ``geometry`` is the array's (its rows/cols must match the controller's
    partition); mounting yaws and the strain margin are refreshed from the
    array at setup. ``recorder`` (optional) receives the run as JSON lines.
    ``on_tick`` (optional) is awaited after every tick with the step result
    (the simulator hooks its progress display there). ``link_poll_s`` is the
    shortest period (loop s) between link polls during a run (None: links are
    judged at discovery only).
    """

    def __init__(
        self,
        client: ArrayClient,
        tracker: ObjectTracker,
        controller: Controller,
        geometry: ArrayGeometry,
        *,
        recorder: Recorder | None = None,
        on_tick: Callable[[StepResult], Awaitable[None]] | None = None,
        link_poll_s: float | None = 1.0,
    ) -> None:
        if link_poll_s is not None and not link_poll_s > 0:
            raise ValueError(f"link_poll_s must be > 0 s or None, got {link_poll_s}")
        if (geometry.rows, geometry.cols) != controller.shape:
            raise ValueError(
                f"geometry is {geometry.rows}×{geometry.cols} but the controller's array is "
                f"{controller.shape[0]}×{controller.shape[1]}"
            )
        self.client = client
        self.tracker = tracker
        self.controller = controller
        self.config: ControllerConfig = controller.config
        self.geometry = geometry
        self.recorder = recorder
        self.on_tick = on_tick
        self.shape = controller.shape
        self.topology: ArrayTopology | None = None
        #: Each tile's pose as last reported (PoseTaken / StateReport), array frame.
        self.poses: FloatArray = np.empty((*self.shape, 3))
        self.poses[...] = NEUTRAL_POSE
        # What each tile was last told and accepted: kind (−1 unknown), pose, vibration.
        self._kinds = np.full(self.shape, _UNKNOWN, dtype=np.int8)
        self._targets = np.full((*self.shape, 3), np.nan)
        self._vibration = (0.0, 0.0)
        self.dead: set[TileIndex] = set()
        self.dead_links: set[GridLink] = set()
        self.link_poll_s = link_poll_s
        self._failures: dict[TileIndex, int] = {}
        #: Tiles absent at discovery: not polled (they have no address on the array).
        self._never_seen: set[TileIndex] = set()
        self._faults_changed = False
        self._set_up = False
        self._tracker_ended = False
        self._stop_requested = False
        self._last_track_time: float | None = None
        self.path: list[RegionId] = []
        self.ticks = 0
        self.commands_sent = 0
        self.refusals = 0
        self.material_counts = {"ok": 0, "warned": 0, "saturated": 0, "refused": 0}
        self._last_material_label = ""
        # Our own batch ids (half the u16 range away from ArrayClient.stage's, so a
        # bring-up tool staging on the same array does not collide).
        self._batch = 0x8000
        self._decision: tuple[CommandSet, MaterialDecision] | None = None

    # ------------------------------------------------------------------ setup

    @property
    def tiles(self) -> list[TileIndex]:
        """Every tile of the grid, row-major."""
        return [(r, c) for r in range(self.shape[0]) for c in range(self.shape[1])]

    @property
    def live_tiles(self) -> list[TileIndex]:
        return [t for t in self.tiles if t not in self.dead]

    async def setup(self, *, enumerate_array: bool = True) -> ArrayTopology:
        """Enumerate, discover, resume, read the strain margin; plan around what is missing.

        Raises :class:`~firmware_proto.session.SessionError` if the USB tile does not answer.
        """
        rt = self.config.runtime
        if enumerate_array:
            await self.client.enumerate(settle_s=rt.enumerate_settle_s)
        topo = await self.client.discover()
        self.topology = topo
        rows, cols = self.shape
        yaws = {rc: rec.yaw_turns for rc, rec in topo.tiles.items() if rc in set(self.tiles)}
        if yaws:
            self.geometry = self.geometry.with_yaws(yaws)
        missing = [t for t in self.tiles if t not in topo.tiles]
        self._never_seen = set(missing)
        for t in missing:
            self._declare_dead(t, "did not answer discovery")
        for rc, rec in topo.down:
            if rec.neighbour is not None:
                link = link_key(rc, rec.neighbour)
            else:
                nb = _step(rc, rec.direction)
                if not (0 <= nb[0] < rows and 0 <= nb[1] < cols):
                    continue
                link = link_key(rc, nb)
            if link not in self.dead_links:
                self.dead_links.add(link)
                self._faults_changed = True
                _log.warning("link_down", tiles=[list(link[0]), list(link[1])], reason=rec.reason)
        for rc, rec in topo.miswired:
            _log.warning("link_miswired", tile=list(rc), port=rec.port.name, reason=rec.reason)
        root = self.client.root
        try:
            margin = await self.client.get_config(root, ConfigKey.STRAIN_MARGIN)
        except SessionError as exc:
            _log.warning("strain_margin_unread", tile=list(root), error=str(exc))
        else:
            if abs(margin - self.geometry.strain_margin) > 1e-6:
                _log.info(
                    "strain_margin", host=self.geometry.strain_margin, tiles=margin, using=margin
                )
                self.geometry = self.geometry.model_copy(update={"strain_margin": float(margin)})
        await self._each(self.live_tiles, self.client.resume)
        self._set_up = True
        _log.info(
            "array_ready",
            tiles=len(topo.tiles),
            grid=list(topo.grid),
            dead=sorted(self.dead),
            dead_links=sorted(self.dead_links),
            strain_margin=self.geometry.strain_margin,
        )
        return topo

    # ------------------------------------------------------------------ run

    async def run(
        self, *, max_time_s: float | None = None, stop_when_done: bool = True
    ) -> RunOutcome:
        """Set up (if not yet), then tick until a final phase or ``max_time_s`` (loop s).

        Every tile is left in safe hold on the way out, also on error or cancellation.
        """
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        result: StepResult | None = None
        timed_out = False
        # run() may be called again (one leg of a cycle per call): start each afresh.
        self._stop_requested = False
        self._tracker_ended = False
        try:
            if not self._set_up:
                await self.setup()
            t0 = loop.time()
            async with asyncio.TaskGroup() as tg:
                beat = tg.create_task(
                    self.client.heartbeat_loop(self.config.runtime.heartbeat_s), name="heartbeats"
                )
                poll = tg.create_task(self._poll_loop(), name="tile poll")
                links = (
                    tg.create_task(self._link_loop(), name="link poll")
                    if self.link_poll_s is not None
                    else None
                )
                try:
                    result, timed_out = await self._control_loop(t0, max_time_s, stop_when_done)
                finally:
                    beat.cancel()
                    poll.cancel()
                    if links is not None:
                        links.cancel()
        finally:
            await self.safe_hold()
        end = loop.time()
        return self._outcome(result, end - t0, timed_out)

    def _outcome(self, result: StepResult | None, elapsed: float, timed_out: bool) -> RunOutcome:
        phase = self.controller.phase
        if phase is Phase.REACHED:
            reason = f"reached target {self.controller.target} mm"
        elif phase is Phase.OFF_ARRAY:
            reason = "the object left the array"
        elif phase is Phase.NO_PATH:
            reason = str(self.controller.no_path)
        elif self._tracker_ended:
            reason = f"the tracker ended ({self.tracker.name}) while {phase.value}"
        elif timed_out:
            reason = f"time limit: still {phase.value} after {elapsed:.1f} s"
        elif self._stop_requested:
            reason = f"stop requested in {phase.value}"
        else:
            reason = f"stopped in {phase.value}"
        outcome = RunOutcome(
            phase=phase,
            reached=phase is Phase.REACHED,
            time_s=elapsed,
            path=tuple(self.path),
            reason=reason,
            dead_tiles=tuple(sorted(self.dead)),
            ticks=self.ticks,
            commands_sent=self.commands_sent,
            refusals=self.refusals,
            material=dict(self.material_counts),
        )
        _log.info("run_done", **outcome.to_dict())
        if self.recorder is not None:
            self.recorder.write("outcome", None, **outcome.to_dict())
        return outcome

    async def _control_loop(
        self, t0: float, max_time_s: float | None, stop_when_done: bool
    ) -> tuple[StepResult | None, bool]:
        loop = asyncio.get_running_loop()
        tick = self.config.runtime.tick_s
        deadline = t0
        result: StepResult | None = None
        while True:
            now = loop.time()
            result = self.tick(now)
            await self.send(result.commands, now)
            if self.on_tick is not None:
                await self.on_tick(result)
            if (stop_when_done and result.done) or self._stop_requested:
                return result, False
            if self.tracker.closed and result.state.phase is Phase.TRACKING_LOST:
                # A recording ended (or the tracker was closed): nothing will come back.
                self._tracker_ended = True
                return result, False
            if max_time_s is not None and now - t0 >= max_time_s:
                return result, True
            deadline += tick
            delay = deadline - loop.time()
            if delay < 0:  # behind schedule: do not try to catch up with a burst
                deadline = loop.time()
                delay = 0.0
            await asyncio.sleep(delay)

    def request_stop(self) -> None:
        """End :meth:`run` after the current tick (tiles then go to safe hold).

        For an ``on_tick`` hook that decides the run is over (e.g. the last target of
        a cycle was reached with ``stop_when_done=False``).
        """
        self._stop_requested = True

    def tick(self, now: float) -> StepResult:
        """One controller step at loop time ``now`` (no I/O); logs and records it."""
        ctl = self.controller
        if self._faults_changed:
            self._faults_changed = False
            blocked = ctl.set_faults(self.dead, self.dead_links, now=now)
            _log.warning(
                "planning_around",
                dead=sorted(self.dead),
                dead_links=sorted(self.dead_links),
                blocked=sorted(str(r) for r in blocked),
            )
        sample = self.tracker.latest()
        state = self.tracker.state(now)
        result = ctl.step(now, sample, state)
        self.ticks += 1
        for ch in result.changes:
            _log.info(
                "phase",
                t=ch.time,
                old=ch.old.value,
                new=ch.new.value,
                trigger=ch.event.value,
                detail=ch.detail,
            )
            if self.recorder is not None:
                self.recorder.write(
                    "event",
                    ch.time,
                    event="phase",
                    old=ch.old.value,
                    new=ch.new.value,
                    trigger=ch.event.value,
                    detail=ch.detail,
                )
        for e in result.entries:
            if not self.path or self.path[-1] != e.region:
                self.path.append(e.region)
            _log.info(
                "region_entered",
                t=e.time,
                region=str(e.region),
                previous=None if e.previous is None else str(e.previous),
                replanned=e.replanned,
                reason=e.reason,
                path=[str(r) for r in e.path],
            )
            if self.recorder is not None:
                self.recorder.write(
                    "event",
                    e.time,
                    event="region_entered",
                    region=str(e.region),
                    replanned=e.replanned,
                    reason=e.reason,
                    path=[str(r) for r in e.path],
                )
        if self.recorder is not None:
            st = result.state
            if sample is not None and sample.time != self._last_track_time:
                self._last_track_time = sample.time
                self.recorder.write(
                    "track", sample.time, x=sample.x, y=sample.y, z=sample.z, valid=sample.valid
                )
            self.recorder.write(
                "state",
                now,
                phase=st.phase.value,
                region=None if st.region is None else str(st.region),
                next=None if st.next_region is None else str(st.next_region),
                time_in_region=st.time_in_region,
                moving=st.moving,
                tracking=state.value,
                label=result.commands.label,
            )
        return result

    # ------------------------------------------------------------------ sending

    def changed_tiles(self, commands: CommandSet) -> list[TileIndex]:
        """Live tiles whose command differs from what they last accepted, row-major."""
        kinds = commands.kinds
        changed = kinds != self._kinds
        posed = kinds != CommandKind.HOLD
        changed |= posed & ~_same_poses(commands.poses, self._targets)
        vib = (commands.vibrate_amplitude_mm, commands.vibrate_frequency_hz)
        if vib != self._vibration:
            changed |= kinds == CommandKind.VIBRATE
        return [
            (int(r), int(c)) for r, c in np.argwhere(changed) if (int(r), int(c)) not in self.dead
        ]

    def check(self, commands: CommandSet) -> MaterialDecision:
        """The material check on ``commands`` against the tiles' current poses (no I/O)."""
        return apply_material_policy(
            commands, self.poses, self.geometry, self.config.material_policy
        )

    async def send(self, commands: CommandSet, now: float) -> SendReport:
        """Send what changed in ``commands`` (after the material check); see the module doc."""
        report = SendReport()
        if not self.changed_tiles(commands):
            return report
        cached = self._decision
        if cached is not None and cached[0] is commands:
            # The same set as last tick (a tile is being retried): no new judgement.
            decision = cached[1]
        else:
            decision = self.check(commands)
            self._decision = (commands, decision)
            self.material_counts[decision.action] += 1
        if decision.action != "ok":
            key = f"{decision.action}:{commands.label}"
            log = _log.error if decision.action == "refused" else _log.warning
            if key != self._last_material_label:  # once per command set, not every tick
                log(
                    "material",
                    action=decision.action,
                    label=commands.label,
                    violations=[str(v) for v in decision.violations],
                    remaining=[str(v) for v in decision.remaining],
                    adjusted=[list(t) for t in decision.adjusted],
                    scale=decision.scale,
                )
            self._last_material_label = key
        else:
            self._last_material_label = ""
        if decision.commands is None:
            self.refusals += 1
            return report
        cmds = decision.commands
        changed = self.changed_tiles(cmds)
        if not changed:
            return report
        moves: list[TileIndex] = []
        vibrates: list[TileIndex] = []
        holds: list[TileIndex] = []
        for t in changed:
            kind = CommandKind(int(cmds.kinds[t]))
            if kind is CommandKind.HOLD:
                holds.append(t)
                continue
            at_pose = self._kinds[t] in (CommandKind.MOVE, CommandKind.VIBRATE) and bool(
                _same_poses(cmds.poses[t], self._targets[t])
            )
            if kind is CommandKind.MOVE or not at_pose:
                moves.append(t)
            if kind is CommandKind.VIBRATE:
                vibrates.append(t)
        _log.info(
            "commands",
            t=now,
            label=cmds.label,
            move=[[*t, *(float(v) for v in cmds.poses[t])] for t in moves],
            vibrate=[list(t) for t in vibrates],
            hold=[list(t) for t in holds],
        )
        try:
            async with asyncio.timeout(self.config.runtime.send_deadline_s):
                await self._send_moves(cmds, moves, now, report)
                ok_vib = [t for t in vibrates if t not in report.refused and t not in report.silent]
                await self._send_simple(
                    ok_vib,
                    lambda t: self.client.vibrate(
                        t, cmds.vibrate_amplitude_mm, cmds.vibrate_frequency_hz
                    ),
                    CommandKind.VIBRATE,
                    cmds,
                    report,
                )
                await self._send_simple(holds, self.client.hold, CommandKind.HOLD, cmds, report)
        except TimeoutError:
            _log.warning("send_deadline", t=now, deadline_s=self.config.runtime.send_deadline_s)
        if vibrates:
            self._vibration = (cmds.vibrate_amplitude_mm, cmds.vibrate_frequency_hz)
        return report

    async def _send_moves(
        self, cmds: CommandSet, tiles: list[TileIndex], now: float, report: SendReport
    ) -> None:
        if not tiles:
            return
        staged = len(tiles) > 1
        batch = 0
        if staged:
            self._batch = (self._batch + 1) & 0xFFFF
            batch = self._batch

        async def one(t: TileIndex) -> None:
            pose = _wire_pose(cmds.poses[t])
            body: m.Body = (
                m.StagePose(*pose, saturate=cmds.saturate, batch=batch)
                if staged
                else m.SetPose(*pose, saturate=cmds.saturate)
            )
            reply = await self._request(t, body, m.PoseTaken, report)
            if reply is None:
                return
            self.poses[t] = (reply.delta, reply.phi, reply.r)
            self._kinds[t] = CommandKind.MOVE
            self._targets[t] = cmds.poses[t]
            report.applied.append(t)
            _log.info(
                "pose_taken",
                tile=list(t),
                requested=list(pose),
                taken=[reply.delta, reply.phi, reply.r],
                saturated=reply.saturated,
                staged=staged,
            )
            if self.recorder is not None:
                self.recorder.write(
                    "pose_taken",
                    asyncio.get_running_loop().time(),
                    tile=list(t),
                    requested=list(pose),
                    pose=[reply.delta, reply.phi, reply.r],
                    saturated=reply.saturated,
                )

        async with asyncio.TaskGroup() as tg:
            for t in tiles:
                tg.create_task(one(t))
        if staged and any(t in report.applied for t in tiles):
            await self.client.commit(batch, start_delay_us=self.config.runtime.commit_delay_us)
            self.commands_sent += 1

    async def _send_simple(
        self,
        tiles: list[TileIndex],
        call: Callable[[TileIndex], Awaitable[m.Ack]],
        kind: CommandKind,
        cmds: CommandSet,
        report: SendReport,
    ) -> None:
        async def one(t: TileIndex) -> None:
            try:
                await call(t)
            except Nacked as exc:
                report.refused[t] = exc.code.name
                _log.warning("refused", tile=list(t), command=kind.name, code=exc.code.name)
                return
            except ReplyTimeout:
                report.silent.append(t)
                self._missed(t)
                return
            self.commands_sent += 1
            self._answered(t)
            self._kinds[t] = kind
            if kind is not CommandKind.HOLD:
                self._targets[t] = cmds.poses[t]
            if t not in report.applied:
                report.applied.append(t)

        async with asyncio.TaskGroup() as tg:
            for t in tiles:
                tg.create_task(one(t))

    async def _request(
        self, t: TileIndex, body: m.Body, expect: type[m.PoseTaken], report: SendReport
    ) -> m.PoseTaken | None:
        try:
            reply = await self.client.session.call(body, dst=ArrayClient.address(t), expect=expect)
        except Nacked as exc:
            report.refused[t] = exc.code.name
            self._answered(t)
            _log.warning(
                "refused",
                tile=list(t),
                command=type(body).__name__,
                code=exc.code.name,
                detail=exc.detail,
            )
            return None
        except ReplyTimeout:
            report.silent.append(t)
            self._missed(t)
            return None
        self.commands_sent += 1
        self._answered(t)
        return reply

    # ------------------------------------------------------------------ liveness

    def _answered(self, t: TileIndex) -> None:
        self._failures.pop(t, None)
        if t in self.dead and t not in self._never_seen:
            # It answers again (a routing detour healed, a cable was re-seated): plan
            # with it again; what it was last told is unknown, so everything is resent.
            self.dead.discard(t)
            self._kinds[t] = _UNKNOWN
            self._faults_changed = True
            _log.warning("tile_alive", tile=list(t))
            if self.recorder is not None:
                self.recorder.write("event", None, event="tile_alive", tile=list(t))

    def _missed(self, t: TileIndex) -> None:
        n = self._failures.get(t, 0) + 1
        self._failures[t] = n
        _log.warning("no_reply", tile=list(t), consecutive=n)
        if n >= self.config.runtime.dead_after:
            self._declare_dead(t, f"{n} requests unanswered")

    def _declare_dead(self, t: TileIndex, reason: str) -> None:
        if t in self.dead:
            return
        self.dead.add(t)
        self._faults_changed = True
        _log.error("tile_dead", tile=list(t), reason=reason)
        if self.recorder is not None:
            self.recorder.write("event", None, event="tile_dead", tile=list(t), reason=reason)

    async def _poll_loop(self) -> None:
        loop = asyncio.get_running_loop()
        while True:
            await asyncio.sleep(self.config.runtime.poll_s)
            await self.poll(loop.time())

    async def poll(self, now: float) -> dict[TileIndex, m.StateReport]:
        """Read every tile's state once: declare silent or latched tiles dead, and
        revive dead ones that answer again (not latched)."""
        got: dict[TileIndex, m.StateReport] = {}

        async def one(t: TileIndex) -> None:
            try:
                rep = await self.client.state(t)
            except ReplyTimeout:
                if t not in self.dead:
                    self._missed(t)
                return
            except Nacked as exc:
                _log.warning("state_refused", tile=list(t), code=exc.code.name)
                return
            got[t] = rep
            self.poses[t] = (rep.delta, rep.phi, rep.r)
            if rep.faults & _LATCHED:
                self._declare_dead(t, f"latched fault 0x{rep.faults:04x} (mode {rep.mode.name})")
            else:
                self._answered(t)
            if self.recorder is not None:
                self.recorder.write(
                    "tile_state",
                    now,
                    tile=list(t),
                    pose=[rep.delta, rep.phi, rep.r],
                    theta_target=list(rep.joint_target),
                    theta_measured=list(rep.joint_measured),
                    moving=rep.moving,
                    mode=rep.mode.name,
                    faults=rep.faults,
                )

        try:
            async with asyncio.timeout(max(self.config.runtime.poll_s, 0.5)):
                async with asyncio.TaskGroup() as tg:
                    for t in self.tiles:
                        if t not in self._never_seen:
                            tg.create_task(one(t))
        except TimeoutError:
            _log.warning("poll_deadline", t=now)
        return got

    def link_period_s(self) -> float:
        """Seconds between link polls: ``link_poll_s``, stretched to the link budget."""
        floor = self.link_poll_s if self.link_poll_s is not None else 1.0
        n = len([t for t in self.tiles if t not in self._never_seen])
        return link_poll_period_s(n, floor_s=floor, baud=self.client.session.baud)

    async def _link_loop(self) -> None:
        loop = asyncio.get_running_loop()
        while True:
            await asyncio.sleep(self.link_period_s())
            await self.poll_links(loop.time())

    async def poll_links(self, now: float) -> dict[GridLink, bool]:
        """Read every live tile's NeighbourReport once and update :attr:`dead_links`.

        A link either reporting end says is down is added (logged ``link_dead``,
        its strip blocked at the next tick); a dead link both ends say is up again
        is removed (``link_alive``). A silent tile is not judged here (the state
        poll does that). Returns the verdicts (True = usable) of the links reported.
        """
        reports: dict[TileIndex, m.NeighbourReport] = {}

        async def one(t: TileIndex) -> None:
            try:
                reports[t] = await self.client.neighbours(t)
            except ReplyTimeout:
                # Liveness is the state poll's to judge: while a cut link is not yet
                # declared down (link_timeout), frames routed over it are lost, and
                # counting these misses too would give up on tiles that are fine.
                pass
            except Nacked as exc:
                _log.warning("neighbours_refused", tile=list(t), code=exc.code.name)

        try:
            async with asyncio.timeout(max(self.config.runtime.poll_s, 0.5)):
                async with asyncio.TaskGroup() as tg:
                    for t in self.live_tiles:
                        if t not in self._never_seen:
                            tg.create_task(one(t))
        except TimeoutError:
            _log.warning("link_poll_deadline", t=now)
        verdicts = link_verdicts(reports, self.shape)
        for link, usable in sorted(verdicts.items()):
            if not usable and link not in self.dead_links:
                self.dead_links.add(link)
                self._faults_changed = True
                by = [list(t) for t in link if t in reports]
                _log.error("link_dead", t=now, tiles=[list(link[0]), list(link[1])], reported_by=by)
                if self.recorder is not None:
                    self.recorder.write(
                        "event", now, event="link_dead", tiles=[list(link[0]), list(link[1])]
                    )
            elif usable and link in self.dead_links and all(t in reports for t in link):
                self.dead_links.discard(link)
                self._faults_changed = True
                _log.warning("link_alive", t=now, tiles=[list(link[0]), list(link[1])])
                if self.recorder is not None:
                    self.recorder.write(
                        "event", now, event="link_alive", tiles=[list(link[0]), list(link[1])]
                    )
        return verdicts

    # ------------------------------------------------------------------ exit

    async def safe_hold(self) -> None:
        """Put every tile in safe hold: broadcast Hold, then Hold to each live tile.

        Best effort and bounded (1 s): called on every way out of :meth:`run`.
        """
        try:
            async with asyncio.timeout(1.0):
                with contextlib.suppress(SessionError):
                    await self.client.broadcast(m.Hold())
                held = await self._each(self.live_tiles, self.client.hold)
        except TimeoutError:
            held = []
        self._kinds[...] = _UNKNOWN
        _log.info("safe_hold", tiles=len(held), of=len(self.tiles))

    async def _each(
        self, tiles: list[TileIndex], call: Callable[[TileIndex], Awaitable[object]]
    ) -> list[TileIndex]:
        done: list[TileIndex] = []

        async def one(t: TileIndex) -> None:
            try:
                await call(t)
            except SessionError as exc:
                _log.warning("request_failed", tile=list(t), error=str(exc))
                return
            done.append(t)

        async with asyncio.TaskGroup() as tg:
            for t in tiles:
                tg.create_task(one(t))
        return sorted(done)


def _same_poses(a: FloatArray, b: FloatArray) -> npt.NDArray[np.bool_]:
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


def _wire_pose(pose: npt.NDArray[np.float64]) -> tuple[float, float, float]:
    """(δ wrapped to [−π, π), φ, r): SetPose carries δ in [−π, π]."""
    d = (float(pose[0]) + np.pi) % (2 * np.pi) - np.pi
    return (float(d), float(pose[1]), float(pose[2]))


def _step(rc: TileIndex, direction: int) -> TileIndex:
    """The grid neighbour of ``rc`` in array direction N=0, E=1, S=2, W=3."""
    dr, dc = ((-1, 0), (0, 1), (1, 0), (0, -1))[int(direction)]
    return (rc[0] + dr, rc[1] + dc)
