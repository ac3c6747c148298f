"""The coordinator: the controller run against a real (or virtual) tile array.

Theory of operation. A :class:`Coordinator` owns nothing it did not open: it is
handed an entered :class:`~tilenet.tracking.ObjectTracker`, an
:class:`~tilenet.host.ArrayClient` on an open session, and a
:class:`~tilenet.control.Controller`. :meth:`Coordinator.run`:

1. *Setup* (:func:`~tilenet.coordinator.lifecycle.set_up_array`): enumerate and
   discover the array, resume every tile, read the strain margin the tiles
   enforce, and plan around tiles that did not answer and links that are down.
2. *Run*, under one ``TaskGroup``: the session's heartbeat loop broadcasts
   Heartbeat every ``runtime.heartbeat_s`` (the tiles' watchdog holds them if it
   stops), a poll task reads every tile's StateReport every ``runtime.poll_s``
   (liveness, motor angles for the recording), a link task reads every live
   tile's NeighbourReport every ``link_poll_s`` (stretched so the polls stay
   within 5 % of the root link; :mod:`tilenet.coordinator.links`), and the
   control loop ticks every ``runtime.tick_s``: read the tracker's newest sample
   and state, step the controller (:meth:`Coordinator.tick`), and send what
   changed (:class:`~tilenet.coordinator.sending.Sender`). Each poll and each
   send stage is one :meth:`~tilenet.host.ArrayClient.cycle`.
3. *Exit*, in ``finally`` whatever happened (target reached, error,
   cancellation): every tile is put in safe hold
   (:func:`~tilenet.coordinator.lifecycle.safe_hold`), heartbeats stop.

Dead tiles and links (:class:`~tilenet.coordinator.liveness.Liveness`) make the
controller replan at the next tick (or go to NO_PATH when nothing else leads to
the target). Everything that happens is emitted on :attr:`Coordinator.events`
(:mod:`tilenet.coordinator.events`): logged with structlog, written to the
``recorder`` when one is given, and handed to any other subscriber.

The run ends when the controller reaches a final phase (reached, off the
array, no path), when the tracker has ended (a recording ran out) while
tracking is lost, on :meth:`Coordinator.request_stop`, or after
``max_time_s``. Time is the running loop's only, so the coordinator runs
unchanged in virtual time and in the closed-loop simulation (give it a
``GroundTruthTracker`` and an ``ArrayClient`` on the virtual array's host link).
"""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from firmware_proto import messages as m
from firmware_proto.session import Nacked
from tilenet.aliases import NEUTRAL_POSE, TileIndex
from tilenet.control.commands import CommandSet
from tilenet.control.config import ControllerConfig
from tilenet.control.material_policy import MaterialDecision
from tilenet.control.state_machine import Controller, Phase, StepResult
from tilenet.coordinator.events import EventKind, EventSink
from tilenet.coordinator.lifecycle import safe_hold, set_up_array
from tilenet.coordinator.links import GridLink, link_poll_period_s
from tilenet.coordinator.liveness import Liveness
from tilenet.coordinator.recording import Recorder
from tilenet.coordinator.sending import Sender, SendReport
from tilenet.geometry import ArrayGeometry
from tilenet.host import ArrayClient, ArrayTopology
from tilenet.host import requests as rq
from tilenet.host.requests import Outcome, TileRequest, Timeout
from tilenet.regions import RegionId
from tilenet.tracking.base import ObjectTracker, TrackingState, TrackSample

__all__ = ["Coordinator", "RunOutcome", "SendReport"]

FloatArray = npt.NDArray[np.float64]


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


class Coordinator:
    """Runs ``controller`` against the array behind ``client``; see the module docstring.

    ``geometry`` is the array's (its rows/cols must match the controller's
    partition); mounting yaws and the strain margin are refreshed from the
    array at setup. ``events`` is the sink everything is emitted on (default: a
    new one that logs with structlog); ``recorder`` (optional) is subscribed to
    it. ``on_tick`` (optional) is awaited after every tick with the step result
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
        events: EventSink | None = None,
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
        self.events = events if events is not None else EventSink()
        if recorder is not None:
            self.events.record_to(recorder)
        self.on_tick = on_tick
        self.shape = controller.shape
        self.link_poll_s = link_poll_s
        self.topology: ArrayTopology | None = None
        #: Each tile's pose as last reported (PoseTaken / StateReport), array frame.
        self.poses: FloatArray = np.empty((*self.shape, 3))
        self.poses[...] = NEUTRAL_POSE
        self.liveness = Liveness(
            self.shape, dead_after=self.config.runtime.dead_after, events=self.events
        )
        self.sender = Sender(client, self.config, self.poses, self.liveness, self.events)
        self.path: list[RegionId] = []
        self.ticks = 0
        self._set_up = False
        self._tracker_ended = False
        self._stop_requested = False
        self._last_track_time: float | None = None

    # ------------------------------------------------------------------ state

    @property
    def tiles(self) -> list[TileIndex]:
        """Every tile of the grid, row-major."""
        return self.liveness.tiles

    @property
    def live_tiles(self) -> list[TileIndex]:
        return self.liveness.live_tiles

    @property
    def dead(self) -> set[TileIndex]:
        return self.liveness.dead

    @property
    def dead_links(self) -> set[GridLink]:
        return self.liveness.dead_links

    @property
    def commands_sent(self) -> int:
        return self.sender.commands_sent

    @property
    def refusals(self) -> int:
        return self.sender.refusals

    @property
    def material_counts(self) -> dict[str, int]:
        return self.sender.material_counts

    # ------------------------------------------------------------------ setup

    async def setup(self, *, enumerate_array: bool = True) -> ArrayTopology:
        """Enumerate, discover, resume, read the strain margin; plan around what is missing.

        Raises :class:`~firmware_proto.session.SessionError` if the USB tile does not answer.
        """
        self.topology, self.geometry = await set_up_array(
            self.client,
            self.geometry,
            self.liveness,
            self.events,
            self.config.runtime,
            enumerate_array=enumerate_array,
        )
        self._set_up = True
        return self.topology

    # ------------------------------------------------------------------ run

    async def run(
        self, *, max_time_s: float | None = None, stop_when_done: bool = True
    ) -> RunOutcome:
        """Set up (if not yet), then tick until a final phase or ``max_time_s`` (loop s).

        Every tile is left in safe hold on the way out, also on error or cancellation.
        """
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        timed_out = False
        # run() may be called again (one leg of a cycle per call): start each afresh.
        self._stop_requested = False
        self._tracker_ended = False
        try:
            if not self._set_up:
                await self.setup()
            t0 = loop.time()
            async with asyncio.TaskGroup() as tg:
                beats = self.client.session.keep_alive(self.config.runtime.heartbeat_s)
                tasks = [
                    tg.create_task(beats, name="heartbeats"),
                    tg.create_task(self._every(self.config.runtime.poll_s, self.poll), name="poll"),
                ]
                if self.link_poll_s is not None:
                    tasks.append(
                        tg.create_task(
                            self._every(self.link_period_s, self.poll_links), name="links"
                        )
                    )
                try:
                    timed_out = await self._control_loop(t0, max_time_s, stop_when_done)
                finally:
                    for task in tasks:
                        task.cancel()
        finally:
            await self.safe_hold()
        return self._outcome(loop.time() - t0, timed_out)

    def _outcome(self, elapsed: float, timed_out: bool) -> RunOutcome:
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
        self.events.emit(EventKind.OUTCOME, asyncio.get_running_loop().time(), **outcome.to_dict())
        return outcome

    async def _control_loop(
        self, t0: float, max_time_s: float | None, stop_when_done: bool
    ) -> bool:
        """Tick until the run ends; True if it ended on ``max_time_s``."""
        loop = asyncio.get_running_loop()
        tick = self.config.runtime.tick_s
        deadline = t0
        while True:
            now = loop.time()
            result = self.tick(now)
            await self.send(result.commands, now)
            if self.on_tick is not None:
                await self.on_tick(result)
            if (stop_when_done and result.done) or self._stop_requested:
                return False
            if self.tracker.closed and result.state.phase is Phase.TRACKING_LOST:
                # A recording ended (or the tracker was closed): nothing will come back.
                self._tracker_ended = True
                return False
            if max_time_s is not None and now - t0 >= max_time_s:
                return True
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

    # ------------------------------------------------------------------ the control tick

    def tick(self, now: float) -> StepResult:
        """One controller step at loop time ``now`` (no I/O); emits what it did."""
        ctl = self.controller
        if self.liveness.take_changed():
            blocked = ctl.set_faults(self.dead, self.dead_links, now=now)
            self.events.emit(
                EventKind.PLANNING_AROUND,
                now,
                dead=[list(t) for t in sorted(self.dead)],
                dead_links=[[list(a), list(b)] for a, b in sorted(self.dead_links)],
                blocked=sorted(str(r) for r in blocked),
            )
        sample = self.tracker.latest()
        tracking = self.tracker.state(now)
        result = ctl.step(now, sample, tracking)
        self.ticks += 1
        self._emit_step(result, sample, tracking, now)
        return result

    def _emit_step(
        self, result: StepResult, sample: TrackSample | None, tracking: TrackingState, now: float
    ) -> None:
        ev = self.events
        for ch in result.changes:
            ev.emit(
                EventKind.PHASE,
                ch.time,
                old=ch.old.value,
                new=ch.new.value,
                trigger=ch.event.value,
                detail=ch.detail,
            )
        for e in result.entries:
            if not self.path or self.path[-1] != e.region:
                self.path.append(e.region)
            ev.emit(
                EventKind.REGION_ENTERED,
                e.time,
                region=str(e.region),
                previous=None if e.previous is None else str(e.previous),
                replanned=e.replanned,
                reason=e.reason,
                path=[str(r) for r in e.path],
            )
        if sample is not None and sample.time != self._last_track_time:
            self._last_track_time = sample.time
            ev.emit(
                EventKind.TRACK, sample.time, x=sample.x, y=sample.y, z=sample.z, valid=sample.valid
            )
        st = result.state
        ev.emit(
            EventKind.STATE,
            now,
            phase=st.phase.value,
            region=None if st.region is None else str(st.region),
            next=None if st.next_region is None else str(st.next_region),
            time_in_region=st.time_in_region,
            moving=st.moving,
            tracking=tracking.value,
            label=result.commands.label,
        )

    # ------------------------------------------------------------------ sending

    def changed_tiles(self, commands: CommandSet) -> list[TileIndex]:
        """Live tiles whose command differs from what they last accepted, row-major."""
        return self.sender.changed_tiles(commands)

    def check(self, commands: CommandSet) -> MaterialDecision:
        """The material check on ``commands`` against the tiles' current poses (no I/O)."""
        return self.sender.check(commands, self.geometry)

    async def send(self, commands: CommandSet, now: float) -> SendReport:
        """Send what changed in ``commands`` (:class:`~tilenet.coordinator.sending.Sender`)."""
        return await self.sender.send(commands, now, self.geometry)

    # ------------------------------------------------------------------ liveness and links

    async def _every(
        self, period_s: float | Callable[[], float], poll: Callable[[float], Awaitable[object]]
    ) -> None:
        """``poll(now)`` every ``period_s`` (a value, or a function giving it) until cancelled."""
        loop = asyncio.get_running_loop()
        while True:
            await asyncio.sleep(period_s() if callable(period_s) else period_s)
            await poll(loop.time())

    def _poll_deadline(self) -> float:
        return asyncio.get_running_loop().time() + max(self.config.runtime.poll_s, 0.5)

    async def poll(self, now: float) -> dict[TileIndex, m.StateReport]:
        """Read every tile's state once (one cycle): declare silent or latched tiles dead,
        and revive dead ones that answer again (not latched). Each reply is applied
        as it arrives, so it never overwrites a newer PoseTaken."""
        got: dict[TileIndex, m.StateReport] = {}

        def reported(req: TileRequest[m.StateReport], outcome: Outcome[m.StateReport]) -> None:
            t = req.tile
            if isinstance(outcome, Timeout):
                if outcome.error is not None and t not in self.dead:
                    self.liveness.missed(t, now)
            elif isinstance(outcome, Nacked):
                self._refused(t, "GetState", outcome, now)
            else:
                got[t] = outcome
                self._reported(t, outcome, now)

        outcomes = await self.client.cycle(
            (rq.state(t) for t in self.liveness.addressable),
            deadline=self._poll_deadline(),
            on_outcome=reported,
        )
        self._note_deadline(outcomes.values(), "state poll", now)
        return got

    def _reported(self, t: TileIndex, rep: m.StateReport, now: float) -> None:
        self.poses[t] = (rep.delta, rep.phi, rep.r)
        if self.liveness.reported(t, rep, now):
            self.sender.forget(t)  # revived: what it was last told is unknown
        self.events.emit(
            EventKind.TILE_STATE,
            now,
            tile=list(t),
            pose=[rep.delta, rep.phi, rep.r],
            theta_target=list(rep.joint_target),
            theta_measured=list(rep.joint_measured),
            moving=rep.moving,
            mode=rep.mode.name,
            faults=rep.faults,
        )

    def link_period_s(self) -> float:
        """Seconds between link polls: ``link_poll_s``, stretched to the link budget."""
        floor = self.link_poll_s if self.link_poll_s is not None else 1.0
        n = len(self.liveness.addressable)
        return link_poll_period_s(n, floor_s=floor, baud=self.client.session.baud)

    async def poll_links(self, now: float) -> dict[GridLink, bool]:
        """Read every live tile's NeighbourReport once (one cycle) and update :attr:`dead_links`.

        See :meth:`Liveness.judge_links`. A silent tile is not judged here (the state
        poll does that): while a cut link is not yet declared down (link_timeout),
        frames routed over it are lost, and counting these misses too would give up
        on tiles that are fine. Returns the verdicts (True = usable) of the links
        reported.
        """
        tiles = [t for t in self.live_tiles if t not in self.liveness.never_seen]
        outcomes = await self.client.cycle(
            (rq.neighbours(t) for t in tiles), deadline=self._poll_deadline()
        )
        reports: dict[TileIndex, m.NeighbourReport] = {}
        for t, outcome in outcomes.items():
            if isinstance(outcome, Nacked):
                self._refused(t, "GetNeighbours", outcome, now)
            elif not isinstance(outcome, Timeout):
                reports[t] = outcome
        self._note_deadline(outcomes.values(), "link poll", now)
        return self.liveness.judge_links(reports, now)

    def _refused(self, t: TileIndex, command: str, nack: Nacked, now: float) -> None:
        self.events.emit(
            EventKind.REFUSED,
            now,
            tile=list(t),
            command=command,
            code=nack.code.name,
            detail=nack.detail,
        )

    def _note_deadline(self, outcomes: Iterable[object], what: str, now: float) -> None:
        if any(isinstance(o, Timeout) and o.deadline_passed for o in outcomes):
            self.events.emit(
                EventKind.DEADLINE, now, what=what, deadline_s=max(self.config.runtime.poll_s, 0.5)
            )

    # ------------------------------------------------------------------ exit

    async def safe_hold(self) -> None:
        """Put every tile in safe hold (:func:`~tilenet.coordinator.lifecycle.safe_hold`);
        what each tile was told is then unknown."""
        await safe_hold(self.client, self.live_tiles, len(self.tiles), self.events)
        self.sender.forget()
